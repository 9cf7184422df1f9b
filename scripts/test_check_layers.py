"""The layer check must fail on an include that goes up the order, and pass on one that goes down."""

import pathlib
import subprocess
import sys

CHECK = pathlib.Path(__file__).with_name("check_layers.py")


def tree(tmp_path, files):
    for rel, text in files.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return subprocess.run([sys.executable, str(CHECK), str(tmp_path)], capture_output=True, text=True)


def test_an_include_up_the_order_fails_with_its_line(tmp_path):
    r = tree(tmp_path, {
        "include/dishmotion/operations/positioner.hpp": '#pragma once\n#include "dishmotion/config/drives_config.hpp"\n',
        "include/dishmotion/config/drives_config.hpp": '#include "dishmotion/drives/drive_set.hpp"\n',
    })
    assert r.returncode == 1
    assert "include/dishmotion/operations/positioner.hpp:2: operations (layer 4) includes config (layer 5)" in r.stdout


def test_the_library_may_not_include_a_front(tmp_path):
    r = tree(tmp_path, {"src/motion/profile.cpp": '#include "dishmotion/cli/commands.hpp"\n'})
    assert r.returncode == 1
    assert "src/motion/profile.cpp:1: motion (layer 2) includes cli (layer 9), which is above it" in r.stdout


def test_includes_down_and_sideways_pass(tmp_path):
    r = tree(tmp_path, {
        "src/xy/track.cpp": '#include "dishmotion/sky/observer.hpp"\n#include "dishmotion/core/units.hpp"\n',
        "cli/main.cpp": '#include "dishmotion/presets.hpp"\n#include "dishmotion/version.hpp"\n',
        "src/presets/presets.cpp": '#include "dishmotion/config/xy_config.hpp"\n',
    })
    assert r.returncode == 0, r.stdout


def test_a_module_outside_the_order_fails(tmp_path):
    r = tree(tmp_path, {"src/gadgets/thing.cpp": '#include "dishmotion/core/units.hpp"\n'})
    assert r.returncode == 1 and "not in the layer order" in r.stdout
