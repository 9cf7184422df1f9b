"""Drives, motion and operations from Python."""

import numpy as np
import pytest

import dishmotion as dm
from dishmotion import drives, motion, units


def test_drive_report_and_repr():
    d = drives.medicina_drives()
    z1 = d["Z1"]
    rep = drives.verify(z1.actuator, z1.cycle, units.celsius_to_kelvin(20.0))
    assert rep.passed
    assert len(rep.checks) == 10
    assert [c.name for c in rep.checks][6] == "rms_torque"
    assert "rms_torque" in repr(rep)
    cold = drives.verify(z1.actuator, z1.cycle, units.celsius_to_kelvin(-10.0))
    assert not cold.passed and cold.first_failure == "viscous_friction_torque"
    cycle = drives.MotionCycle("S5", 0.01, 0.014, 0.05, 2.0)
    assert "S5" in repr(cycle)
    with pytest.raises(dm.InputError):
        drives.MotionCycle("S9", 0.01, 0.014, 0.05, 2.0)
    sel = drives.select_motors(z1.actuator, z1.cycle, 293.15, drives.motor_catalog())
    assert sel["passing"] and set(sel["failing"]).isdisjoint(sel["passing"])


def test_drive_set_lookup_names_what_there_is():
    drives_ = drives.medicina_drives()
    assert drives_["Z1"].actuator.name == "Z1"
    with pytest.raises(dm.InputError, match=r"no actuator 'Q9' in the drives .* \(it has Z1, Z2, Z3, X, Y"):
        drives_["Q9"]
    with pytest.raises(dm.InputError, match="ambient = -273.15 °C: must lie in"):
        drives.verify(drives_["Z1"].actuator, drives_["Z1"].cycle, 0.0)


def test_simulation_and_prelimit_stop():
    z1 = drives.medicina_drives()["Z1"].actuator
    s = drives.simulate(z1, 0.04, 0.014, 0.05, 0.5)
    assert s["position"][-1] == pytest.approx(0.04, abs=1e-15)
    # Physics, not the code's own formula: moving against friction costs energy, so the motor's mechanical
    # work over a rest-to-rest move (∫T·ω dt, trapezoidal rule) is positive; the motor never exceeds its peak
    # torque, and the move takes the jerk-limited profile's time by hand (0.04 m at 14 mm/s, 50 mm/s², 0.5 m/s³,
    # with a plateau of acceleration: D/V + V/A + A/J).
    t, torque, w = s["time"], s["torque"], s["motor_speed"]
    work = np.sum(0.5 * (torque[1:] * w[1:] + torque[:-1] * w[:-1]) * np.diff(t))
    assert work > 0
    assert np.abs(torque).max() <= z1.motor.peak_torque
    moving = t[np.abs(s["velocity"]) > 0]
    assert moving.max() - moving.min() == pytest.approx(0.04 / 0.014 + 0.014 / 0.05 + 0.05 / 0.5, abs=0.011)  # two 5 ms samples
    stop = drives.prelimit_stop(z1, 0.014)
    assert stop["stops_before_final_limit"] and stop["distance"] < stop["gap"]


def test_profiles_over_arrays():
    p = motion.ScalarProfile(0.1, motion.Limits(0.014, 0.05, 0.5))
    t = np.linspace(0, p.duration, 1001)
    pos, vel, acc = p.at(t)
    assert pos[-1] == 0.1 and vel[-1] == 0.0
    assert np.abs(vel).max() <= 0.014 * (1 + 1e-9)
    m = motion.SynchronizedMove(np.zeros(3), np.array([0.1, -0.05, 0.0]), [motion.Limits(0.014, 0.05)] * 3)
    P, V, A = m.sample(t.reshape(7, 143) * m.duration / p.duration)
    assert P.shape == (7, 143, 3)
    np.testing.assert_allclose(P[..., 1], -0.5 * P[..., 0], atol=1e-15)  # the straight line
    with pytest.raises(dm.InputError):
        motion.ScalarProfile(-1.0, motion.Limits(0.014, 0.05))


def test_follow_a_program_track():
    # A smooth track from rest to rest (one period: up to 5 mm/s, 2.5 mm/s²) stays within the 0.05 mm tolerance.
    t = np.linspace(0, 4 * np.pi, 63)
    q = (0.01 * (1 - np.cos(0.5 * t)))[:, None] * np.array([1.0, -1.0])
    r = motion.follow(t, q, [motion.Limits(0.014, 0.05)] * 2, [dm.Range(-0.125, 0.125)] * 2, settle=1.0)
    assert r["within_tolerance"]
    assert r["position"].shape[1] == 2
    with pytest.raises(dm.LimitError):
        motion.follow(t, q * 10, [motion.Limits(0.014, 0.05)] * 2, [dm.Range(-0.125, 0.125)] * 2)


def test_operations():
    pos = dm.operations.medicina_positioner()
    plan = pos.plan_focus_change("primary")
    assert plan.state == "transfer to primary"
    assert [s.moves[-1].axis for s in plan.steps][-1] == "ZP"
    b = pos.plan_beam_switch(np.radians(0.1), 5.0, cycles=3)
    # By hand: three cycles of two moves, each followed by the preset's 0.2 s settle and the 5 s dwell.
    assert b.converged
    assert b.total_time == pytest.approx(3 * 2 * (b.move_time + 0.2 + 5.0))
    assert b.on_source_fraction == pytest.approx(2 * 5.0 / (2 * (b.move_time + 0.2 + 5.0)))
    assert b.sustainable and len(b.z_checks) == 3
    with pytest.raises(dm.LimitError):
        pos.plan_setup("KQW", np.radians(95.0))
