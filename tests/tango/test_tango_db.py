"""An array on a real Tango control system (docs/tango.md, "With a Tango database"): scripts/tango-array.py starts
a private MariaDB with Debian's Tango schema, DataBaseds, three dishmotiond (simulated clock) and DishmotionDS
registered in that database; PyTango clients find every device by name through TANGO_HOST alone. Each value is
checked against the service's own API. Every process is stopped by its pid (the tool's `down`: the server the
Starter started by the pid the database has for it), also on failure."""

import json
import os
import pwd
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
import tango

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "scripts" / "tango-array.py"
BUILD = str(Path(os.environ["DISHMOTION_DS"]).resolve().parent.parent)
SCALE = 8
NAMES = ["dishmotion/positioner/1", "dishmotion/positioner/2", "dishmotion/positioner/3"]
ARRAY = "dishmotion/array/1"
if not all(Path(p).exists() for p in ("/usr/lib/tango/DataBaseds", "/usr/lib/tango/Starter",
                                      "/usr/lib/tango/TangoAccessControl", "/usr/sbin/mariadbd")):
    pytest.skip("no Tango database here (mariadb-server, tango-db, tango-starter, tango-accesscontrol: "
                "scripts/setup.sh installs them)", allow_module_level=True)


def wait(pred, timeout_s=30, what=""):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            if pred():
                return
        except tango.DevFailed:
            pass
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


class Service:
    """One antenna's dishmotiond, through its own HTTP API."""

    def __init__(self, p):
        self.device, self.url, self.state = p["device"], p["url"], p["state_dir"]
        self.token = Path(p["token_file"]).read_text().strip()

    def get(self, path):
        with urllib.request.urlopen(self.url + path, timeout=10) as r:
            return json.loads(r.read().decode())

    def status(self):
        return self.get("/api/v1/status")


class Rig:
    def __init__(self, tmp):
        self.state = tmp / "array"
        self.log = open(tmp / "tango-array.out", "w+")
        self.tool = subprocess.Popen([sys.executable, str(TOOL), "up", "--antennas", "3", "--state-dir",
                                      str(self.state), "--time-scale", str(SCALE)], stdout=subprocess.PIPE,
                                     stderr=self.log, text=True, env=dict(os.environ, DISHMOTION_BUILD=BUILD))
        self.lines = []
        reader = threading.Thread(target=self._read, daemon=True)
        reader.start()
        wait(lambda: len(self.lines) >= 5 or self.tool.poll() is not None, timeout_s=120, what="the array up")
        assert len(self.lines) >= 5, self.lines + [self.errors()]
        self.info = json.loads((self.state / "array.json").read_text())
        self.services = [Service(p) for p in self.info["positioners"]]
        self.restarted = []  # the pids of servers the Starter restarted: the tool's `down` stops them too

    def _read(self):
        for line in self.tool.stdout:
            self.lines.append(line.rstrip("\n"))

    def errors(self):
        self.log.seek(0)
        return self.log.read()

    def env(self):
        """A client's environment: only the database's address says where Tango is."""
        return {"PATH": "/usr/bin:/bin", "TANGO_HOST": self.info["tango_host"]}

    def down(self):
        r = subprocess.run([sys.executable, str(TOOL), "down", "--state-dir", str(self.state)], capture_output=True,
                           text=True, timeout=120)
        try:
            self.tool.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.kill(self.tool.pid, signal.SIGKILL)
            self.tool.wait()
        return r


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    r = Rig(tmp_path_factory.mktemp("tangodb"))
    try:
        os.environ["TANGO_HOST"] = r.info["tango_host"]
        r.devices = [tango.DeviceProxy(n) for n in NAMES]  # by name, through the database
        r.array = tango.DeviceProxy(ARRAY)
        for d in r.devices:
            wait(lambda d=d: d.state() != tango.DevState.UNKNOWN, what=f"{d.name()} linked")
        yield r
    finally:
        pids = list(r.info["pids"].values()) + r.restarted if hasattr(r, "info") else []
        done = r.down()
        assert done.returncode == 0, done.stderr
        assert r.tool.returncode == 0, r.errors()
        # Everything the tool started is gone.
        assert [p for p in pids if Path(f"/proc/{p}").exists() and "zombie" not in
                Path(f"/proc/{p}/status").read_text().lower()] == []
        # Nothing left listening: the database's port and every service's.
        if hasattr(r, "info"):
            for address in [r.info["tango_host"]] + [p["url"][len("http://"):] for p in r.info["positioners"]]:
                host, port = address.split(":")
                with pytest.raises(OSError):
                    socket.create_connection((host, int(port)), timeout=2).close()
        os.environ.pop("TANGO_HOST", None)


def client(rig, code, user=None):
    """A separate PyTango client program with TANGO_HOST only (as user, when given); its stdout as JSON."""
    pre = ["setpriv", f"--reuid={user}", f"--regid={pwd.getpwnam(user).pw_gid}", "--clear-groups"] if user else []
    r = subprocess.run(pre + ["/usr/bin/python3", "-c", "import json, tango\n" + code], capture_output=True,
                       text=True, timeout=60, env=rig.env())
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_the_tool_prints_the_database_then_a_line_per_device(rig):
    assert rig.lines[0] == f"TANGO_HOST={rig.info['tango_host']}"
    host, port = rig.info["tango_host"].split(":")
    assert host == "127.0.0.1" and 0 < int(port) < 65536
    for line, s in zip(rig.lines[1:4], rig.services):
        assert line.split()[:2] == [s.device, s.url]
    assert rig.lines[4] == f"{ARRAY} {','.join(NAMES)}"


def test_the_tool_refuses_a_second_array_on_its_state_directory_and_says_what_it_cannot_do(rig, tmp_path):
    tool = [sys.executable, str(TOOL)]
    again = subprocess.run(tool + ["up", "--antennas", "1", "--state-dir", str(rig.state)], capture_output=True,
                           text=True, timeout=60, env=dict(os.environ, DISHMOTION_BUILD=BUILD))
    assert again.returncode == 1 and f"up already (pid {rig.tool.pid})" in again.stderr, again.stderr
    # A state directory too deep for MariaDB's Unix socket: said, with the limit; nothing started.
    deep = tmp_path / ("d" * 60) / ("e" * 60)
    r = subprocess.run(tool + ["up", "--antennas", "1", "--state-dir", str(deep)], capture_output=True, text=True,
                       timeout=60, env=dict(os.environ, DISHMOTION_BUILD=BUILD))
    assert r.returncode == 1 and "at most 100" in r.stderr and str(deep / "mysql.sock") in r.stderr, r.stderr
    assert not (deep / "mysql").exists() and not (deep / "tango-array.pid").exists()
    nothing = subprocess.run(tool + ["down", "--state-dir", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert nothing.returncode == 1 and "nothing up" in nothing.stderr
    bad = subprocess.run(tool + ["up", "--antennas", "0", "--state-dir", str(tmp_path)], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "1 … 64 antennas" in bad.stderr


def test_every_device_is_found_by_name_through_the_database(rig):
    seen = client(rig, """
db = tango.Database()
out = {"exported": sorted(db.get_device_exported("dishmotion/*")),
       "class": {n: db.get_class_for_device(n) for n in db.get_device_exported("dishmotion/*")},
       "url": {n: list(db.get_device_property(n, "ServiceURL")["ServiceURL"]) for n in
               ["dishmotion/positioner/1", "dishmotion/positioner/2", "dishmotion/positioner/3"]},
       "members": list(db.get_device_property("dishmotion/array/1", "Positioners")["Positioners"]),
       "axes": list(tango.DeviceProxy("dishmotion/positioner/2").AxisNames),
       "state": str(tango.DeviceProxy("dishmotion/positioner/1").state()),
       "server": tango.DeviceProxy("dishmotion/array/1").info().server_id}
print(json.dumps(out))""")
    assert seen["exported"] == sorted(NAMES + [ARRAY])
    assert seen["class"] == {**{n: "DishmotionPositioner" for n in NAMES}, ARRAY: "DishmotionArray"}
    assert seen["url"] == {s.device: [s.url] for s in rig.services}
    assert seen["members"] == NAMES and seen["server"] == "DishmotionDS/array"
    assert seen["axes"] == [a["name"] for a in rig.services[1].status()["axes"]]
    assert seen["state"] == "STANDBY" and rig.services[0].status()["summary_state"] == "STANDBY"


def test_setup_all_brings_every_service_to_ready_and_a_refusal_names_its_antenna(rig):
    devices, array = rig.devices, rig.array
    elevations = [30.0, 45.0, 60.0]
    for d, el in zip(devices, elevations):
        d.SetElevation(el)
    array.EnableAll()
    wait(lambda: all(s.status()["summary_state"] == "ENABLED" for s in rig.services), what="all ENABLED")
    for d, el in zip(devices, elevations):
        d.SetElevation(el)  # fresh
    answers = array.SetupAll("KQW")
    ids = [json.loads(a.split(": ", 1)[1])["id"] for a in answers]
    for s, i in zip(rig.services, ids):
        assert s.get(f"/api/v1/commands/{i}")["command"] == "setup"
    wait(lambda: all(s.status()["motion_state"] == "READY" and s.status()["receiver"] == "KQW"
                     for s in rig.services), timeout_s=120, what="all READY (each service's own API)")
    # One antenna disabled: the array's command raises naming it; the other two carry it out.
    devices[1].Disable()
    wait(lambda: rig.services[1].status()["summary_state"] == "DISABLED", what="antenna 2 DISABLED")
    with pytest.raises(tango.DevFailed) as e:
        array.ParkAll()
    errs = e.value.args
    assert errs[0].reason == "DISHMOTION_ARRAY_REFUSED", errs[0]
    refused, accepted = errs[0].desc.split("Accepted")
    assert NAMES[1] in refused and NAMES[0] in accepted and NAMES[2] in accepted
    assert errs[1].reason == "DISHMOTION_STATE" and errs[1].desc.startswith(NAMES[1] + ": ")
    wait(lambda: rig.services[0].status()["motion_state"] == "PARKED"
         and rig.services[2].status()["motion_state"] == "PARKED", timeout_s=120, what="1 and 3 parked")
    assert rig.services[1].status()["motion_state"] != "PARKED"
    devices[1].Enable()
    wait(lambda: rig.services[1].status()["summary_state"] == "ENABLED", what="antenna 2 ENABLED again")


class Subscriber:
    """Change events by callback (Tango's ZMQ publishers, found through the database; no polling)."""

    def __init__(self, dev, attribute):
        self.values, self.errors, self.lock = [], [], threading.Lock()
        self.dev = dev
        self.id = dev.subscribe_event(attribute, tango.EventType.CHANGE_EVENT, self)

    def push_event(self, e):
        with self.lock:
            if e.err:
                self.errors.append((time.monotonic(), e.errors[0].reason))
            else:
                self.values.append((time.monotonic(), e.attr_value.value))

    def count(self):
        with self.lock:
            return len(self.values)

    def close(self):
        self.dev.unsubscribe_event(self.id)


def test_change_events_of_every_positioner_while_they_move(rig):
    rig.array.ParkAll()
    wait(lambda: all(s.status()["motion_state"] == "PARKED" for s in rig.services), timeout_s=120, what="parked")
    positions = [Subscriber(d, "ActualPositions") for d in rig.devices]
    motion = [Subscriber(d, "MotionState") for d in rig.devices]
    try:
        time.sleep(0.5)
        before = [p.count() for p in positions]
        for d, el in zip(rig.devices, (35.0, 50.0, 65.0)):
            d.SetElevation(el)
        rig.array.SetupAll("KQW")
        wait(lambda: all(s.status()["motion_state"] == "READY" and s.status()["receiver"] == "KQW"
                         for s in rig.services), timeout_s=120, what="all READY")
        time.sleep(0.5)
    finally:
        for s in positions + motion:
            s.close()
    for p, m, s, b in zip(positions, motion, rig.services, before):
        assert p.count() - b >= 10, (s.device, p.count(), b)
        final = [a["actual_mm"] for a in s.status()["axes"]]
        assert all(abs(x - y) < 1e-4 for x, y in zip(p.values[-1][1], final)), (s.device, p.values[-1], final)
        states = [v for _, v in m.values]
        assert "STARTING" in states and states[-1] == "READY", (s.device, states)


def test_attribute_and_polling_configuration_live_in_the_database_and_survive_a_restart(rig):
    dev = rig.devices[0]
    db = tango.Database()
    # The tool stored the positions' event criteria in the database; the device applies them.
    cfg = dev.get_attribute_config("ActualPositions")
    assert cfg.events.ch_event.abs_change == "0.0001" and cfg.unit == "mm"
    cfg.events.ch_event.abs_change = "0.002"
    dev.set_attribute_config(cfg)
    stored = db.get_device_attribute_property(NAMES[0], "ActualPositions")["ActualPositions"]
    assert list(stored["abs_change"]) == ["-0.002", "0.002"]  # Tango keeps the change down and up
    dev.poll_attribute("Elevation", 500)
    assert list(db.get_device_property(NAMES[0], "polled_attr")["polled_attr"]) == ["elevation", "500"]
    events = Subscriber(dev, "ActualPositions")
    try:
        old = rig.info["pids"]["DishmotionDS"]
        assert db.get_device_info(NAMES[0]).pid == old
        os.kill(old, signal.SIGKILL)
        wait(lambda: events.errors, timeout_s=30, what="an error event when the server is gone")
        n = events.count()
        # Restarted through the Starter of this host, as an operator would from astor: the server the
        # database declares for it, the same program and instance; its devices re-exported.
        tango.DeviceProxy(rig.info["starter"]).DevStart("DishmotionDS/array")
        wait(lambda: db.get_device_info(NAMES[0]).pid not in (old, 0), timeout_s=60, what="re-exported")
        new = db.get_device_info(NAMES[0]).pid
        rig.restarted.append(new)
        assert Path(f"/proc/{new}/exe").resolve().name == "DishmotionDS"
        wait(lambda: dev.state() != tango.DevState.UNKNOWN, timeout_s=30, what="linked again")
        # Antenna 1 moves to and fro meanwhile: a change event per sample beyond abs_change once re-subscribed.
        end, z = time.monotonic() + 60, 3.0
        while events.count() <= n + 3 and time.monotonic() < end:
            if rig.services[0].status()["motion_state"] == "READY":
                dev.Move(json.dumps({"z_mm": z}))
                z = -z
            time.sleep(0.2)
        assert events.count() > n + 3, "no events after the restart on the same subscription within 60 s"
    finally:
        events.close()
    # What was configured is still there after the restart: from the database.
    assert dev.get_attribute_config("ActualPositions").events.ch_event.abs_change == "0.002"
    assert dev.is_attribute_polled("Elevation") and dev.get_attribute_poll_period("Elevation") == 500
    dev.stop_poll_attribute("Elevation")


def test_access_control_lets_one_user_read_and_another_command(rig):
    """The tool's rules (TangoAccessControl): every user reads, its operators (the user running it) command."""
    if os.geteuid() != 0:
        pytest.skip("the read-only client runs as the user nobody: needs root to switch to it (CI runs as root)")
    assert rig.info["operators"] == [pwd.getpwuid(os.geteuid()).pw_name]
    code = """
d = tango.DeviceProxy("dishmotion/positioner/3")
out = {"state": str(d.state()), "elevation": d.Elevation, "access": str(d.get_access_control())}
try:
    out["answer"] = json.loads(d.SetElevation(42.0))["answer"]
except tango.DevFailed as e:
    out["refused"] = e.args[0].reason
print(json.dumps(out))"""
    before = rig.services[2].status()["elevation_deg"]
    reader = client(rig, code, user="nobody")
    assert reader["state"] != "UNKNOWN" and reader["access"] == "ACCESS_READ", reader
    assert reader.get("refused") == "API_ReadOnlyMode", reader
    assert rig.services[2].status()["elevation_deg"] == before  # nothing reached the service
    commander = client(rig, code)
    assert commander["access"] == "ACCESS_WRITE" and commander.get("answer") == "accepted", commander
    wait(lambda: abs(rig.services[2].status()["elevation_deg"] - 42.0) < 1e-9, what="the operator's elevation")


def test_a_killed_service_turns_its_device_unknown_and_the_array_names_it(rig):
    gone = rig.services[2]
    os.kill(rig.info["pids"]["dishmotiond 3"], signal.SIGKILL)
    wait(lambda: rig.devices[2].state() == tango.DevState.UNKNOWN, timeout_s=30, what="UNKNOWN")
    assert gone.url in rig.devices[2].status() and "No link" in rig.devices[2].status()
    wait(lambda: rig.array.state() == tango.DevState.UNKNOWN, timeout_s=30, what="the array UNKNOWN")
    assert NAMES[2] in rig.array.status()
    assert [str(s) for s in rig.array.PositionerStates][:2] != ["UNKNOWN", "UNKNOWN"]
    assert rig.devices[0].state() != tango.DevState.UNKNOWN and rig.devices[1].state() != tango.DevState.UNKNOWN
