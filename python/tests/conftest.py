"""Shared by the Python tests: the command-line tool (to compare with) and seeded random inputs."""

import json
import os
import subprocess

import numpy as np
import pytest

import dishmotion as dm


def _cli():
    path = os.environ.get("DISHMOTION_CLI")
    if not path or not os.path.exists(path):
        pytest.skip("DISHMOTION_CLI is not set (ctest sets it)")
    return path


@pytest.fixture
def cli():
    """Runs the dishmotion tool; returns (exit code, stdout, stderr)."""
    path = _cli()

    def run(*args):
        r = subprocess.run([path, *map(str, args)], capture_output=True, text=True)
        return r.returncode, r.stdout, r.stderr

    return run


@pytest.fixture
def cli_json(cli):
    def run(*args):
        code, out, err = cli(*args, "--json")
        assert code == 0, err
        return json.loads(out)

    return run


@pytest.fixture(scope="session")
def medicina():
    return dm.medicina_subreflector()


@pytest.fixture(scope="session")
def random_poses(medicina):
    """10 000 poses within 40 % of the virtual-axis limits (seeded), where every stroke is reachable."""
    rng = np.random.default_rng(20261214)
    lim = medicina.pose_limits
    lo = np.array([lim[k].lower for k in medicina.dof_names])
    hi = np.array([lim[k].upper for k in medicina.dof_names])
    return rng.uniform(lo, hi, size=(10_000, 5)) * 0.4
