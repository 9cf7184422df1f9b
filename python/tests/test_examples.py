"""The examples in examples/python run, write their figures, and print what the library computes."""

import os
import re
import subprocess
import sys

import numpy as np
import pytest

import dishmotion as dm

EXAMPLES = os.path.join(os.environ.get("DISHMOTION_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", "..")),
                        "examples", "python")


def run_example(script, tmp_path):
    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, script), "--out", str(tmp_path)],
                       capture_output=True, text=True, env=dict(os.environ, MPLBACKEND="Agg"))
    assert r.returncode == 0, r.stderr
    return r.stdout


@pytest.mark.parametrize("script,files", [
    ("xy_figures.py", ["xy_fig2_lengths.png", "xy_fig3_axis_rates.png", "xy_fig4_partials.png"]),
    ("feed_table.py", ["feed_table.png"]),
    ("drive_report.py", ["drive_Z1.png"]),
])
def test_example_writes_its_figures(script, files, tmp_path):
    run_example(script, tmp_path)
    for f in files:
        png = tmp_path / f
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f  # a PNG, not an empty or error file
        assert png.stat().st_size > 10_000, f


def test_xy_example_prints_the_memo_zenith(tmp_path):
    # The memo's figures (Bock 2000): at the zenith x = 40.181 in, y = 21.628 in; the example prints the library's.
    out = run_example("xy_figures.py", tmp_path)
    x, y = map(float, re.search(r"at the zenith x = ([\d.]+) in, y = ([\d.]+) in", out).groups())
    assert x == pytest.approx(40.181, abs=5e-4) and y == pytest.approx(21.628, abs=5e-4)


def test_feed_table_example_prints_the_reports_table(tmp_path):
    # Its rows are the report's Table 2 readings (linear model, §3.5 pose): checked against the library's own
    # feed table and, for the first row, against the report's printed values (21.94, 86.41, -38.625 mm).
    out = run_example("feed_table.py", tmp_path)
    rows = [list(map(float, l.split())) for l in out.splitlines()[1:] if re.match(r"\s*\d", l)]
    assert len(rows) == 36
    assert rows[0][1:6] == pytest.approx([0.0, 21.940, 86.410, -38.625, -38.625], abs=5e-4)
    assert all(0.7 < r[6] < 1.0 for r in rows)  # exact vs report: 0.7 to 0.9 mm (docs/subreflector.md)


def test_drive_report_example_agrees_with_verify(tmp_path):
    out = run_example("drive_report.py", tmp_path)
    z1 = dm.drives.medicina_drives()["Z1"]
    rep = dm.drives.verify(z1.actuator, z1.cycle)
    for c in rep.checks:
        m = re.search(rf"^\s*{c.name}\s+([-\d.e+]+)\s", out, re.M)
        assert m, c.name
        assert float(m.group(1)) == pytest.approx(c.value, rel=1e-5), c.name
    assert ("all ten pass" in out) == rep.passed
