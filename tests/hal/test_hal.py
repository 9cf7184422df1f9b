"""The drives through LinuxCNC's HAL (docs/hardware.md), end to end: a real HAL session on the shipped simulated
plant (scripts/hal-sim.sh packaging/hal/sim-*.hal: LinuxCNC's pid, limit2, integ, wcomp, watchdog and
estop_latch), a real dishmotiond --drives hal on a free loopback port with a temporary state directory, driven
over its HTTP API; HAL's side read and set with halcmd. Every process is stopped by its pid, also on failure.

One HAL per machine (its shared memory has a fixed key): ctest runs this suite alone (RESOURCE_LOCK hal).
The motion tests run on a copy of the Medicina positioner with four times its speeds, accelerations and jerks
(the plumbing is what is tested here, in real time; the preset's own figures are tests/service's): a focus
change takes about 20 s instead of 80."""

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "service"))
from test_dishmotiond import Daemon, FC, POS, TOL_MM, axes_mm  # noqa: E402

SOURCE = os.environ["DISHMOTION_SOURCE_DIR"]
DAEMON = os.environ["DISHMOTIOND"]
HAL_SIM = os.path.join(SOURCE, "scripts", "hal-sim.sh")
SPEEDUP = 4


def halcmd(*args, check=True):
    r = subprocess.run([HAL_SIM, "halcmd", *args], capture_output=True, text=True, timeout=20)
    if check:
        assert r.returncode == 0, (args, r.stdout, r.stderr)
    return r.stdout


def getp(name):
    """A pin's value ("TRUE"/"FALSE" or a number) through halcmd getp."""
    return halcmd("getp", name).strip().splitlines()[-1].strip()


def gets(name):
    return halcmd("gets", name).strip().splitlines()[-1].strip()


def wait_for(pred, timeout_s, what):
    t = time.time()
    while time.time() - t < timeout_s:
        v = pred()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


class HalSession:
    """scripts/hal-sim.sh on `hal_file`, in the foreground; ready once it prints "HAL ready"."""

    def __init__(self, hal_file):
        self.proc = subprocess.Popen([HAL_SIM, hal_file], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.lines = []
        ready = threading.Event()

        def read():
            for line in self.proc.stdout:
                self.lines.append(line)
                if line.strip() == "HAL ready":
                    ready.set()

        threading.Thread(target=read, daemon=True).start()
        if not ready.wait(60):
            self.stop()
            raise AssertionError("HAL did not start: " + "".join(self.lines))

    def stop(self):
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=40)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


def fast_positioner(tmp):
    """The Medicina positioner with SPEEDUP times its speeds, accelerations and jerks; a configuration file
    naming it, and the HAL file of its simulated plant (dishmotiond --print-hal-sim)."""
    with open(os.path.join(SOURCE, "presets", "medicina-positioner.toml")) as f:
        text = f.read()
    text = re.sub(r"speed_mm_s = \[0\.01, (\d+)\]", lambda m: f"speed_mm_s = [0.01, {int(m.group(1)) * SPEEDUP}]", text)
    for key in ("acceleration_mm_s2", "jerk_mm_s3"):
        text = re.sub(key + r" = (\d+)", lambda m, k=key: f"{k} = {int(m.group(1)) * SPEEDUP}", text)
    positioner = tmp / "fast-positioner.toml"
    positioner.write_text(text)
    config = tmp / "service.toml"
    # On a loaded CI machine HAL's servo thread (not real time here: rtapi_app runs as an unprivileged user)
    # may stall for a tenth of a second, the simulated plant with it: the heartbeat watched over 50 periods
    # (0.5 s, not the default 10) and a following error of 20 mm allowed (not 5; at this positioner's four
    # times the preset's speeds a 0.1 s stall lags ZP by 5 mm). The link-loss check still sees a stopped
    # thread within the periods; the positions are checked against the receivers' tolerance once settled.
    config.write_text(f'preset = "medicina"\npositioner_file = "{positioner}"\ndrives = "hal"\n'
                      'hal_heartbeat_periods = 50\nfollowing_error_mm = 20\n')
    hal = tmp / "sim-fast.hal"
    r = subprocess.run([DAEMON, "--config", str(config), "--print-hal-sim"], capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 0, r.stderr
    hal.write_text(r.stdout)
    return config, hal


@pytest.fixture
def medicina_hal(tmp_path):
    config, hal_file = fast_positioner(tmp_path)
    hal = HalSession(str(hal_file))
    daemons = []

    def start(*extra):
        d = Daemon(tmp_path / f"d{len(daemons)}", scale=1, extra=("--config", str(config), *extra))
        daemons.append(d)
        return d

    try:
        yield hal, start
    finally:
        for d in daemons:
            d.stop()
        hal.stop()


def enable(d):
    d.command("set_elevation", elevation_deg=45.0)
    d.command("enable")
    return d.wait(lambda s: s["summary_state"] == "ENABLED", timeout_s=10, what="ENABLED")


def names():
    return list(POS.positions_for("KQW", 0.8).keys())


def test_the_shipped_hal_files_are_what_the_presets_give():
    for preset in ("medicina", "rpa"):
        r = subprocess.run([DAEMON, "--preset", preset, "--print-hal-sim"], capture_output=True, text=True,
                           timeout=30)
        assert r.returncode == 0, r.stderr
        with open(os.path.join(SOURCE, "packaging", "hal", f"sim-{preset}.hal")) as f:
            assert f.read() == r.stdout, f"packaging/hal/sim-{preset}.hal is not dishmotiond --print-hal-sim's"


def test_without_a_running_hal_it_exits_2_and_says_how_to_start_one(tmp_path):
    r = subprocess.run([DAEMON, "--drives", "hal", "--state-dir", str(tmp_path / "s"), "--listen", "127.0.0.1:0"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "HAL is not running" in r.stderr and "hal-sim.sh" in r.stderr, r.stderr


def test_the_positioner_through_hal_setup_tracking_and_a_focus_change(medicina_hal):
    hal, start = medicina_hal
    d = start()
    pins = halcmd("show", "pin", "dishmotion")
    for n in names():
        for pin in ("motor-pos-cmd", "motor-vel-cmd", "amp-enable-out", "motor-pos-fb", "amp-fault-in",
                    "pos-lim-sw-in", "neg-lim-sw-in", "current-in", "temperature-in"):
            assert f"dishmotion.{n}.{pin}" in pins, (n, pin)
    s = d.get("/api/v1/status")
    assert all(a["current_a"] is None and a["winding_temperature_c"] is None for a in s["axes"]), s["axes"]
    enable(d)
    for n in names():
        assert getp(f"dishmotion.{n}.amp-enable-out") == "TRUE", n
    d.command("setup", receiver="KQW")
    s = d.wait(lambda s: s["motion_state"] == "READY", timeout_s=60, what="READY at KQW")
    want = POS.positions_for("KQW", math.radians(45.0))
    for n in names():
        fb = float(getp(f"dishmotion.{n}.motor-pos-fb"))  # [mm], HAL's own reading
        assert abs(fb - want[n] * 1e3) <= TOL_MM, (n, fb, want[n] * 1e3)
    # Elevation tracking 10° → 80°.
    d.command("elevation_tracking", on=True)
    d.wait(lambda s: s["motion_state"] == "TRACKING", timeout_s=10, what="TRACKING")
    for el in (10.0, 80.0):
        d.command("set_elevation", elevation_deg=el)
        want = POS.positions_for("KQW", math.radians(el))
        d.wait(lambda s: all(abs(v - want[n] * 1e3) <= TOL_MM for n, v in axes_mm(s).items()), timeout_s=60,
               what=f"on KQW's positions at {el}°")
    # A focus change to XXP and back: the interlocks in every recorded sample, demands and HAL's feedback.
    d.command("set_elevation", elevation_deg=45.0)
    d.command("focus_change", to="primary", receiver="XXP")
    d.wait(lambda s: s["motion_state"] == "READY" and s["receiver"] == "XXP", timeout_s=120, what="at XXP")
    d.command("set_elevation", elevation_deg=45.0)
    d.command("focus_change", to="secondary", receiver="KQW")
    d.wait(lambda s: s["motion_state"] in ("READY", "TRACKING") and s["receiver"] == "KQW", timeout_s=120,
           what="back at KQW")
    time.sleep(0.3)
    by_time = {}
    for t, axis, demand, actual in d.db().execute("SELECT time, axis, demand, actual FROM telemetry"):
        by_time.setdefault(t, {})[axis] = (demand, actual)
    went_down = False
    for t, ax in by_time.items():
        for k in (0, 1):
            zp, ay = ax["ZP"][k] * 1e3, ax["AY"][k] * 1e3
            if zp < FC["zp_retracted_mm"] - FC["interlock_tolerance_mm"] * k:
                went_down = True
                assert ay >= FC["ay_clear_mm"] - FC["interlock_tolerance_mm"] * k - 1e-9, (t, k, zp, ay)
    assert went_down
    s = d.get("/api/v1/status")
    assert s["faults"] == [] and s["guard_refusals"] == 0, s


def test_faults_from_hal_pins(medicina_hal):
    hal, start = medicina_hal
    d = start()
    enable(d)

    def fault_is(kind):
        return lambda s: s["summary_state"] == "FAULT" and kind in s["faults"]

    def recover():
        d.command("reset")
        d.wait(lambda s: s["summary_state"] != "FAULT", timeout_s=10, what="reset")
        enable(d)

    # What needs a simulation is refused on real drives, with its code.
    code, a = d.request("POST", "/api/v1/commands", {"command": "simulate_fault", "args": {"axis": "AX", "kind": "drive_fault"}})
    assert a["answer"] == "rejected" and a["code"] == "argument" and "real" in a["reason"], a
    # A drive's fault (amp-fault-in on AZ2) while AZ1 moves: FAULT, every amplifier off in that period (stop
    # category 0), not once AZ1 has braked to rest (which takes longer than reading the pins back here).
    x = axes_mm(d.get("/api/v1/status"))["AZ1"]
    d.command("move", AZ1_mm=x + (30.0 if x < 0 else -30.0))
    d.wait(lambda s: s["moving"] and abs(s["axes"][names().index("AZ1")]["speed_mm_s"]) > 5, timeout_s=5,
           what="AZ1 moving")
    halcmd("sets", "AZ2.amp-fault-in", "TRUE")
    s = d.wait(fault_is("drive_fault"), timeout_s=5, what="drive_fault")
    for n in names():
        assert getp(f"dishmotion.{n}.amp-enable-out") == "FALSE", n
    assert getp("dishmotion.fault") == "TRUE"
    code, a = d.request("POST", "/api/v1/commands", {"command": "reset"})
    d.wait(lambda s: s["axes"][names().index("AZ2")]["drive_status"] == "fault", timeout_s=5, what="still")
    halcmd("sets", "AZ2.amp-fault-in", "FALSE")
    d.wait(lambda s: s["axes"][names().index("AZ2")]["drive_status"] != "fault", timeout_s=5, what="the fault gone")
    recover()
    # A pre-limit switch (the switch moved under AX): the pre-limit fault.
    x = float(getp("dishmotion.AX.motor-pos-fb"))
    halcmd("setp", "prelimit.AX.max", str(x - 0.5))
    d.wait(fault_is("prelimit"), timeout_s=5, what="prelimit")
    halcmd("setp", "prelimit.AX.max", "82")
    d.wait(lambda s: all(a["limit_switches"] == [] for a in s["axes"]), timeout_s=5, what="the switch released")
    recover()
    # The e-stop chain opened: emergency stop; a reset refused (code state) until it is closed and reset.
    halcmd("sets", "estop-chain", "FALSE")
    d.wait(fault_is("emergency_stop"), timeout_s=5, what="emergency_stop")
    code, a = d.request("POST", "/api/v1/commands", {"command": "reset"})
    assert a["answer"] == "rejected" and a["code"] == "state", a
    halcmd("sets", "estop-chain", "TRUE")
    halcmd("sets", "estop-reset", "TRUE")
    halcmd("sets", "estop-reset", "FALSE")
    wait_for(lambda: getp("dishmotion.estop-in") == "TRUE", 5, "the e-stop chain closed")
    recover()
    # HAL's servo thread stopped while tracking: link_loss within the heartbeat's periods.
    d.command("setup", receiver="KQW")
    d.wait(lambda s: s["motion_state"] == "READY", timeout_s=60, what="READY")
    d.command("elevation_tracking", on=True)
    t0 = time.time()
    halcmd("stop")
    d.wait(fault_is("link_loss"), timeout_s=5, what="link_loss")
    assert time.time() - t0 < 3.0
    halcmd("start")


def test_random_commands_on_hal_never_set_a_point_outside_the_strokes(medicina_hal):
    """tests/test_service.cpp's random-command test, shorter and on a real clock: 100 random commands over the
    API (moves often beyond a stroke, offsets, scans, stops, setups, elevations); then the record: no demand
    outside a stroke or in the interlock zone, no refusal by the loop's guard."""
    import random
    hal, start = medicina_hal
    d = start()
    enable(d)
    rng = random.Random(20261217)
    strokes = {}
    for line in open(os.path.join(SOURCE, "presets", "medicina-positioner.toml")):
        m = re.match(r'name = "(\w+)"', line)
        if m:
            axis = m.group(1)
        m = re.match(r"stroke_mm = \[(-?[\d.]+), (-?[\d.]+)\]", line)
        if m:
            strokes[axis] = (float(m.group(1)), float(m.group(2)))
    accepted = 0
    for k in range(100):
        axis = rng.choice(sorted(strokes))
        lo, hi = strokes[axis]
        r = rng.random()
        if r < 0.4:
            body = {"command": "move", "args": {f"{axis}_mm": rng.uniform(lo - 20, hi + 20) if rng.random() < 0.5
                                                else rng.uniform(-3, 3)}}
        elif r < 0.55:
            body = {"command": "set_offset", "args": {"kind": rng.choice(["user", "system"]), f"{axis}_mm": rng.uniform(-2, 2)}}
        elif r < 0.65:
            body = {"command": "scan", "args": {"axis": axis, "range_mm": rng.uniform(0.5, 20), "duration_s": rng.uniform(0.5, 5)}}
        elif r < 0.75:
            body = {"command": "stop"}
        elif r < 0.85:
            body = {"command": "set_elevation", "args": {"elevation_deg": rng.uniform(5, 88)}}
        elif r < 0.95:
            body = {"command": "setup", "args": {"receiver": rng.choice(["KQW", "KKC0", "CCC"])}}
        else:
            body = {"command": "clear_offset", "args": {"kind": "user"}}
        code, a = d.request("POST", "/api/v1/commands", body)
        assert code in (200, 400), (code, a)
        accepted += a.get("answer") == "accepted"
        if a.get("answer") == "rejected":
            assert a["code"], a
        time.sleep(rng.uniform(0.0, 0.3))
        if d.get("/api/v1/status")["summary_state"] == "FAULT":
            d.command("reset")
            enable(d)
    time.sleep(0.5)
    s = d.get("/api/v1/status")
    assert s["guard_refusals"] == 0, s
    bad = d.db().execute("SELECT COUNT(*) FROM telemetry").fetchone()[0]
    assert bad > 100
    for name, (lo, hi) in strokes.items():
        out = d.db().execute("SELECT COUNT(*) FROM telemetry WHERE axis = ? AND (demand * 1000 < ? OR demand * 1000 > ?)",
                             (name, lo - 1e-6, hi + 1e-6)).fetchone()[0]
        assert out == 0, (name, out)
    assert accepted > 25


def test_the_loop_allocates_nothing_on_hal(tmp_path):
    """tests/test_no_allocation.cpp's HAL case, inside a HAL session on the preset's plant."""
    alloc = os.path.join(os.path.dirname(DAEMON), "..", "tests", "dishmotion_alloc_tests")
    hal = HalSession(os.path.join(SOURCE, "packaging", "hal", "sim-medicina.hal"))
    try:
        r = subprocess.run([alloc, "--gtest_filter=NoAllocation.ServiceControlLoopPeriodsOnHal"],
                           capture_output=True, text=True, timeout=120, env={**os.environ, "DISHMOTION_HAL_SIM": HAL_SIM})
        assert r.returncode == 0 and "[  PASSED  ] 1 test" in r.stdout and "SKIPPED" not in r.stdout, r.stdout + r.stderr
    finally:
        hal.stop()


def test_the_service_killed_hals_watchdog_drops_the_amplifiers(medicina_hal):
    hal, start = medicina_hal
    d = start()
    enable(d)
    assert gets("power") == "TRUE" and gets("AX.amp-on") == "TRUE"
    os.kill(d.proc.pid, signal.SIGKILL)
    d.proc.wait(timeout=10)
    wait_for(lambda: gets("watchdog-ok") == "FALSE", 3, "HAL's watchdog to trip")
    for n in names():
        assert gets(f"{n}.amp-on") == "FALSE", n


def test_the_xy_mount_through_hal(tmp_path):
    hal = HalSession(os.path.join(SOURCE, "packaging", "hal", "sim-rpa.hal"))
    d = None
    try:
        d = Daemon(tmp_path, scale=1, extra=("--preset", "rpa", "--drives", "hal", "--hal-heartbeat-periods", "50"))
        d.command("enable")
        d.wait(lambda s: s["summary_state"] == "ENABLED", timeout_s=10, what="ENABLED")
        for a in d.get("/api/v1/status")["axes"]:
            assert getp(f"dishmotion.{a['name']}.amp-enable-out") == "TRUE"
        d.command("point", az_deg=180.0, el_deg=80.0)  # 10° from the start at the zenith
        s = d.wait(lambda s: s["motion_state"] == "READY" and not s["moving"], timeout_s=120, what="on the direction")
        # HAL's own reading on the demand (within 5 s: a servo thread that stalled on a loaded machine settles
        # its plant a little later than the service's READY).
        for a in s["axes"]:
            wait_for(lambda: abs(float(getp(f"dishmotion.{a['name']}.motor-pos-fb")) - a["demand_mm"]) <= 0.05, 5,
                     f"{a['name']}'s motor-pos-fb on its demand {a['demand_mm']} mm")
        d.command("park")
        d.wait(lambda s: s["motion_state"] == "PARKED", timeout_s=120, what="PARKED")
    finally:
        if d:
            d.stop()
        hal.stop()
