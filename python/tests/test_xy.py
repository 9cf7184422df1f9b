"""The XY mount from Python: arrays of any shape, keyholes as a status, agreement with single calls."""

import numpy as np
import pytest

import dishmotion as dm
from dishmotion import units


@pytest.fixture(scope="module")
def rpa():
    return dm.rpa_xy_mount()


def test_zenith_figure(rpa):
    p = rpa.inverse(0.0, np.pi / 2)
    assert units.m_to_in(p.x) == pytest.approx(40.1810, abs=1e-4)
    assert units.m_to_in(p.y) == pytest.approx(21.6279, abs=1e-4)


def test_evaluate_equals_single_calls_and_broadcasts(rpa):
    rng = np.random.default_rng(3)
    az = rng.uniform(0, 2 * np.pi, 2000)
    el = rng.uniform(np.radians(20), np.radians(89), 2000)
    r = rpa.evaluate(az, el)
    ok = r["status"] == dm.POINT_OK
    assert ok.sum() > 1500
    for i in np.flatnonzero(ok)[::97]:
        p = rpa.inverse(az[i], el[i])
        assert r["x"][i] == p.x and r["y"][i] == p.y
        assert r["dx_daz"][i] == p.dx_daz and r["dbeta_del"][i] == p.dbeta_del
    # Broadcasting: a grid from a row and a column.
    A, E = np.radians(np.arange(0, 360, 10.0))[None, :], np.radians(np.arange(10, 90, 10.0))[:, None]
    g = rpa.evaluate(A, E)
    assert g["x"].shape == (8, 36)
    # Round trip through the forward equations where there is a solution.
    az2, el2 = rpa.forward(r["x"][ok], r["y"][ok])
    dz = np.angle(np.exp(1j * (az2 - az[ok])))
    assert np.abs(el2 - el[ok]).max() < 1e-9
    assert np.abs(dz * np.cos(el[ok])).max() < 1e-9


def test_keyholes_are_a_status_not_a_guess(rpa):
    r = rpa.evaluate(np.radians([90.0, 270.0]), [0.0, 0.0])
    assert (r["status"] == dm.POINT_KEYHOLE).all()
    assert np.isnan(r["x"]).all()
    with pytest.raises(dm.SingularityError):
        rpa.inverse(np.radians(90.0), 0.0)
    with pytest.raises(dm.InputError, match="element 1"):
        rpa.evaluate([0.0, 0.0], [0.5, 2.0])
    with pytest.raises(dm.LimitError):
        rpa.x_axis.length(np.array([0.0, 10.0]))


def test_partials_against_finite_differences(rpa):
    az, el, h = np.radians(30.0), np.radians(50.0), 1e-6
    r = rpa.evaluate(az, el)
    fd = (rpa.evaluate(az + h, el)["x"] - rpa.evaluate(az - h, el)["x"]) / (2 * h)
    assert float(r["dx_daz"]) == pytest.approx(float(fd), rel=1e-6)


def test_track_source(rpa):
    t = dm.track_source(rpa, np.radians(83.633), np.radians(22.0145), "2026-12-14T05:00:00", 600.0, 60.0)
    assert len(t["utc"]) == 11 and t["utc"][0].startswith("2026-12-14T05:00:00")
    # The lengths are the mount's at the track's directions (the track and evaluate, two paths).
    r = rpa.evaluate(t["az"], t["el"])
    np.testing.assert_allclose(t["x"], r["x"], rtol=0, atol=1e-12)
    # Physics: a fixed source moves along its diurnal circle by 2·asin(cos δ·sin(Δh/2)) in Δh of hour angle,
    # Δh = 60 s of sidereal time (1.0027379 × 15"/s); refraction changes it by well under 0.2 %.
    dec, dh = np.radians(22.0145), 60.0 * 1.00273790935 * 2 * np.pi / 86400.0
    expected = 2 * np.arcsin(np.cos(dec) * np.sin(dh / 2))
    a, e = t["az"], t["el"]
    sep = np.arccos(np.clip(np.sin(e[1:]) * np.sin(e[:-1]) + np.cos(e[1:]) * np.cos(e[:-1]) * np.cos(np.diff(a)), -1, 1))
    np.testing.assert_allclose(sep, expected, rtol=2e-3)
    with pytest.raises(dm.InputError):
        dm.track_source(rpa, 0.0, 0.0, "not a date", 10.0, 1.0)
