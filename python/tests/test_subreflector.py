"""The subreflector from Python: the C++ results, array shapes, round trips, errors."""

import numpy as np
import pytest

import dishmotion as dm
from dishmotion import units


def test_inverse_many_equals_single_calls_for_any_shape(medicina, random_poses):
    flat = medicina.inverse_many(random_poses)
    assert flat.shape == (10_000, 5)
    # The array call uses vector sin/cos (4 ulp): equal to the single call to rounding.
    for i in range(0, 10_000, 97):
        single = medicina.inverse(dm.Pose(*random_poses[i]))
        np.testing.assert_allclose(flat[i], single, rtol=0, atol=1e-15)
    for shape in [(5,), (1, 5), (2, 3, 5), (4, 1, 2, 5)]:
        p = random_poses[: int(np.prod(shape[:-1]))].reshape(shape)
        out = medicina.inverse_many(p)
        assert out.shape == shape[:-1] + (5,)
        np.testing.assert_array_equal(out.reshape(-1, 5), flat[: int(np.prod(shape[:-1]))])
    empty = medicina.inverse_many(np.zeros((0, 5)))
    assert empty.shape == (0, 5)
    # Fortran order, float32 and integer input are converted.
    np.testing.assert_allclose(medicina.inverse_many(np.asfortranarray(random_poses[:10])), flat[:10])
    np.testing.assert_allclose(medicina.inverse_many(random_poses[:10].astype(np.float32)), flat[:10], atol=1e-7)


def test_round_trip_forward_of_inverse(medicina, random_poses):
    for model in ("exact", "linear"):
        a = medicina.inverse_many(random_poses, model=model)
        f = medicina.forward_many(a, model=model)
        assert f["converged"].all()
        assert f["pose"].shape == random_poses.shape
        np.testing.assert_allclose(f["pose"], random_poses, atol=1e-11)
        assert f["iterations"].dtype.kind == "i"


def test_known_figures(medicina):
    # Rotation about the focus by 4°: the report's §5 (AZ1 87.095 mm, AY 21.886 mm, exact model).
    pose = medicina.resolve(dm.Pose(theta_x=units.deg_to_rad(4.0)), pivot="focus")
    a = units.m_to_mm(medicina.inverse(pose))
    assert a[1] == pytest.approx(21.886, abs=1e-3)
    assert a[2] == pytest.approx(87.095, abs=1e-3)
    assert medicina.focus_distance == pytest.approx(0.3107)
    figures = {f.name: f for f in dm.section5_figures(medicina)}
    assert figures["arc_y_mm"].value == pytest.approx(0.596, abs=5e-4)
    table = dm.feed_table(medicina)
    assert len(table) == 36
    assert table.readings("combined").shape == (36, 5)
    np.testing.assert_allclose(table.readings("combined"), table.readings("simple_x") + table.readings("simple_y"),
                               atol=1e-15)


def test_errors_are_the_librarys(medicina):
    with pytest.raises(dm.LimitError) as e:
        medicina.inverse(dm.Pose(x=0.075))
    assert "x = 75 mm is outside its virtual-axis limit [-70, 70] mm" in str(e.value)
    assert e.value.quantity == "x"
    assert e.value.value == pytest.approx(0.075)
    assert e.value.upper == pytest.approx(0.07)
    assert isinstance(e.value, ValueError) and isinstance(e.value, dm.Error)
    bad = np.zeros((4, 5))
    bad[2, 0] = 0.075
    with pytest.raises(dm.LimitError, match="element 2: x = 75 mm"):
        medicina.inverse_many(bad)
    bad[2, 0] = np.nan
    with pytest.raises(dm.InputError, match="element 2"):
        medicina.inverse_many(bad)
    with pytest.raises(dm.InputError, match="last dimension must be 5"):
        medicina.inverse_many(np.zeros((3, 4)))
    with pytest.raises(dm.InputError, match="model"):
        medicina.inverse(dm.Pose(), model="approximate")
    with pytest.raises(dm.InputError):
        medicina.forward(np.zeros(4))
    with pytest.raises(dm.ConfigError) as c:
        dm.parse_subreflector('name = "x"\n[linear_model\n', "bad.toml")
    assert c.value.line == 2 and c.value.source == "bad.toml"


def test_hexapod_takes_six_coordinates():
    h = dm.hexapod_example()
    assert len(h.dof_names) == 6
    out = h.inverse_many(np.zeros((3, 6)))
    assert out.shape == (3, 6)
    np.testing.assert_array_equal(out, 0.0)  # the alignment pose reads the home readings (zero here)
    # Random six-coordinate poses within 1 mm and 0.05° go there and back.
    rng = np.random.default_rng(6)
    poses = np.concatenate([rng.uniform(-1e-3, 1e-3, (200, 3)), rng.uniform(-8.7e-4, 8.7e-4, (200, 3))], axis=1)
    back = h.forward_many(h.inverse_many(poses))
    assert back["converged"].all()
    np.testing.assert_allclose(back["pose"], poses, rtol=0, atol=1e-12)


def test_elevation_tracking(medicina):
    receivers = {r.code: r for r in dm.medicina_receivers()}
    kqw = receivers["KQW"]
    el = np.radians([10.0, 45.0, 80.0])
    r = dm.readings_at(medicina, kqw, el)
    assert r.shape == (3, 5)
    c = kqw.coefficients_mm_per_deg()["AZ1"]
    e = 45.0
    assert units.m_to_mm(r[1, 2]) == pytest.approx(sum(c[k] * e**k for k in range(5)), abs=1e-9)
    with pytest.raises(dm.LimitError):
        dm.readings_at(medicina, kqw, np.radians([45.0, 95.0]))
    cassegrain = [t for t in receivers.values() if t.focus == "secondary"]
    # Two models against each other: the linear and exact kinematics see the same feed offsets.
    fe = dm.fit_pivot_distance(medicina, cassegrain, np.radians(45.0))
    fl = dm.fit_pivot_distance(medicina, cassegrain, np.radians(45.0), model="linear")
    assert fe.converged and fl.converged and fe.receivers == len(cassegrain) == 5
    assert units.m_to_mm(fe.joint.distance) == pytest.approx(units.m_to_mm(fl.joint.distance), abs=1.0)
    assert fe.joint.residual < 2e-4
    assert fe.theta_x is not None and fe.theta_y is not None
    with pytest.raises(dm.InputError):
        dm.fit_pivot_distance(medicina, cassegrain[:1], np.radians(45.0))
    pp = dm.to_pose_polynomials(medicina, kqw)
    assert pp.converged and pp.position_fit_error < 1e-8
    text = dm.format_laser_tracker(cassegrain)
    back = dm.parse_laser_tracker(text)
    assert [t.code for t in back] == ["P0", "P3a", "P3b", "P8", "P6"]
    with pytest.raises(dm.ConfigError) as err:
        dm.parse_laser_tracker("P0\nZ1 = 1,0*Eq\n", "axis.txt")
    assert err.value.line == 2


def test_files_that_are_not_utf8_are_config_errors_with_their_line(tmp_path):
    # The audit: such a file raised UnicodeDecodeError (the message quoted the bad bytes); it must be the
    # library's ConfigError, at the line of the first bad byte, for every reader.
    tracker = tmp_path / "tracker.txt"
    tracker.write_bytes(b"P0\nX = 1\nY = 1,0\xff\n")
    with pytest.raises(dm.ConfigError) as err:
        dm.load_laser_tracker(str(tracker))
    assert err.value.line == 3 and err.value.source == str(tracker)
    assert "not UTF-8 text (byte 0xFF at column 8)" in str(err.value)
    drives = tmp_path / "drives.toml"
    drives.write_bytes(b'name = "d"\n# caf\xe9\n')
    with pytest.raises(dm.ConfigError) as err:
        dm.drives.load_drives(str(drives))
    assert err.value.line == 2 and "not UTF-8" in str(err.value)
    with pytest.raises(dm.ConfigError) as err:
        dm.load_laser_tracker(str(tmp_path / "missing.txt"))
    assert "cannot open" in str(err.value)
