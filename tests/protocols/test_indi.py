"""INDI (docs/protocols.md): the driver indi_dishmotion under Debian's indiserver, driven headless with indi_setprop,
indi_eval and indi_getprop (indi-bin) against a real dishmotiond serving the RPA XY mount. The driver is a client
of the service's API: what indi_getprop reads back must be what the service's status says."""

import math
import os
import signal
import subprocess
import time

import pytest

from helpers import FrontDaemon, free_port

DRIVER = os.path.join(os.path.dirname(os.environ["DISHMOTIOND"]), "indi_dishmotion")
DEV = "Dishmotion XY"


class Indi:
    def __init__(self, tmp, service):
        self.port = free_port()
        env = dict(os.environ, HOME=str(tmp), DISHMOTION_URL=service.url,
                   DISHMOTION_TOKEN_FILE=os.path.join(service.state, "token"))
        self.proc = subprocess.Popen(["indiserver", "-p", str(self.port), DRIVER], env=env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 10
        while time.time() < deadline:
            if subprocess.run(["indi_getprop", "-p", str(self.port), "-t", "1", f"{DEV}.CONNECTION.CONNECT"],
                              capture_output=True, timeout=10).returncode == 0:
                return
            time.sleep(0.2)
        raise AssertionError("indiserver did not come up: " + self.proc.stderr.read())

    def set(self, spec):
        r = subprocess.run(["indi_setprop", "-p", str(self.port), f"{DEV}.{spec}"], capture_output=True, text=True,
                           timeout=10)
        assert r.returncode == 0, r.stderr

    def wait(self, prop, state=1, timeout=60):
        """indi_eval -w until PROP's state is `state` (0 Idle, 1 Ok, 2 Busy, 3 Alert), bounded in time."""
        r = subprocess.run(["indi_eval", "-p", str(self.port), "-t", "10", "-w", f'"{DEV}.{prop}._STATE"=={state}'],
                           capture_output=True, text=True, timeout=timeout)
        assert r.returncode == 0, r.stdout + r.stderr

    def get(self, prop):
        r = subprocess.run(["indi_getprop", "-p", str(self.port), f"{DEV}.{prop}.*"], capture_output=True, text=True,
                           timeout=10)
        assert r.returncode == 0, r.stderr
        out = {}
        for line in r.stdout.splitlines():
            key, _, value = line.partition("=")
            out[key.split(".")[-1]] = value
        return out

    def stop(self):
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


@pytest.fixture
def indi(tmp_path):
    d = FrontDaemon(tmp_path, scale=10, extra=("--preset", "rpa"))
    i = None
    try:
        d.command("enable")
        d.wait(lambda s: s["summary_state"] == "ENABLED", what="ENABLED")
        i = Indi(tmp_path, d)
        yield d, i
    finally:
        if i:
            i.stop()
        d.stop()


def test_indi_connects_slews_tracks_aborts_and_parks_through_the_service(indi):
    d, i = indi
    i.set("CONNECTION.CONNECT=On")
    i.wait("CONNECTION")
    site = i.get("GEOGRAPHIC_COORD")
    cfg = d.get("/api/v1/config")["xy_mount"]
    assert float(site["LAT"]) == pytest.approx(cfg["latitude_deg"], abs=1e-9)

    # AZ/ALT: a slew through the mount's kinematics; read back as the service's direction.
    i.set("HORIZONTAL_COORD.AZ;ALT=200;40")
    time.sleep(0.5)
    i.wait("HORIZONTAL_COORD")
    h = i.get("HORIZONTAL_COORD")
    pose = d.get("/api/v1/status")["pose"]
    assert float(h["AZ"]) == pytest.approx(pose["azimuth_deg"] % 360, abs=0.01)
    assert float(h["ALT"]) == pytest.approx(pose["elevation_deg"], abs=0.01)
    assert float(h["AZ"]) == pytest.approx(200.0, abs=0.02) and float(h["ALT"]) == pytest.approx(40.0, abs=0.02)

    # RA/DEC with tracking: the service's `track` follows the source (on its clock, ten times real time).
    eq = i.get("EQUATORIAL_EOD_COORD")
    ra, dec = (float(eq["RA"]) + 0.3) % 24.0, 50.0
    i.set("ON_COORD_SET.TRACK=On")
    i.set(f"EQUATORIAL_EOD_COORD.RA;DEC={ra};{dec}")
    time.sleep(0.5)
    i.wait("EQUATORIAL_EOD_COORD")
    s = d.get("/api/v1/status")
    assert s["motion_state"] == "TRACKING"
    assert i.get("TELESCOPE_TRACK_STATE")["TRACK_ON"] == "On"
    time.sleep(2.0)  # 20 s of the sky's motion: still on the source
    eq = i.get("EQUATORIAL_EOD_COORD")
    # Within 1': INDI's libnova (geometric) against the service's ERFA (refraction included) and 5-s points.
    assert abs((float(eq["RA"]) - ra + 12) % 24 - 12) * 15 * math.cos(math.radians(dec)) < 1 / 60
    assert abs(float(eq["DEC"]) - dec) < 1 / 60
    h = i.get("HORIZONTAL_COORD")
    pose = d.get("/api/v1/status")["pose"]
    # The driver polls every 250 ms of real time, 2.5 s of the sky moving on the service's clock (≈0.04°).
    assert float(h["ALT"]) == pytest.approx(pose["elevation_deg"], abs=0.1)

    # Abort: the service stops.
    i.set("TELESCOPE_ABORT_MOTION.ABORT=On")
    d.wait(lambda st: not st["moving"] and st["motion_state"] == "READY", what="stopped")
    # Park: the stow at the zenith.
    i.set("TELESCOPE_PARK.PARK=On")
    time.sleep(0.5)
    i.wait("TELESCOPE_PARK")
    assert d.get("/api/v1/status")["motion_state"] == "PARKED"
    assert i.get("TELESCOPE_PARK")["PARK"] == "On"
    assert float(i.get("HORIZONTAL_COORD")["ALT"]) == pytest.approx(90.0, abs=0.01)


def test_an_unreachable_slew_is_refused_with_the_services_reason(indi):
    d, i = indi
    i.set("CONNECTION.CONNECT=On")
    i.wait("CONNECTION")
    before = d.get("/api/v1/status")["axes"]
    i.set("HORIZONTAL_COORD.AZ;ALT=100;5")  # below the elevation limit
    time.sleep(0.5)
    i.wait("HORIZONTAL_COORD", state=3)
    assert [a["demand_mm"] for a in d.get("/api/v1/status")["axes"]] == [a["demand_mm"] for a in before]
    ev = d.get("/api/v1/events?since=0")
    assert any(e["kind"] == "rejection" and "point from http" in e["text"] for e in ev)


def test_a_bad_token_file_or_a_service_gone_leaves_the_driver_running(tmp_path):
    d = FrontDaemon(tmp_path, scale=10, extra=("--preset", "rpa"))
    i = None
    try:
        i = Indi(tmp_path, d)
        # A token file that does not exist: the connection fails (Alert), nothing is sent.
        i.set(f"DISHMOTION_SERVICE.URL;TOKEN_FILE={d.url};{tmp_path}/no-such-token")
        i.set("CONNECTION.CONNECT=On")
        i.wait("CONNECTION", state=3, timeout=30)
        # A URL that is not http://HOST:PORT: the same.
        i.set("DISHMOTION_SERVICE.URL;TOKEN_FILE=ftp://x;" + os.path.join(d.state, "token"))
        i.set("CONNECTION.CONNECT=On")
        i.wait("CONNECTION", state=3, timeout=30)
        # The right ones: connected; then the service goes away: the driver reports it and keeps serving INDI.
        i.set(f"DISHMOTION_SERVICE.URL;TOKEN_FILE={d.url};" + os.path.join(d.state, "token"))
        i.set("CONNECTION.CONNECT=On")
        i.wait("CONNECTION")
        d.stop()
        time.sleep(1.0)
        i.set("HORIZONTAL_COORD.AZ;ALT=200;40")
        i.wait("HORIZONTAL_COORD", state=3, timeout=30)
        assert i.proc.poll() is None
        assert "DRIVER_INFO" in subprocess.run(["indi_getprop", "-p", str(i.port), f"{DEV}.DRIVER_INFO.*"],
                                               capture_output=True, text=True, timeout=10).stdout
    finally:
        if i:
            i.stop()
        d.stop()
