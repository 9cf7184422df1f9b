"""DishmotionDS end to end (docs/tango.md): three real dishmotiond on free loopback ports (simulated clock), one
device server without a Tango database (a property file) serving a DishmotionPositioner for each and a
DishmotionArray of the three, driven from PyTango (Debian's python3-tango) as a Tango client would. Every value
a device shows is compared with its own service's status over HTTP. Processes are stopped by their pid, also on
failure."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest
import tango

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "protocols"))
from helpers import free_port  # noqa: E402
from test_dishmotiond import Daemon  # noqa: E402

DS = os.environ["DISHMOTION_DS"]
SCALE = 8  # the services' clock: 8x real time (the stream's samples at 80 Hz real)
NAMES = ["dm/positioner/1", "dm/positioner/2", "dm/positioner/3"]
ARRAY = "dm/array/1"


class DeviceServer:
    """DishmotionDS INSTANCE -file=FILE -ORBendPoint giop:tcp:127.0.0.1:PORT, stopped by its pid."""

    def __init__(self, tmp, services, instance="test"):
        self.props = tmp / "dishmotion.props"
        lines = [f"DishmotionDS/{instance}/DEVICE/DishmotionPositioner: {', '.join(NAMES)}",
                 f"DishmotionDS/{instance}/DEVICE/DishmotionArray: {ARRAY}"]
        for name, d in zip(NAMES, services):
            lines += [f"{name}->ServiceURL: {d.url}", f"{name}->TokenFile: {os.path.join(d.state, 'token')}"]
        lines.append(f"{ARRAY}->Positioners: {', '.join(NAMES)}")
        # Two misconfigured devices: a token file that is not there, a URL that is not one.
        lines[0] += ", dm/positioner/notoken, dm/positioner/badurl"
        lines += [f"dm/positioner/notoken->ServiceURL: {services[0].url}",
                  f"dm/positioner/notoken->TokenFile: {tmp / 'no-such-token'}",
                  "dm/positioner/badurl->ServiceURL: htp://127.0.0.1"]
        self.props.write_text("\n".join(lines) + "\n")
        # omniORB takes its endpoint from the command line only; a port that another process takes between
        # here and its bind makes it exit, and it is tried again on another.
        for _ in range(5):
            self.port = free_port()
            self.log = open(tmp / f"ds-{self.port}.log", "w+")
            self.proc = subprocess.Popen([DS, instance, f"-file={self.props}", "-ORBendPoint",
                                          f"giop:tcp:127.0.0.1:{self.port}"], stdout=self.log,
                                         stderr=subprocess.STDOUT, text=True)
            if self.wait_ready():
                return
            self.stop()
        raise AssertionError("DishmotionDS did not start: " + self.output())

    def output(self):
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def wait_ready(self, timeout_s=20):
        deadline = time.time() + timeout_s
        while time.time() < deadline and self.proc.poll() is None:
            if "Ready to accept request" in self.output():
                return True
            time.sleep(0.05)
        return False

    def proxy(self, name):
        return tango.DeviceProxy(f"tango://127.0.0.1:{self.port}/{name}#dbase=no")

    def stop(self):
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


def wait(pred, timeout_s=30, what=""):
    deadline = time.time() + timeout_s
    last = None
    while time.time() < deadline:
        last = pred()
        if last:
            return last
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    services, ds = [], None
    try:
        for i in range(3):
            services.append(Daemon(tmp_path_factory.mktemp(f"antenna{i + 1}"), scale=SCALE))
        ds = DeviceServer(tmp_path_factory.mktemp("tango"), services)
        devices = [ds.proxy(n) for n in NAMES]
        for d in devices:
            wait(lambda d=d: d.state() != tango.DevState.UNKNOWN, what=f"{d.name()} linked")
        yield services, ds, devices, ds.proxy(ARRAY)
    finally:
        if ds:
            ds.stop()
        for s in services:
            s.stop()


TRANSIENT = {"STARTING", "SCANNING", "BEAM_SWITCHING", "TRANSFER_TO_PRIMARY", "TRANSFER_TO_SECONDARY", "PARKING",
             "STOPPING"}


def expected_state(s):
    """docs/tango.md, "States", for a service that answers."""
    summary = s["summary_state"]
    if summary == "FAULT":
        return tango.DevState.FAULT
    if summary in ("DISABLED", "OFFLINE"):
        return tango.DevState.DISABLE
    if summary == "STANDBY":
        return tango.DevState.STANDBY
    if s["warnings"]:
        return tango.DevState.ALARM
    return tango.DevState.MOVING if s["motion_state"] in TRANSIENT else tango.DevState.ON


def same_as_service(dev, svc, tol_mm=1e-9, timeout_s=5):
    """The device's attributes against its service's own status. The device shows the stream's last sample (at
    most one telemetry period and the transport older than the status, more on a loaded machine, so the check
    is repeated for up to `timeout_s` until they agree): at rest within the settling drives' last creep, well
    within the change criterion (0.1 µm); in STANDBY, exactly."""
    deadline = time.time() + timeout_s
    while True:
        try:
            return compare(dev, svc, tol_mm)
        except AssertionError:
            if time.time() > deadline:
                raise
            time.sleep(0.1)


def compare(dev, svc, tol_mm):
    s = svc.get("/api/v1/status")
    assert dev.state() == expected_state(s), (dev.status(), s)
    assert dev.MotionState == s["motion_state"]
    assert dev.Receiver == (s["receiver"] or "")
    assert list(dev.AxisNames) == [a["name"] for a in s["axes"]]
    for attr, key in (("ActualPositions", "actual_mm"), ("DemandPositions", "demand_mm"),
                      ("FollowingErrors", "error_mm")):
        got = list(dev.read_attribute(attr).value)
        want = [a[key] for a in s["axes"]]
        assert len(got) == len(want) and all(abs(g - w) <= tol_mm for g, w in zip(got, want)), (attr, got, want)
    names = list(dev.PoseNames or [])  # an empty spectrum reads as None
    assert set(names) == set(s["pose"] or {}), names
    assert all(abs(v - s["pose"][n]) <= tol_mm for n, v in zip(names, dev.Pose if names else []))
    el = dev.read_attribute("Elevation")
    if s["elevation_deg"] is None:
        assert el.quality == tango.AttrQuality.ATTR_INVALID
    else:
        assert el.quality == tango.AttrQuality.ATTR_VALID and abs(el.value - s["elevation_deg"]) < 1e-12
    assert dev.ElevationTracking == s["elevation_tracking"]
    assert dev.Tracking == (s["motion_state"] == "TRACKING")
    assert list(dev.Faults or []) == [f"{f['name']}: {f['text']}" for f in s["fault_details"]]
    assert list(dev.Warnings or []) == [f"{w['name']}: {w['text']}" for w in s["warning_details"]]
    return s


def settled(svc):
    s = svc.get("/api/v1/status")
    return not s["moving"] and all(abs(a["speed_mm_s"]) < 1e-6 for a in s["axes"])


def test_a_standby_service_is_a_standby_device_with_every_attribute_its_own(rig):
    services, ds, devices, array = rig
    for dev, svc in zip(devices, services):
        s = same_as_service(dev, svc)
        assert s["summary_state"] == "STANDBY" and dev.state() == tango.DevState.STANDBY
        assert svc.url in dev.status() and "STANDBY" in dev.status()
    # The attributes' properties: units, formats, limits, the event criteria.
    cfg = devices[0].get_attribute_config("ActualPositions")
    assert cfg.unit == "mm" and cfg.format == "%.4f" and cfg.max_dim_x >= 7
    assert cfg.events.ch_event.abs_change == "0.0001"
    el = devices[0].get_attribute_config("Elevation")
    assert (el.unit, el.min_value, el.max_value) == ("deg", "0", "90")
    assert array.state() == tango.DevState.STANDBY
    assert list(array.PositionerStates) == ["STANDBY"] * 3 and list(array.Positioners) == NAMES


def test_setup_of_all_three_through_the_array(rig):
    services, ds, devices, array = rig
    elevations = [30.0, 45.0, 60.0]
    for dev, el in zip(devices, elevations):
        assert json.loads(dev.SetElevation(el))["answer"] == "accepted"
    answers = array.EnableAll()
    assert [a.split(":")[0] for a in answers] == NAMES
    wait(lambda: all(d.state() == tango.DevState.ON for d in devices), what="all ON")
    for dev, el in zip(devices, elevations):
        dev.SetElevation(el)  # fresh (the service holds an elevation older than 10 s as stale)
    answers = array.SetupAll("KQW")
    ids = [json.loads(a.split(": ", 1)[1])["id"] for a in answers]
    for svc, i in zip(services, ids):  # each service recorded that very command
        c = svc.get(f"/api/v1/commands/{i}")
        assert c["command"] == "setup" and c["answer"] == "accepted", c
    wait(lambda: array.state() == tango.DevState.MOVING or all(d.MotionState == "READY" for d in devices),
         what="the array moving")
    wait(lambda: all(d.MotionState == "READY" for d in devices) and all(settled(s) for s in services),
         timeout_s=90, what="all READY")
    wait(lambda: all(d.state() == tango.DevState.ON for d in devices), what="all ON after setup")
    for dev, svc, el in zip(devices, services, elevations):
        s = same_as_service(dev, svc, tol_mm=1e-4)
        assert s["receiver"] == "KQW" and abs(dev.Elevation - el) < 1e-12
        assert "receiver KQW" in dev.status()
    assert array.state() == tango.DevState.ON and list(array.PositionerStates) == ["ON"] * 3
    # Different elevations, different positions: each device shows its own antenna.
    assert len({round(d.ActualPositions[2], 6) for d in devices}) == 3


def test_a_rejected_command_raises_with_the_services_reason(rig):
    services, ds, devices, array = rig
    dev, svc = devices[0], services[0]
    # The same command straight to the service: its reason is what the device must raise.
    _, direct = svc.request("POST", "/api/v1/commands", {"command": "move", "args": {"AZ1_mm": 900.0}})
    assert direct["answer"] == "rejected"
    with pytest.raises(tango.DevFailed) as e:
        dev.Move('{"AZ1_mm": 900.0}')
    err = e.value.args[0]
    assert direct["code"] == "stroke"
    assert err.reason == "DISHMOTION_STROKE" and err.desc == direct["reason"], err
    assert "values" in err.origin
    # A state refusal: a motion while disabled (and DISABLED is DISABLE).
    dev.Disable()
    wait(lambda: dev.state() == tango.DevState.DISABLE, what="DISABLE")
    _, direct = svc.request("POST", "/api/v1/commands", {"command": "move", "args": {"z_mm": 1.0}})
    with pytest.raises(tango.DevFailed) as e:
        dev.Move('{"z_mm": 1.0}')
    assert e.value.args[0].reason == "DISHMOTION_STATE" and "state" in e.value.args[0].origin
    assert direct["code"] == "state" and e.value.args[0].desc == direct["reason"]
    dev.Enable()
    wait(lambda: dev.state() != tango.DevState.DISABLE, what="enabled again")
    # Malformed arguments never reach the service.
    before = len(svc.get("/api/v1/events?last=1000"))
    with pytest.raises(tango.DevFailed) as e:
        dev.Move("z_mm=3")
    assert e.value.args[0].reason == "DISHMOTION_BAD_ARGUMENT" and "z_mm=3" in e.value.args[0].desc
    with pytest.raises(tango.DevFailed) as e:
        dev.SetElevation(float("nan"))
    assert e.value.args[0].reason == "DISHMOTION_BAD_ARGUMENT"
    # A command the service does not know is its 400, with its reason.
    with pytest.raises(tango.DevFailed) as e:
        dev.Submit(["point", '{"az_deg": 10, "el_deg": 40}'])
    assert e.value.args[0].reason == "DISHMOTION_ARGUMENT" and "point" in e.value.args[0].desc
    assert len([x for x in svc.get("/api/v1/events?last=1000") if x["kind"] == "rejection"]) >= 1
    assert before >= 1
    # The array reports which antenna refused and why; the others carry the command out.
    devices[1].Disable()
    wait(lambda: devices[1].state() == tango.DevState.DISABLE, what="DISABLE")
    with pytest.raises(tango.DevFailed) as e:
        array.ParkAll()
    errs = e.value.args
    assert errs[0].reason == "DISHMOTION_ARRAY_REFUSED", errs[0]
    assert "1 of 3" in errs[0].desc and NAMES[1] in errs[0].desc.split("Accepted")[0]
    assert NAMES[0] in errs[0].desc.split("Accepted")[1] and NAMES[2] in errs[0].desc.split("Accepted")[1]
    assert errs[1].reason == "DISHMOTION_STATE" and errs[1].desc.startswith(NAMES[1] + ": ")
    assert "DISABLED" in errs[1].desc, errs[1].desc
    wait(lambda: devices[0].MotionState == "PARKED" and devices[2].MotionState == "PARKED", timeout_s=90,
         what="the others parked")
    same_as_service(devices[1], services[1], tol_mm=1e-4)
    devices[1].Enable()
    wait(lambda: devices[1].state() != tango.DevState.DISABLE, what="enabled again")


def test_change_events_on_the_actual_positions_while_the_axes_move(rig):
    services, ds, devices, array = rig
    dev, svc = devices[2], services[2]
    wait(lambda: settled(svc), timeout_s=60, what="at rest")
    events, states = [], []

    def on_positions(e):
        if not e.err:
            events.append((e.attr_value.time.totime(), list(e.attr_value.value)))

    def on_motion(e):
        if not e.err:
            states.append(e.attr_value.value)

    eid = dev.subscribe_event("ActualPositions", tango.EventType.CHANGE_EVENT, on_positions)
    mid = dev.subscribe_event("MotionState", tango.EventType.CHANGE_EVENT, on_motion)
    try:
        time.sleep(0.5)
        at_rest = len(events)
        assert at_rest >= 1  # the subscription's first value
        time.sleep(0.5)
        assert len(events) == at_rest, "no change event while nothing moves (abs_change 0.0001 mm)"
        dev.SetElevation(45.0)
        dev.Setup("KQW")
        wait(lambda: dev.MotionState == "READY" and settled(svc), timeout_s=90, what="KQW from the park")
        time.sleep(0.3)
    finally:
        dev.unsubscribe_event(eid)
        dev.unsubscribe_event(mid)
    moving = events[at_rest:]
    assert len(moving) >= 10, len(moving)
    times = [t for t, _ in moving]
    # Dated on the service's clock: its samples 0.1 s apart there, and the readings of a status fetched after an
    # event between them; never twice the same, never backwards.
    assert all(b > a for a, b in zip(times, times[1:])), times
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert sum(1 for g in gaps if abs(g - 0.1) < 1e-3) >= len(gaps) // 2, gaps
    final = [a["actual_mm"] for a in svc.get("/api/v1/status")["axes"]]
    assert all(abs(a - b) < 1e-4 for a, b in zip(moving[-1][1], final)), (moving[-1][1], final)
    assert states[0] == "PARKED" and "STARTING" in states and states[-1] == "READY", states


def test_a_stopped_service_turns_its_device_unknown_and_leaves_the_others(rig):
    services, ds, devices, array = rig
    gone, dev = services[1], devices[1]
    state_events = []
    sid = dev.subscribe_event("State", tango.EventType.CHANGE_EVENT,
                              lambda e: state_events.append(None if e.err else e.attr_value.value))
    try:
        gone.stop()
        wait(lambda: dev.state() == tango.DevState.UNKNOWN, timeout_s=10, what="UNKNOWN")
        assert gone.url in dev.status() and "No link" in dev.status()
        wait(lambda: tango.DevState.UNKNOWN in state_events, timeout_s=5, what="the State event")
    finally:
        dev.unsubscribe_event(sid)
    with pytest.raises(tango.DevFailed) as e:
        dev.read_attribute("ActualPositions").value
    assert e.value.args[0].reason == "DISHMOTION_NO_SERVICE" and gone.url in e.value.args[0].desc
    with pytest.raises(tango.DevFailed) as e:
        dev.Stop()
    assert e.value.args[0].reason == "DISHMOTION_NO_SERVICE" and gone.url in e.value.args[0].desc
    # The others answer and command as before.
    for d, s in ((devices[0], services[0]), (devices[2], services[2])):
        wait(lambda d=d, s=s: settled(s), timeout_s=60, what="at rest")
        same_as_service(d, s, tol_mm=1e-4)
        assert json.loads(d.SetElevation(40.0))["answer"] == "accepted"
    assert array.state() == tango.DevState.UNKNOWN
    assert NAMES[1] in array.status() and "UNKNOWN" in array.status()
    with pytest.raises(tango.DevFailed) as e:
        array.StopAll()
    assert "1 of 3" in e.value.args[0].desc and e.value.args[1].reason == "DISHMOTION_NO_SERVICE"
    assert e.value.args[1].desc.startswith(NAMES[1] + ": ")
    # The service back on its port, with its record: the device links again by itself.
    port = gone.url.rsplit(":", 1)[1]
    back = subprocess.Popen([os.environ["DISHMOTIOND"], "--listen", f"127.0.0.1:{port}", "--state-dir", gone.state,
                             "--time-scale", str(SCALE)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = back.stdout.readline()
        assert line.startswith("dishmotiond listening on"), line + back.stderr.read()
        wait(lambda: dev.state() == tango.DevState.STANDBY, timeout_s=10, what="linked again")
        assert json.loads(dev.SetElevation(30.0))["answer"] == "accepted"
    finally:
        os.kill(back.pid, signal.SIGTERM)
        back.wait(timeout=30)


def test_a_fault_is_fault_on_the_device_and_the_array_until_reset(rig):
    services, ds, devices, array = rig
    dev, svc = devices[0], services[0]
    wait(lambda: settled(svc), timeout_s=60, what="at rest")
    a = json.loads(dev.Submit(["simulate_fault", '{"axis": "AZ2", "kind": "drive_fault", "on": true}']))
    assert a["answer"] == "accepted"
    wait(lambda: dev.state() == tango.DevState.FAULT, what="FAULT")
    s = same_as_service(dev, svc, tol_mm=1e-3)
    assert "drive_fault" in s["faults"] and any(f.startswith("drive_fault: ") for f in dev.Faults)
    assert "FAULT drive_fault" in dev.status()
    assert array.state() == tango.DevState.FAULT  # the most severe member's
    with pytest.raises(tango.DevFailed) as e:
        dev.Move('{"z_mm": 1.0}')
    assert e.value.args[0].reason == "DISHMOTION_STATE"
    dev.Submit(["simulate_fault", '{"axis": "AZ2", "kind": "drive_fault", "on": false}'])

    def reset():  # accepted once the loop has taken the cause away (the service's rule)
        try:
            return json.loads(dev.Reset())["answer"] == "accepted"
        except tango.DevFailed as e:
            assert e.args[0].reason == "DISHMOTION_STATE", e.args[0]
            return False

    wait(reset, timeout_s=10, what="the reset accepted")
    wait(lambda: dev.state() not in (tango.DevState.FAULT,), what="reset")
    same_as_service(dev, svc, tol_mm=1e-3)


def test_misconfigured_devices_say_which_property_and_why(rig):
    services, ds, devices, array = rig
    notoken = ds.proxy("dm/positioner/notoken")
    wait(lambda: notoken.state() != tango.DevState.UNKNOWN, what="linked")  # reads need no token
    assert "no-such-token" in notoken.status() and "TokenFile" in notoken.status()
    with pytest.raises(tango.DevFailed) as e:
        notoken.Stop()
    assert e.value.args[0].reason == "DISHMOTION_TOKEN" and "no-such-token" in e.value.args[0].desc
    badurl = ds.proxy("dm/positioner/badurl")
    assert badurl.state() == tango.DevState.UNKNOWN
    assert "htp://127.0.0.1" in badurl.status() and "ServiceURL" in badurl.status()
    with pytest.raises(tango.DevFailed) as e:
        badurl.Stop()
    assert e.value.args[0].reason == "DISHMOTION_NO_SERVICE"


def test_without_a_database_or_file_the_environment_names_the_service(rig, tmp_path):
    """-nodb -dlist: no properties; DISHMOTION_URL and DISHMOTION_TOKEN_FILE, as for indi_dishmotion."""
    services = rig[0]
    svc = services[2]
    env = dict(os.environ, DISHMOTION_URL=svc.url, DISHMOTION_TOKEN_FILE=os.path.join(svc.state, "token"))
    for _ in range(5):
        port = free_port()
        log = open(tmp_path / f"nodb-{port}.log", "w+")
        proc = subprocess.Popen([DS, "nodb", "-nodb", "-dlist", "dm/solo/1", "-ORBendPoint",
                                 f"giop:tcp:127.0.0.1:{port}"], stdout=log, stderr=subprocess.STDOUT, env=env)
        try:
            deadline = time.time() + 20
            while time.time() < deadline and proc.poll() is None:
                log.seek(0)
                if "Ready to accept request" in log.read():
                    break
                time.sleep(0.05)
            if proc.poll() is not None:
                continue
            dev = tango.DeviceProxy(f"tango://127.0.0.1:{port}/dm/solo/1#dbase=no")
            wait(lambda: dev.state() != tango.DevState.UNKNOWN, what="linked")
            assert svc.url in dev.status()
            same_as_service(dev, svc, tol_mm=1e-3)
            assert json.loads(dev.SetElevation(42.0))["answer"] == "accepted"
            return
        finally:
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGTERM)
                proc.wait(timeout=20)
    raise AssertionError("DishmotionDS -nodb did not start")


def test_a_warning_is_alarm_and_tracking_shows_in_its_attributes(rig):
    services, ds, devices, array = rig
    dev, svc = devices[2], services[2]
    wait(lambda: settled(svc), timeout_s=60, what="at rest")
    if dev.MotionState != "READY":
        dev.SetElevation(45.0)
        dev.Setup("KQW")
        wait(lambda: dev.MotionState == "READY" and settled(svc), timeout_s=90, what="READY")
    dev.SetElevation(45.0)
    assert json.loads(dev.SetElevationTracking(True))["answer"] == "accepted"
    wait(lambda: dev.ElevationTracking and dev.Tracking, what="tracking the elevation")
    same_as_service(dev, svc, tol_mm=1e-3)
    # No elevation for longer than the service's elevation_stale_s (10 s on its clock): a warning, ALARM.
    wait(lambda: dev.state() == tango.DevState.ALARM, timeout_s=20, what="ALARM")
    assert any(w.startswith("elevation_stale: ") for w in dev.Warnings)
    assert "WARNING elevation_stale" in dev.status()
    same_as_service(dev, svc, tol_mm=1e-3)
    dev.SetElevation(44.0)
    wait(lambda: dev.state() != tango.DevState.ALARM, timeout_s=10, what="the warning gone")
    assert json.loads(dev.SetElevationTracking(False))["answer"] == "accepted"
    wait(lambda: not dev.ElevationTracking, what="tracking off")


def test_every_command_reaches_its_service_with_its_arguments(rig):
    """Each Tango command becomes the service's command with the arguments the docs give, as its record shows,
    and has the effect the service's status then shows."""
    services, ds, devices, array = rig
    dev, svc = devices[2], services[2]

    def run(command, argument, service_command, args, completes=True):
        answer = json.loads(getattr(dev, command)(argument) if argument is not None else getattr(dev, command)())
        assert answer["answer"] == "accepted", answer
        c = svc.get(f"/api/v1/commands/{answer['id']}")
        assert c["command"] == service_command and c["args"] == args, c
        if completes:
            wait(lambda: svc.get(f"/api/v1/commands/{answer['id']}")["completion"] is not None, timeout_s=120,
                 what=f"{command} completed")
            assert svc.get(f"/api/v1/commands/{answer['id']}")["completion"] == "done"
        return c

    wait(lambda: settled(svc), timeout_s=60, what="at rest")
    run("SetElevation", 45.0, "set_elevation", {"elevation_deg": 45.0}, completes=False)
    run("Setup", "KQW", "setup", {"receiver": "KQW"})
    run("SetOffset", '{"kind": "user", "AZ1_mm": 0.5}', "set_offset", {"kind": "user", "AZ1_mm": 0.5}, False)
    wait(lambda: settled(svc) and abs(dict(zip(dev.AxisNames, dev.Offsets))["AZ1"] - 0.5) < 1e-12,
         what="the offset shown")
    same_as_service(dev, svc, tol_mm=1e-3)
    run("ClearOffset", '{"kind": "user", "axis": "ALL"}', "clear_offset", {"kind": "user", "axis": "ALL"}, False)
    wait(lambda: settled(svc) and not any(dev.Offsets), what="the offsets cleared")
    run("Move", '{"AZ1_mm": 5.0}', "move", {"AZ1_mm": 5.0})
    wait(lambda: settled(svc) and abs(dict(zip(dev.AxisNames, dev.ActualPositions))["AZ1"] - 5.0) < 0.01,
         what="AZ1 at 5 mm")
    run("Scan", '{"axis": "z", "range_mm": 2.0, "duration_s": 4.0}', "scan",
        {"axis": "z", "range_mm": 2.0, "duration_s": 4.0})
    dev.SetElevation(45.0)
    run("BeamSwitch", '{"throw_deg": 0.05, "about": "x", "dwell_s": 5.0, "cycles": 1}', "beam_switch",
        {"throw_deg": 0.05, "about": "x", "dwell_s": 5.0, "cycles": 1})
    dev.SetElevation(45.0)
    run("FocusChange", "primary", "focus_change", {"to": "primary"})
    # The device shows it once the completion's event has come down its stream.
    wait(lambda: dev.Receiver == svc.get("/api/v1/status")["receiver"] == "XXP" and dev.MotionState == "READY",
         what="XXP shown")
    dev.SetElevation(45.0)
    run("FocusChange", '{"to": "secondary", "receiver": "KQW"}', "focus_change", {"to": "secondary", "receiver": "KQW"})
    run("Stop", None, "stop", {}, completes=False)
    run("Standby", None, "standby", {}, completes=False)
    wait(lambda: dev.state() == tango.DevState.STANDBY, what="STANDBY")
    same_as_service(dev, svc, tol_mm=1e-3)
