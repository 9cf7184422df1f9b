"""The examples in examples/python run and write their figures."""

import os
import subprocess
import sys

import pytest

EXAMPLES = os.path.join(os.environ.get("DISHMOTION_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", "..")),
                        "examples", "python")


@pytest.mark.parametrize("script,files", [
    ("xy_figures.py", ["xy_fig2_lengths.png", "xy_fig3_axis_rates.png", "xy_fig4_partials.png"]),
    ("feed_table.py", ["feed_table.png"]),
    ("drive_report.py", ["drive_Z1.png"]),
])
def test_example_runs(script, files, tmp_path):
    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, script), "--out", str(tmp_path)],
                       capture_output=True, text=True, env=dict(os.environ, MPLBACKEND="Agg"))
    assert r.returncode == 0, r.stderr
    for f in files:
        assert (tmp_path / f).stat().st_size > 10_000, f
    assert r.stdout
