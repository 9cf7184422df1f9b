"""End to end: dishmotiond --preset rpa, the RPA XY mount as a service. The directions are checked against D.
Bock's drive equations written out here from presets/rpa-xy-mount.toml (not the library's code), the tracks
against the library's own track planner (the Python module) at the service's clock."""

import datetime
import math
import os
import sys
import time
import tomllib

import pytest

import dishmotion as dm

sys.path.insert(0, os.path.dirname(__file__))
from test_dishmotiond import Daemon, SOURCE  # noqa: E402

IN = 0.0254
with open(os.path.join(SOURCE, "presets", "rpa-xy-mount.toml"), "rb") as f:
    MOUNT = tomllib.load(f)
with open(os.path.join(SOURCE, "presets", "rpa-positioner.toml"), "rb") as f:
    POSITIONER = tomllib.load(f)
TOL_MM = POSITIONER["position_tolerance_mm"]
EL_LIMIT = MOUNT["limits"]["elevation_limit_deg"]


def bock_lengths_mm(az_deg, el_deg):
    """Bock 2000 eqs. 3-4 (XYEW: α = atan2(cos A cos E, sin E), β = asin(sin A cos E)), then eqs. 1-2 per axis:
    x = sqrt(a² + b² − 2ab cos(angle + C) − m²)."""
    A, E = math.radians(az_deg), math.radians(el_deg)
    alpha = math.atan2(math.cos(A) * math.cos(E), math.sin(E))
    beta = math.asin(math.sin(A) * math.cos(E))

    def length(t, angle):
        a, b, C, m = t["a_in"] * IN, t["b_in"] * IN, t["C_rad"], t["m_in"] * IN
        return 1e3 * math.sqrt(a * a + b * b - 2 * a * b * math.cos(angle + C) - m * m)

    return length(MOUNT["x_axis"], alpha), length(MOUNT["y_axis"], beta)


def stroke_mm(axis):
    return [v * 25.4 for v in MOUNT[axis]["stroke_in"]]


@pytest.fixture
def rpa(tmp_path):
    d = Daemon(tmp_path, scale=50, extra=("--preset", "rpa"))
    yield d
    d.stop()


def enable(d):
    d.command("enable")
    d.wait(lambda s: s["summary_state"] == "ENABLED", what="ENABLED")


def lengths(s):
    return {a["name"]: a["actual_mm"] for a in s["axes"]}


def test_point_goes_through_the_mounts_kinematics(rpa):
    d = rpa
    cfg = d.get("/api/v1/config")
    assert cfg["kind"] == "xy" and cfg["xy_mount"]["site"] == "hcro"
    assert [a["name"] for a in d.get("/api/v1/axes")] == ["X", "Y"]
    enable(d)
    for az, el in [(120.0, 50.0), (200.0, 30.0), (10.0, 80.0)]:
        a = d.command("point", az_deg=az, el_deg=el)
        # Its completion first: on a loaded machine the status may still be the previous point's READY.
        d.wait(lambda s: d.get(f"/api/v1/commands/{a['id']}")["completion"] is not None, what=f"point {az}, {el}")
        s = d.wait(lambda s: s["motion_state"] == "READY" and not s["moving"], what=f"on {az}, {el}")
        x, y = bock_lengths_mm(az, el)
        got = lengths(s)
        assert abs(got["X"] - x) <= TOL_MM and abs(got["Y"] - y) <= TOL_MM, (az, el, got, x, y)
        # The direction in the status is the forward kinematics of the actual lengths.
        p = s["pose"]
        assert abs(p["elevation_deg"] - el) < 0.01 and abs((p["azimuth_deg"] - az + 180) % 360 - 180) < 0.01, p


def test_unreachable_directions_are_refused_and_nothing_moves(rpa):
    d = rpa
    enable(d)
    d.command("point", az_deg=180.0, el_deg=60.0)
    before = lengths(d.wait(lambda s: s["motion_state"] == "READY" and not s["moving"]))
    r = d.command("point", expect="rejected", az_deg=0.0, el_deg=EL_LIMIT - 5)
    assert r["code"] == "reach" and f"{EL_LIMIT - 5:.4f}" in r["reason"], r  # the value
    # A direction above the elevation limit whose y length is beyond its stroke (found here from Bock's
    # equations): refused with the value and the limit.
    lo, hi = stroke_mm("y_axis")
    bad = next((az, el) for el in range(int(EL_LIMIT) + 1, 90) for az in (90.0, 270.0)
               if not lo <= bock_lengths_mm(az, el)[1] <= hi)
    r = d.command("point", expect="rejected", az_deg=bad[0], el_deg=bad[1])
    assert r["code"] == "stroke" and "Y = " in r["reason"], r
    # A subreflector's command is not an XY mount's.
    code, r = d.request("POST", "/api/v1/commands", {"command": "setup", "args": {"receiver": "KQW"}})
    assert code == 400 and r["code"] == "argument", r
    time.sleep(0.2)
    after = lengths(d.get("/api/v1/status"))
    assert all(abs(after[k] - before[k]) < 1e-3 for k in before), (before, after)
    code, body = d.request("POST", "/api/v1/commands", {"command": "point", "args": {"az_deg": "north"}})
    assert code == 400 and body["code"] == "argument" and "az_deg" in body["reason"], body


def local_sidereal_deg(unix, lon_deg):
    # IAU 1982 GMST (to ~0.1 s): enough to choose a source that is up.
    jd = unix / 86400.0 + 2440587.5
    return (280.46061837 + 360.98564736629 * (jd - 2451545.0) + lon_deg) % 360


def test_track_follows_a_source(rpa):
    d = rpa
    enable(d)
    cfg = d.get("/api/v1/config")["xy_mount"]
    s = d.get("/api/v1/status")
    # A source an hour east of the meridian, at 30° declination: high in the sky at Hat Creek for hours.
    ra = (local_sidereal_deg(s["time"], cfg["longitude_deg"]) + 15.0) % 360
    dec = 30.0
    a = d.command("track", ra_deg=ra, dec_deg=dec, duration_s=1800)
    d.wait(lambda s: s["motion_state"] == "TRACKING", what="TRACKING")
    mount = dm.rpa_xy_mount()
    # The slew ends and the axes follow the track: compare with the library's plan at the service's clock.
    deadline = time.time() + 30
    while True:
        s = d.get("/api/v1/status")
        utc = datetime.datetime.fromtimestamp(s["time"], datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%f")
        t = dm.track_source(mount, math.radians(ra), math.radians(dec), utc, 1.0, 1.0)
        x, y = t["x"][0] * 1e3, t["y"][0] * 1e3
        got = lengths(s)
        if abs(got["X"] - x) <= TOL_MM and abs(got["Y"] - y) <= TOL_MM:
            break
        assert time.time() < deadline, (got, x, y)
        time.sleep(0.05)
    # It keeps following (the sidereal motion: several mm per simulated minute here).
    time.sleep(1.0)
    s = d.get("/api/v1/status")
    utc = datetime.datetime.fromtimestamp(s["time"], datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%f")
    t = dm.track_source(mount, math.radians(ra), math.radians(dec), utc, 1.0, 1.0)
    got = lengths(s)
    assert abs(got["X"] - t["x"][0] * 1e3) <= 2 * TOL_MM and abs(got["Y"] - t["y"][0] * 1e3) <= 2 * TOL_MM
    assert s["motion_state"] == "TRACKING" and s["active_command"] == a["id"]
    # A source below the horizon is refused with where it is.
    r = d.command("track", expect="rejected", ra_deg=(ra + 180) % 360, dec_deg=-60.0)
    assert r["code"] == "reach", r
    # Stop ends it.
    d.command("stop")
    d.wait(lambda s: s["motion_state"] == "READY" and not s["moving"], what="stopped")


def test_the_rpa_demo_runs_to_the_end(tmp_path):
    d = Daemon(tmp_path, scale=200, extra=("--preset", "rpa", "--demo"))
    try:
        lines = []
        deadline = time.time() + 60
        while time.time() < deadline:
            line = d.proc.stdout.readline()
            lines.append(line)
            if "demo done" in line:
                break
        text = "".join(lines)
        assert "demo done" in text, text
        assert "> point " in text and "> track " in text and "PARKED" in text, text
        assert "rejected" not in text.split("> track ")[-1], text
    finally:
        d.stop()


def test_the_ctl_client_points_and_follows(rpa):
    d = rpa
    ctl = d.ctl
    assert ctl("enable").returncode == 0
    d.wait(lambda s: s["summary_state"] == "ENABLED")
    r = ctl("point", "150", "40")
    assert r.returncode == 0, r
    d.wait(lambda s: s["motion_state"] == "READY" and not s["moving"])
    r = ctl("status")
    assert r.returncode == 0 and "pointing  azimuth 150.0" in r.stdout and "elevation 40.0" in r.stdout, r.stdout
    r = ctl("point", "150", "2")
    assert r.returncode == 3 and "elevation limit" in r.stdout, r
    # Polaris is always up at Hat Creek.
    r = ctl("follow", "37.954", "89.264", "--duration-s", "60")
    assert r.returncode == 0, r
    d.wait(lambda s: s["motion_state"] == "TRACKING")
    r = ctl("setup", "KQW")
    assert r.returncode == 2 and "XY mount" in r.stdout + r.stderr, r
