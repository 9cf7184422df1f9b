"""The Python module and the command-line tool give the same numbers on the same inputs."""

import numpy as np
import pytest

import dishmotion as dm
from dishmotion import units


def test_inverse_equals_cli(cli_json, medicina):
    for model in ("exact", "linear"):
        j = cli_json("subreflector", "inverse", "--x-mm", 10, "--y-mm", -20, "--z-mm", 15, "--theta-x-deg", 1.5,
                     "--theta-y-deg", -2, "--model", model)
        pose = np.array([0.010, -0.020, 0.015, units.deg_to_rad(1.5), units.deg_to_rad(-2.0)])
        a = units.m_to_mm(medicina.inverse_many(pose, model=model))
        for name, v in zip(medicina.actuator_names, a):
            assert j[name + "_mm"] == pytest.approx(v, abs=1e-9)


def test_forward_equals_cli(cli_json, medicina):
    j = cli_json("subreflector", "forward", "--ax-mm", 10, "--ay-mm", 20, "--az1-mm", 30, "--az2-mm", 5, "--az3-mm", 1)
    f = medicina.forward(units.mm_to_m(np.array([10.0, 20.0, 30.0, 5.0, 1.0])))
    assert f.converged
    assert j["x_mm"] == pytest.approx(units.m_to_mm(f.pose.x), abs=1e-9)
    assert j["theta_y_deg"] == pytest.approx(units.rad_to_deg(f.pose.theta_y), abs=1e-9)


def test_xy_equals_cli(cli_json):
    j = cli_json("xy", "inverse", "--az-deg", 30, "--el-deg", 45)
    r = dm.rpa_xy_mount().evaluate(units.deg_to_rad(30.0), units.deg_to_rad(45.0))
    assert j["x_in"] == pytest.approx(float(units.m_to_in(r["x"])), abs=1e-9)
    assert j["dy_del_in_per_deg"] == pytest.approx(float(units.m_to_in(r["dy_del"]) * np.pi / 180), abs=1e-9)


def test_drive_report_equals_cli(cli_json):
    j = cli_json("drives", "report")
    z1 = next(r for r in j if r["actuator"] == "Z1")
    d = dm.drives.medicina_drives()["Z1"]
    rep = dm.drives.verify(d.actuator, d.cycle, 293.15)
    for c_cli, c in zip(z1["checks"], rep.checks):
        assert c_cli["name"] == c.name
        assert c_cli["value"] == pytest.approx(c.value, rel=1e-12)
        assert c_cli["pass"] == c.passed


def test_beam_switch_equals_cli(cli_json):
    j = cli_json("plan", "beam-switch", "--throw-deg", 0.1, "--dwell-s", 5)
    b = dm.operations.medicina_positioner().plan_beam_switch(units.deg_to_rad(0.1), 5.0)
    assert j["cycle_time_s"] == pytest.approx(b.cycle_time, rel=1e-12)
    assert j["on_source_fraction"] == pytest.approx(b.on_source_fraction, rel=1e-12)


def test_errors_match_cli(cli, medicina):
    code, out, err = cli("subreflector", "inverse", "--x-mm", 75, "--y-mm", 0, "--z-mm", 0, "--theta-x-deg", 0,
                         "--theta-y-deg", 0)
    assert code == 3
    with pytest.raises(dm.LimitError) as e:
        medicina.inverse(dm.Pose(x=0.075))
    assert str(e.value) in err
