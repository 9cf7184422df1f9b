"""End to end: a real dishmotiond on a free loopback port with a temporary state directory, driven over its
HTTP API on the simulated clock (--time-scale), checked against the library's plans (the Python module) and
against its own record (SQLite). Each test starts its own service and stops it by its pid, also on failure."""

import datetime
import json
import math
import os
import re
import signal
import socket
import sqlite3
import subprocess
import time
import tomllib
import urllib.error
import urllib.request

import sys

import pytest

import dishmotion as dm

sys.path.insert(0, os.path.dirname(__file__))

DAEMON = os.environ["DISHMOTIOND"]
SOURCE = os.environ["DISHMOTION_SOURCE_DIR"]
with open(os.path.join(SOURCE, "presets", "medicina-positioner.toml"), "rb") as f:
    PRESET = tomllib.load(f)
FC = PRESET["focus_change"]
TOL_MM = PRESET["position_tolerance_mm"]
SETTLE = PRESET["settle_s"]
POS = dm.operations.medicina_positioner()


class Daemon:
    def __init__(self, tmp, scale=50, extra=()):
        self.state = str(tmp / "state")
        self.proc = subprocess.Popen(
            [DAEMON, "--listen", "127.0.0.1:0", "--state-dir", self.state, "--time-scale", str(scale), *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        assert line.startswith("dishmotiond listening on 127.0.0.1:"), line + self.proc.stderr.read()
        self.url = "http://" + line.split()[-1]
        extra = list(extra)
        token = extra[extra.index("--token-file") + 1] if "--token-file" in extra else os.path.join(self.state, "token")
        with open(token) as f:
            self.token = f.read().strip()
        assert os.stat(token).st_mode & 0o777 == 0o600

    def request(self, method, path, body=None, token=True, raw=None):
        data = raw if raw is not None else (json.dumps(body).encode() if body is not None else None)
        req = urllib.request.Request(self.url + path, data=data, method=method)
        req.add_header("Content-Type", "application/json")
        if token:
            req.add_header("Authorization", "Bearer " + self.token)
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                text = r.read().decode()
                return r.status, (json.loads(text) if r.headers["Content-Type"] == "application/json" else text)
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read().decode())

    def ctl(self, *args):
        """The service's command-line client, `dishmotion ctl`, on this service with its token."""
        return subprocess.run([os.environ["DISHMOTION_CLI"], "ctl", "--url", self.url, "--token-file",
                               os.path.join(self.state, "token"), *args], capture_output=True, text=True, timeout=30)

    def get(self, path):
        code, body = self.request("GET", path, token=False)
        assert code == 200, body
        return body

    def command(self, name, expect="accepted", **args):
        code, a = self.request("POST", "/api/v1/commands", {"command": name, "args": args})
        assert code == 200, a
        assert a["answer"] == expect, a
        return a

    def wait(self, pred, timeout_s=60, what=""):
        t = time.time()
        while time.time() - t < timeout_s:
            s = self.get("/api/v1/status")
            if pred(s):
                return s
            time.sleep(0.02)
        raise AssertionError(f"timed out waiting for {what}: {s}")

    def stop(self):
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait()

    def db(self):
        return sqlite3.connect(os.path.join(self.state, "record.sqlite"))


@pytest.fixture
def service(tmp_path):
    d = Daemon(tmp_path)
    yield d
    d.stop()


def ready(d, receiver="KQW", el=45.0):
    d.command("set_elevation", elevation_deg=el)
    d.command("enable")
    d.wait(lambda s: s["summary_state"] == "ENABLED", what="ENABLED")
    d.command("setup", receiver=receiver)
    return d.wait(lambda s: s["motion_state"] == "READY", what="READY")


def axes_mm(s):
    return {a["name"]: a["actual_mm"] for a in s["axes"]}


def test_setup_reaches_the_receivers_positions_in_the_plans_time(service):
    d = service
    d.command("set_elevation", elevation_deg=45.0)
    d.command("enable")
    d.wait(lambda s: s["summary_state"] == "ENABLED")
    a = d.command("setup", receiver="KQW")
    s = d.wait(lambda s: s["motion_state"] == "READY", what="READY")
    want = POS.positions_for("KQW", math.radians(45.0))
    for name, v in axes_mm(s).items():
        assert abs(v - want[name] * 1e3) <= TOL_MM, (name, v, want[name] * 1e3)
    plan = POS.plan_setup("KQW", math.radians(45.0))
    # On the service's clock, from the record: the command's time to its completion event.
    time.sleep(0.3)
    db = d.db()
    t_cmd = db.execute("SELECT time FROM commands WHERE id = ?", (a["id"],)).fetchone()[0]
    t_done = db.execute("SELECT time FROM events WHERE command = ? AND kind = 'completion'", (a["id"],)).fetchone()[0]
    took = t_done - t_cmd
    # The plan's time, give or take the settle time, and the time to take the command: its time is read
    # before its commit, which the loop waits for (a few ms of real time, 50 times that on this clock).
    assert -SETTLE - 0.02 <= took - plan.total_time <= SETTLE + 0.25, (took, plan.total_time)
    c = d.get(f"/api/v1/commands/{a['id']}")
    assert c["completion"] == "done" and c["answer"] == "accepted" and c["args"] == {"receiver": "KQW"}


def test_elevation_tracking_10_to_80_degrees(service):
    d = service
    ready(d, el=10.0)
    d.command("elevation_tracking", on=True)
    d.wait(lambda s: s["motion_state"] == "TRACKING")
    for el in range(10, 81, 10):
        d.command("set_elevation", elevation_deg=float(el))
        want = POS.positions_for("KQW", math.radians(el))

        def on(s):
            return all(abs(v - want[n] * 1e3) <= TOL_MM for n, v in axes_mm(s).items()) and abs(s["elevation_deg"] - el) < 1e-9
        d.wait(on, what=f"on the receiver's positions at {el}°")


def test_focus_change_keeps_the_interlocks_in_every_sample(service):
    d = service
    ready(d)
    d.command("focus_change", to="primary", receiver="XXP")
    s = d.wait(lambda s: s["motion_state"] == "READY" and s["receiver"] == "XXP", timeout_s=120)
    want = POS.positions_for("XXP", math.radians(45.0))
    assert abs(axes_mm(s)["ZP"] - want["ZP"] * 1e3) <= TOL_MM
    # At the primary focus the mirror is parked: no pose, and the status says why (the value and its limit),
    # not "did not converge".
    assert s["pose"] is None and s["pose_reason"].startswith("subreflector parked"), s["pose_reason"]
    assert "mm" in s["pose_reason"] and "converge" not in s["pose_reason"], s["pose_reason"]
    d.command("set_elevation", elevation_deg=45.0)
    d.command("focus_change", to="secondary", receiver="KQW")
    s = d.wait(lambda s: s["motion_state"] == "READY" and s["receiver"] == "KQW", timeout_s=120)
    assert s["pose"] is not None and s["pose_reason"] is None, s
    time.sleep(0.3)  # the last telemetry batch
    rows = d.db().execute(
        "SELECT time, axis, demand, actual FROM telemetry ORDER BY time").fetchall()
    by_time = {}
    for t, axis, demand, actual in rows:
        by_time.setdefault(t, {})[axis] = (demand, actual)
    went_down = False
    for t, ax in by_time.items():
        for k in (0, 1):  # demands and actual positions
            zp, ay = ax["ZP"][k] * 1e3, ax["AY"][k] * 1e3
            if zp < FC["zp_retracted_mm"]:
                went_down = True
                assert ay >= FC["ay_clear_mm"] - 1e-9, (t, zp, ay)
    assert went_down and len(by_time) > 100


def test_beam_switch_on_source_fraction_matches_the_plan(tmp_path):
    d = Daemon(tmp_path, scale=20, extra=("--telemetry-rate-hz", "50"))
    try:
        ready(d)
        throw, dwell = 0.05, 2.0
        plan = POS.plan_beam_switch(math.radians(throw), dwell, cycles=10, receiver="KQW", el=math.radians(45))
        assert plan.sustainable
        a = d.command("beam_switch", throw_deg=throw, about="x", dwell_s=dwell, cycles=10)
        d.wait(lambda s: s["motion_state"] == "BEAM_SWITCHING")
        d.wait(lambda s: s["motion_state"] == "READY", timeout_s=120)
        time.sleep(0.3)
        db = d.db()
        start = db.execute("SELECT time FROM commands WHERE id = ?", (a["id"],)).fetchone()[0]
        rows = db.execute("SELECT time, axis, demand, actual FROM telemetry WHERE motion_state = 'BEAM_SWITCHING' "
                          "AND time >= ? ORDER BY time", (start,)).fetchall()
        samples = {}
        for t, axis, demand, actual in rows:
            samples.setdefault(t, {})[axis] = (demand, actual)
        plus, minus = dict(zip(POS.axis_names, plan.plus)), dict(zip(POS.axis_names, plan.minus))
        sub = ["AX", "AY", "AZ1", "AZ2", "AZ3"]
        times = sorted(samples)
        dt = times[1] - times[0]

        def at(t, q):  # demand on the end position and the mirror within the tolerance of it
            return all(abs(samples[t][n][0] - q[n]) < 1e-9 and abs(samples[t][n][1] - q[n]) <= TOL_MM * 1e-3
                       for n in sub)
        # Runs of samples at an end; on source is each run less the settling that starts it.
        runs, current = [], 0
        for t in times:
            if at(t, plus) or at(t, minus):
                current += 1
            elif current:
                runs.append(current * dt)
                current = 0
        if current:
            runs.append(current * dt)
        assert len(runs) == 20, runs
        on = sum(r - plan.settle_time for r in runs)
        measured = on / plan.total_time
        assert abs(measured - plan.on_source_fraction) <= 0.02, (measured, plan.on_source_fraction)
    finally:
        d.stop()


def test_a_move_beyond_a_stroke_is_rejected_with_the_value_and_the_limit(service):
    d = service
    ready(d)
    a = d.command("move", expect="rejected", AZ1_mm=500.0)
    assert a["code"] == "stroke" and a["refused_by"] == "values", a
    assert "500.000 mm" in a["reason"] and "125.000 mm" in a["reason"], a  # the value and the limit
    code, a = d.request("POST", "/api/v1/commands", {"command": "move", "args": {"AZ1_mm": "far"}})
    assert code == 400 and a["code"] == "argument" and "AZ1_mm" in a["reason"], a
    # The record keeps the code, and the rejection event carries it.
    rejections = [e for e in d.get("/api/v1/events?last=20") if e["kind"] == "rejection"]
    assert rejections and rejections[-1]["code"] == "stroke", rejections


@pytest.mark.parametrize("kind", [
    "drive_fault", "encoder_freeze", "overtemperature", "stuck", "prelimit", "emergency_stop", "link_loss"])
def test_every_fault_stops_every_axis_and_latches(tmp_path, kind):
    d = Daemon(tmp_path, scale=10)  # slow enough that the poll sees the move under way
    try:
        ready(d)
        # Moving when the fault comes (encoder freeze and a stuck axis show as a following error then).
        d.command("move", AZ1_mm=axes_mm(d.get("/api/v1/status"))["AZ1"] + 20.0)
        d.wait(lambda s: s["moving"])
        d.command("simulate_fault", axis="AZ1", kind=kind, on=True)
        s = d.wait(lambda s: s["summary_state"] == "FAULT" and not s["moving"], what="FAULT at rest")
        assert s["faults"], s
        time.sleep(0.5)
        assert all(abs(a["speed_mm_s"]) < 1e-6 for a in d.get("/api/v1/status")["axes"])
        events = d.get("/api/v1/events?since=0")
        faults = [e for e in events if e["kind"] == "fault"]
        assert faults, events
        if kind != "emergency_stop":
            assert any(e.get("axis") == "AZ1" for e in faults), faults
        a = d.command("reset", expect="rejected")
        assert a["code"] == "state" and a["refused_by"] == "state", a
        off = d.command("simulate_fault", axis="AZ1", kind=kind, on=False)
        # The loop takes it at its next period: reset once it is done (a reset before would still see the cause).
        t = time.time()
        while d.get(f"/api/v1/commands/{off['id']}")["completion"] != "done" and time.time() - t < 30:
            time.sleep(0.02)
        d.command("reset")
        d.wait(lambda s: s["summary_state"] == "DISABLED", what="DISABLED after reset")
    finally:
        d.stop()


def test_bad_requests_get_4xx_and_the_service_keeps_running(service):
    d = service
    assert d.request("POST", "/api/v1/commands", raw=b"{not json")[0] == 400
    assert d.request("POST", "/api/v1/commands", raw=b"x" * (2 << 20))[0] in (400, 413)
    code, a = d.request("POST", "/api/v1/commands", {"command": "fly"})
    assert code == 400 and a["code"] == "argument" and "fly" in a["reason"], a
    assert d.request("POST", "/api/v1/commands", {"command": "enable"}, token=False)[0] == 401
    code, a = d.request("POST", "/api/v1/commands", {"command": "set_elevation", "args": {"elevation_deg": True}})
    assert code == 400 and a["code"] == "argument" and "elevation_deg" in a["reason"], a
    code, a = d.request("POST", "/api/v1/commands", {"command": "set_elevation", "args": {"elevation_deg": 91}})
    assert code == 400 and a["code"] == "argument" and "91" in a["reason"], a
    assert d.request("GET", "/api/v1/nothing", token=False)[0] == 404
    # The queries' own arguments: named with their value and limit.
    for bad, why in (("interval_s=abc", "interval_s = 'abc' is not a number"),
                     ("interval_s=nan", "interval_s = nan is outside [0, 86400] s"),
                     ("interval_s=-1", "interval_s = -1 is outside [0, 86400] s")):
        code, a = d.request("GET", f"/api/v1/telemetry?{bad}", token=False)
        assert code == 400 and a["code"] == "argument" and why in a["reason"], (bad, a)
    assert d.request("GET", "/api/v1/sky", token=False)[0] == 404  # the subreflector has no sky
    assert d.get("/api/v1/status")["summary_state"] == "STANDBY"
    # The last events: the newest, oldest first.
    every = d.get("/api/v1/events?since=0&limit=10000")
    last = d.get("/api/v1/events?last=3")
    assert last == every[-3:], (last, every[-3:])
    # Query parameters: a value that is not a whole number, or beyond its range, is a 400 naming the parameter,
    # its value and the range; nothing is clamped.
    for bad, name in (("last=abc", "last"), ("last=0", "last"), ("last=10001", "last"), ("limit=-5", "limit"),
                      ("limit=20000", "limit"), ("since=1e3", "since"), ("since=99999999999999999999", "since")):
        code, a = d.request("GET", f"/api/v1/events?{bad}", token=False)
        value = bad.split("=")[1]
        assert code == 400 and a["code"] == "argument" and f"{name} = '{value}'" in a["reason"], (bad, a)
    code, a = d.request("GET", "/api/v1/commands/x1", token=False)
    assert code == 400 and a["code"] == "argument" and "id = 'x1'" in a["reason"], a
    # Every error answer has the one shape: a code and a reason.
    for method, path, want in (("GET", "/api/v1/nothing", (404, "not_found")), ("DELETE", "/api/v1/status", (405, "method")),
                               ("POST", "/api/v1/commands", (401, "token"))):
        code, a = d.request(method, path, token=False)
        assert (code, a["code"]) == want and a["reason"], (method, path, code, a)


def test_kill_9_during_tracking_loses_no_acknowledged_command(tmp_path):
    d = Daemon(tmp_path)
    ready(d)
    d.command("elevation_tracking", on=True)
    ids = [d.command("set_elevation", elevation_deg=45.0 + i * 0.5)["id"] for i in range(40)]
    os.kill(d.proc.pid, signal.SIGKILL)
    d.proc.wait()
    db = d.db()
    assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    got = {r[0]: r[1] for r in db.execute("SELECT id, answer FROM commands")}
    assert all(got.get(i) == "accepted" for i in ids)


def test_sigterm_brings_the_axes_to_rest_and_exits_0(tmp_path):
    d = Daemon(tmp_path, scale=10)  # slow enough that the poll sees the move under way
    ready(d)
    d.command("move", AZ1_mm=axes_mm(d.get("/api/v1/status"))["AZ1"] + 30.0)
    d.wait(lambda s: s["moving"])
    os.kill(d.proc.pid, signal.SIGTERM)
    assert d.proc.wait(timeout=30) == 0
    last = d.db().execute("SELECT speed FROM telemetry WHERE axis = 'AZ1' ORDER BY time DESC LIMIT 1").fetchone()
    assert abs(last[0]) < 1e-6


def test_hup_and_usr_signals_are_ignored_and_quit_stops_safely(tmp_path):
    """SIGHUP, SIGUSR1 and SIGUSR2 leave the service running and its move under way (their default action
    killed it mid-move); SIGQUIT stops it as SIGTERM does: the axes at rest, exit 0."""
    d = Daemon(tmp_path, scale=10)
    try:
        ready(d)
        start = axes_mm(d.get("/api/v1/status"))["AZ1"]
        a = d.command("move", AZ1_mm=start + 20.0)
        d.wait(lambda s: s["moving"])
        for sig in (signal.SIGHUP, signal.SIGUSR1, signal.SIGUSR2):
            os.kill(d.proc.pid, sig)
        time.sleep(0.3)
        assert d.proc.poll() is None
        d.wait(lambda s: d.get(f"/api/v1/commands/{a['id']}")["completion"] == "done", timeout_s=60,
               what="the move carried out")
        d.command("move", AZ1_mm=start)
        d.wait(lambda s: s["moving"])
        os.kill(d.proc.pid, signal.SIGQUIT)
        assert d.proc.wait(timeout=30) == 0
        out = d.proc.stdout.read()
        assert out.count("ignored") == 3 and "every axis to rest" in out, out
        last = d.db().execute("SELECT speed FROM telemetry WHERE axis = 'AZ1' ORDER BY time DESC LIMIT 1").fetchone()
        assert abs(last[0]) < 1e-6
    finally:
        d.stop()


def test_one_service_per_state_directory(tmp_path):
    d = Daemon(tmp_path)
    try:
        r = subprocess.run([DAEMON, "--listen", "127.0.0.1:0", "--state-dir", d.state], capture_output=True,
                           text=True, timeout=30)
        assert r.returncode == 2, r
        assert f"in use by another dishmotiond (pid {d.proc.pid})" in r.stderr, r.stderr
        assert d.get("/api/v1/status")["summary_state"] == "STANDBY"  # the first one goes on
    finally:
        d.stop()
    # Once it is gone (even by kill -9: the kernel drops the lock), a new one starts on the directory.
    d2 = Daemon(tmp_path)
    os.kill(d2.proc.pid, signal.SIGKILL)
    d2.proc.wait(timeout=10)
    d3 = Daemon(tmp_path)
    d3.stop()
    assert d3.proc.returncode == 0


def test_the_state_is_its_owners_alone_and_nothing_is_created_before_the_port(tmp_path):
    # The state directory 0700, the record and every file beside it 0600 (issue 21), also for a directory
    # that existed with a wider mode.
    (tmp_path / "state").mkdir(mode=0o755)
    os.chmod(tmp_path / "state", 0o755)
    d = Daemon(tmp_path)
    try:
        d.command("set_elevation", elevation_deg=45.0)  # a commit: the log and shared-memory files exist
        assert os.stat(d.state).st_mode & 0o777 == 0o700
        files = sorted(os.listdir(d.state))
        assert {"record.sqlite", "record.sqlite-wal", "token", "lock"} <= set(files), files
        for f in files:
            assert os.stat(os.path.join(d.state, f)).st_mode & 0o777 == 0o600, f
        # A port in use: exit 2 naming the address, and no state directory made for it.
        port = d.url.rsplit(":", 1)[1]
        other = tmp_path / "other"
        r = subprocess.run([DAEMON, "--listen", f"127.0.0.1:{port}", "--state-dir", str(other)],
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 2, r
        assert f"cannot listen on 127.0.0.1:{port}" in r.stderr, r.stderr
        assert not other.exists()
    finally:
        d.stop()


def test_a_foreign_host_is_refused(tmp_path):
    # DNS rebinding (issue 21): a page of another site whose name now points here names its own Host.
    d = Daemon(tmp_path, extra=("--host-name", "Dish.Example.org"))
    try:
        port = d.url.rsplit(":", 1)[1]

        def get(host):
            req = urllib.request.Request(d.url + "/api/v1/status")
            req.add_header("Host", host)
            try:
                with urllib.request.urlopen(req, timeout=10) as r:
                    return r.status, None
            except urllib.error.HTTPError as e:
                return e.code, json.loads(e.read().decode())

        for ok in (f"127.0.0.1:{port}", f"localhost:{port}", f"dish.example.org:{port}", "dish.example.org"):
            assert get(ok)[0] == 200, ok
        for bad in ("evil.example", f"evil.example:{port}", f"127.0.0.1:{int(port) + 1}", "dish.example.org.evil"):
            code, body = get(bad)
            assert code == 403 and body["code"] == "host", (bad, code, body)
        code, body = get("evil.example")
        assert "evil.example" in body["reason"] and f"127.0.0.1:{port}" in body["reason"], body
        # The stream too, even when its Origin agrees with the foreign Host.
        s = socket.create_connection(("127.0.0.1", int(port)), timeout=10)
        s.sendall(b"GET /api/v1/stream HTTP/1.1\r\nHost: evil.example\r\nOrigin: http://evil.example\r\n"
                  b"Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n"
                  b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n")
        assert s.recv(4096).startswith(b"HTTP/1.1 403"), "the stream admitted a foreign Host"
        s.close()
    finally:
        d.stop()


def test_listen_takes_ipv6_and_localhost_and_names_what_it_refuses(tmp_path):
    for listen, shown in (("[::1]:0", "[::1]:"), ("localhost:0", "127.0.0.1:")):
        p = subprocess.Popen([DAEMON, "--listen", listen, "--state-dir", str(tmp_path / "s")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = p.stdout.readline()
            assert line.startswith("dishmotiond listening on " + shown), (listen, line, p.stderr.read())
            url = "http://" + line.split()[-1] + "/api/v1/status"
            with urllib.request.urlopen(url, timeout=10) as r:
                assert json.loads(r.read())["summary_state"] == "STANDBY"
        finally:
            p.send_signal(signal.SIGTERM)
            assert p.wait(timeout=30) == 0
    for bad in ("example.org:0", "::1:0", "[::1]", "127.0.0.1:port"):
        r = subprocess.run([DAEMON, "--listen", bad, "--state-dir", str(tmp_path / "bad")], capture_output=True,
                           text=True, timeout=30)
        assert r.returncode == 2 and bad in r.stderr, (bad, r.stderr)
        assert not (tmp_path / "bad").exists()


def test_a_token_file_with_crlf_line_endings_is_read_without_its_cr(tmp_path):
    token = tmp_path / "token.txt"
    token.write_bytes(b"0123456789abcdef0123456789abcdef\r\n")
    token.chmod(0o600)
    d = Daemon(tmp_path, extra=("--token-file", str(token)))
    try:
        d.token = "0123456789abcdef0123456789abcdef"
        code, a = d.request("POST", "/api/v1/commands", {"command": "set_elevation", "args": {"elevation_deg": 45}})
        assert code == 200 and a["answer"] == "accepted", a
    finally:
        d.stop()
    # An unreadable token file says so (not "shorter than 16 characters").
    token.chmod(0o000)
    if os.geteuid() != 0:  # root reads any file
        r = subprocess.run([DAEMON, "--listen", "127.0.0.1:0", "--state-dir", str(tmp_path / "s2"), "--token-file",
                            str(token)], capture_output=True, text=True, timeout=30)
        assert r.returncode == 2 and "cannot read the token file" in r.stderr, r


def test_the_ctl_client_and_the_telemetry_export(service, tmp_path):
    d = service
    cli = os.environ["DISHMOTION_CLI"]
    ctl = d.ctl
    assert ctl("elevation", "45").returncode == 0
    r = ctl("enable")
    assert r.returncode == 0 and "accepted" in r.stdout, r
    d.wait(lambda s: s["summary_state"] == "ENABLED")
    d.command("set_elevation", elevation_deg=45.0)  # fresh: at 50x, a loaded machine's second is 50 s here
    assert ctl("setup", "KQW").returncode == 0
    d.wait(lambda s: s["motion_state"] == "READY")
    r = ctl("--json", "status")
    assert r.returncode == 0 and json.loads(r.stdout)["receiver"] == "KQW"
    r = ctl("move", "AZ1=900")
    assert r.returncode == 3 and "900.000 mm" in r.stdout and "125.000 mm" in r.stdout, r
    r = ctl("move", "AZ1=far")
    assert r.returncode == 2 and "not a number" in r.stderr, r
    r = subprocess.run([cli, "ctl", "--url", d.url, "--token-file", str(tmp_path / "none"), "stop"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "cannot read the token" in r.stderr
    r = ctl("offset", "z=1.5", "theta_x=0.005")
    assert r.returncode == 0, r
    s = d.wait(lambda s: "virtual" in s["offsets"])
    assert s["offsets"]["virtual"]["user"] == {"z_mm": 1.5, "theta_x_deg": 0.005}
    assert ctl("offset", "--clear", "ALL").returncode == 0
    r = ctl("status")
    assert r.returncode == 0 and "pose  x" in r.stdout, r
    r = ctl("point", "180", "45")
    assert r.returncode == 2 and "XY mount" in r.stdout + r.stderr, r
    r = ctl("events")
    assert r.returncode == 0 and "STARTING -> READY" in r.stdout
    # Times in UTC, matching the record's seconds since 1970 (the --json form) to the millisecond.
    rj = ctl("--json", "events")
    assert rj.returncode == 0, rj
    j = json.loads(rj.stdout)
    first = r.stdout.splitlines()[0].split()
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z", first[1]), first
    t = datetime.datetime.strptime(first[1], "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=datetime.timezone.utc)
    assert int(first[0]) == j[0]["id"] and abs(t.timestamp() - j[0]["time"]) < 1e-3, (first, j[0])
    time.sleep(0.3)
    out = tmp_path / "t.csv"
    r = subprocess.run([cli, "telemetry", "export", "--state-dir", d.state, "--from", "2000-01-01T00:00:00",
                        "--to", "2100-01-01T00:00:00", "--axes", "AZ1,ZP", "--csv", str(out)],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r
    lines = out.read_text().splitlines()
    assert lines[0].startswith("time,axis,demand_mm") and len(lines) > 10
    assert {l.split(",")[1] for l in lines[1:]} == {"AZ1", "ZP"}
    # Every recorded row of those axes up to the last exported, once (the record read back by SQL).
    last = max(float(l.split(",")[0]) for l in lines[1:])
    n = d.db().execute("SELECT COUNT(*) FROM telemetry WHERE axis IN ('AZ1', 'ZP') AND time <= ?",
                       (last + 5e-4,)).fetchone()[0]
    assert len(lines) - 1 == n, (len(lines) - 1, n)


def test_the_stream_sends_samples_at_the_telemetry_rate_and_every_event(service):
    from wsclient import WebSocket
    d = service
    host, port = d.url[len("http://"):].split(":")
    ws = WebSocket(host, int(port), "/api/v1/stream")
    first = json.loads(ws.read())
    assert first["type"] == "status" and first["status"]["summary_state"] == "STANDBY"
    d.command("set_elevation", elevation_deg=45.0)
    a = d.command("enable")
    samples, events = [], []
    while len(samples) < 30 or not any(e.get("command") == a["id"] for e in events):
        m = json.loads(ws.read())
        (samples if m["type"] == "sample" else events).append(m)
    ws.close()
    times = [s["time"] for s in samples]
    gaps = [b - a for a, b in zip(times, times[1:])]
    # 10 Hz on the service's clock (the stream may drop messages for a slow client, not here).
    assert all(abs(g - 0.1) < 0.011 for g in gaps), gaps
    assert {ax["name"] for ax in samples[-1]["axes"]} == {"AX", "AY", "AZ1", "AZ2", "AZ3", "YP", "ZP"}
    assert any(e["kind"] == "state" and "ENABLED" in e["text"] for e in events)


def test_program_track_over_the_api(service):
    d = service
    ready(d)
    s = d.get("/api/v1/status")
    x0 = axes_mm(s)["AX"]
    t0 = s["time"] + 2.0
    pts = [{"utc": t0 + 0.2 * k, "AX_mm": x0 + 0.5 * math.sin(k / 10)} for k in range(60)]
    a = d.command("program_track", points=pts[:30])
    d.command("program_track", points=pts[30:])
    d.wait(lambda s: s["motion_state"] == "TRACKING")
    s = d.wait(lambda s: s["motion_state"] == "READY", timeout_s=60, what="the end of the track")
    assert abs(axes_mm(s)["AX"] - pts[-1]["AX_mm"]) <= TOL_MM
    time.sleep(0.3)  # the recorder's batch
    c = d.get(f"/api/v1/commands/{a['id']}")
    assert c["completion"] == "done"
    assert any("underrun" in e["text"] for e in d.get("/api/v1/events?since=0"))
    # A point in the past, and one too fast, are refused with the value and the limit.
    r = d.command("program_track", expect="rejected", points=[{"utc": 1.0, "AX_mm": 0.0}])
    assert r["code"] == "argument", r
    assert d.get(f"/api/v1/commands/{r['id']}")["code"] == "argument"


def test_position_at_interpolates_the_record(service):
    d = service
    ready(d)
    s = d.get("/api/v1/status")
    time.sleep(0.3)
    rows = d.db().execute("SELECT DISTINCT time FROM telemetry ORDER BY time").fetchall()
    t0, t1 = rows[-3][0], rows[-2][0]
    mid = (t0 + t1) / 2
    r = d.get(f"/api/v1/position_at?time={mid}")
    got = {a["name"]: a["actual_mm"] for a in r["axes"]}
    db = d.db()
    for name in ("AX", "AZ1", "ZP"):
        a0 = db.execute("SELECT actual FROM telemetry WHERE time = ? AND axis = ?", (t0, name)).fetchone()[0]
        a1 = db.execute("SELECT actual FROM telemetry WHERE time = ? AND axis = ?", (t1, name)).fetchone()[0]
        assert abs(got[name] - 500 * (a0 + a1)) < 1e-9
    assert d.request("GET", "/api/v1/position_at?time=1000", token=False)[0] == 404
    assert d.request("GET", "/api/v1/position_at", token=False)[0] == 400


SUB = dm.medicina_subreflector()


def pose_of(readings_mm):
    """The mirror's pose from the five readings [mm] by the library's forward model (the Python module)."""
    import numpy as np
    f = SUB.forward(np.array([readings_mm[n] * 1e-3 for n in SUB.actuator_names]))
    assert f.converged
    return f.pose


def settled(d, also=lambda s: True):
    """At rest, READY, and `also` true (a command's effect seen: on a loaded machine the loop may take it a
    few periods after its answer); twice, 0.1 s apart, so that a motion it starts has started."""
    def ok(s):
        return s["motion_state"] == "READY" and not s["moving"] and s["active_command"] is None and also(s)
    d.wait(ok, what="at rest")
    time.sleep(0.1)
    return d.wait(ok, what="at rest")


def test_virtual_axis_offsets_move_the_pose_by_the_offset(service):
    d = service
    ready(d)
    p0 = pose_of(axes_mm(settled(d)))
    d.command("set_elevation", elevation_deg=45.0)
    d.command("set_offset", kind="user", z_mm=2.0)
    d.command("set_offset", kind="system", theta_x_deg=0.01)
    s = settled(d, lambda s: "virtual" in s["offsets"] and len(s["offsets"]["virtual"]) == 2)
    assert s["offsets"]["virtual"] == {"user": {"z_mm": 2.0}, "system": {"theta_x_deg": 0.01}}, s["offsets"]
    # The axis offsets they became are in the axes' entries, and the mirror's pose moved by the offsets only
    # (within the position tolerance's worth of pose).
    assert {"AZ1", "AZ2", "AZ3"} <= set(s["offsets"])
    p1 = pose_of(axes_mm(s))
    assert abs((p1.z - p0.z) * 1e3 - 2.0) < 0.05, (p0, p1)
    assert abs(math.degrees(p1.theta_x - p0.theta_x) - 0.01) < 2e-4, (p0, p1)
    assert abs(p1.x - p0.x) * 1e3 < 0.05 and abs(p1.y - p0.y) * 1e3 < 0.05
    assert abs(math.degrees(p1.theta_y - p0.theta_y)) < 2e-4
    # Clearing a virtual axis takes back exactly what it added; ALL clears the rest. (A fresh elevation first:
    # at 50x, 10 s of the service's clock without one is 0.2 s here, and a stale elevation holds the axes.)
    d.command("set_elevation", elevation_deg=45.0)
    d.command("clear_offset", kind="user", axis="z")
    p2 = pose_of(axes_mm(settled(d, lambda s: "user" not in s["offsets"].get("virtual", {}))))
    assert abs(p2.z - p0.z) * 1e3 < 0.05 and abs(math.degrees(p2.theta_x - p0.theta_x) - 0.01) < 2e-4
    d.command("set_elevation", elevation_deg=45.0)
    d.command("clear_offset", kind="system", axis="ALL")
    s = settled(d, lambda s: s["offsets"] == {})
    assert "virtual" not in s["offsets"] and s["offsets"] == {}, s["offsets"]
    # Beyond a virtual-axis limit or with the wrong unit: refused with the value.
    code, r = d.request("POST", "/api/v1/commands", {"command": "set_offset", "args": {"kind": "user", "z_deg": 1}})
    assert code == 400 and r["code"] == "argument" and "z_deg" in r["reason"], r


def test_a_focus_scan_on_the_virtual_z_axis(service):
    d = service
    ready(d)
    p0 = pose_of(axes_mm(settled(d)))
    a = d.command("scan", axis="z", range_mm=4.0, duration_s=8.0)
    d.wait(lambda s: s["motion_state"] == "SCANNING", what="SCANNING")
    s = settled(d)
    time.sleep(0.3)  # the recorder's batch
    c = d.get(f"/api/v1/commands/{a['id']}")
    assert c["completion"] == "done", c
    # From the record: the pose's z went from −2 to +2 mm about the start, x and y stayed (the actuators'
    # straight line between the ends), and it came back.
    db = d.db()
    rows = db.execute("SELECT time, axis, actual FROM telemetry WHERE time >= (SELECT time FROM commands WHERE "
                      "id = ?) ORDER BY time", (a["id"],)).fetchall()
    by_time = {}
    for t, axis, v in rows:
        by_time.setdefault(t, {})[axis] = v * 1e3  # the record is in metres
    zs, xs = [], []
    for t, r in sorted(by_time.items()):
        if all(n in r for n in SUB.actuator_names):
            p = pose_of(r)
            zs.append((p.z - p0.z) * 1e3)
            xs.append(max(abs(p.x - p0.x), abs(p.y - p0.y)) * 1e3)
    assert min(zs) < -1.95 and max(zs) > 1.95 and min(zs) > -2.1 and max(zs) < 2.1, (min(zs), max(zs))
    assert max(xs) < 0.05
    p1 = pose_of(axes_mm(s))
    assert abs(p1.z - p0.z) * 1e3 < 0.05
    r = d.command("scan", expect="rejected", axis="theta_x", range_deg=0.5, duration_s=0.1)
    assert r["code"] == "speed", r


def weak_z_drives(path, torque_nm):
    """The Medicina drives with weaker Z motors (continuous torque and current scaled down): a beam switch
    that the preset's motors sustain fails their S5 check."""
    import re
    text = open(os.path.join(SOURCE, "presets", "medicina-drives.toml")).read()
    parts = text.split("[[actuator]]")
    for k, p in enumerate(parts):
        if re.search(r'^name = "Z[123]"', p, re.M):
            parts[k] = (p.replace("continuous_torque_nm = 1.2", f"continuous_torque_nm = {torque_nm}")
                        .replace("continuous_current_a = 3.429", f"continuous_current_a = {torque_nm / 0.35:.4f}"))
    path.write_text("[[actuator]]".join(parts))


def test_a_beam_switch_the_z_motors_cannot_sustain_is_refused_with_the_shortest_dwell(tmp_path):
    # A third of the preset's continuous torque: the RMS torque of a fast switch is beyond it, a slower one
    # passes (below 0.35 N·m the viscous friction alone is).
    weak_z_drives(tmp_path / "weak.toml", 0.4)
    (tmp_path / "service.toml").write_text(f'drives_file = "{tmp_path / "weak.toml"}"\n')
    d = Daemon(tmp_path, extra=("--config", str(tmp_path / "service.toml")))
    try:
        ready(d)
        d.command("set_elevation", elevation_deg=45.0)
        r = d.command("beam_switch", expect="rejected", throw_deg=0.05, about="x", dwell_s=0.1, cycles=3)
        assert r["code"] == "speed", r
        assert "Z1 rms_torque fails its S5 check at dwell 0.1 s" in r["reason"] and "shortest dwell" in r["reason"], r
        shortest = float(r["reason"].split("shortest dwell that passes is ")[1].split(" s")[0])
        assert shortest > 0.1
        # The dwell it names passes (a little above it, for the rounding of the message).
        d.command("beam_switch", throw_deg=0.05, about="x", dwell_s=shortest * 1.01 + 1e-3, cycles=1)
    finally:
        d.stop()


def test_program_track_of_poses(service):
    d = service
    ready(d)
    p0 = pose_of(axes_mm(settled(d)))
    t0 = d.get("/api/v1/status")["time"] + 1.0
    pts = [{"utc": t0 + 0.2 * k, "x_mm": p0.x * 1e3, "y_mm": p0.y * 1e3, "z_mm": p0.z * 1e3 + 0.5 * math.sin(k / 8),
            "theta_x_deg": math.degrees(p0.theta_x), "theta_y_deg": math.degrees(p0.theta_y)} for k in range(40)]
    d.command("program_track", points=pts)
    d.wait(lambda s: s["motion_state"] == "TRACKING", what="TRACKING")
    s = d.wait(lambda s: s["motion_state"] == "READY" and not s["moving"], timeout_s=60, what="the track's end")
    p1 = pose_of(axes_mm(s))
    assert abs(p1.z * 1e3 - pts[-1]["z_mm"]) < 0.05 and abs(p1.x - p0.x) * 1e3 < 0.05, (p0, p1)
    bad = dict(pts[0], utc=t0 + 100)
    del bad["theta_y_deg"]
    code, r = d.request("POST", "/api/v1/commands", {"command": "program_track", "args": {"points": [bad]}})
    assert code == 400 and r["code"] == "argument" and "theta_y_deg" in r["reason"], r


def test_the_medicina_demo_completes_every_step_and_shows_the_receiver_back(tmp_path):
    """The newcomer's first look (README's first command): each step waits for its completion, so none is
    superseded, and the focus change back ends with the receiver at KQW before the park."""
    d = Daemon(tmp_path, scale=50, extra=("--demo",))  # 1 s of its clock every 20 ms: room on a loaded machine
    try:
        lines = []
        deadline = time.time() + 120
        while time.time() < deadline:
            line = d.proc.stdout.readline()
            lines.append(line)
            if "demo done" in line or not line:
                break
        text = "".join(lines)
        assert "demo done" in text, text
        completions = [l.split(":")[0].strip() for l in lines if l.startswith("    ") and not l.startswith("    state")]
        assert len(completions) == 7 and set(completions) == {"done"}, text  # enable … park: none superseded
        back = text.split('"to":"secondary"')[-1].split("> park")[0]
        assert "TRANSFER_TO_SECONDARY" in back and "receiver KQW" in back.split("TRANSFER_TO_SECONDARY")[-1], text
        assert "state ENABLED/PARKED" in text, text
    finally:
        d.stop()


def test_telemetry_pages_follow_their_link_to_every_row_once(service):
    d = service
    time.sleep(1.0)  # 50 s of the service's clock: 500 samples
    rows, csv_rows = [], []
    for fmt, out in (("json", rows), ("csv", csv_rows)):
        url, pages = f"{d.url}/api/v1/telemetry?from=0&to=4102444800&axes=AX,ZP&limit=37&format={fmt}", 0
        while url:
            with urllib.request.urlopen(url, timeout=30) as r:
                link, body = r.headers.get("Link"), r.read().decode()
            if fmt == "json":
                page = json.loads(body)
                out += [(x["time"], x["axis"]) for x in page["rows"]]
                assert (page["next"] is None) == (link is None), (page["next"], link)
            else:
                lines = body.splitlines()
                assert lines[0].startswith("time,axis,demand_mm")
                out += [(float(x.split(",")[0]), x.split(",")[1]) for x in lines[1:]]
            url = None
            if link:
                m = re.fullmatch(r'<(/api/v1/telemetry\?[^>]*)>; rel="next"', link)
                assert m, link
                url = d.url + m.group(1)
            pages += 1
            assert pages < 1000
        assert pages > 10
    # Every row of those axes up to the last one read, once, in the record's order (read back by SQL).
    want = d.db().execute("SELECT time, axis FROM telemetry WHERE axis IN ('AX', 'ZP') AND time <= ? ORDER BY time, rowid",
                          (rows[-1][0],)).fetchall()
    assert rows == [tuple(w) for w in want]
    assert [(round(t, 3), a) for t, a in csv_rows[:len(rows)]] == [(round(t, 3), a) for t, a in rows]
    # The page's bounds are the API's: refused beyond, named with the value.
    for bad in ("limit=0", "limit=2001", "after=nonsense"):
        code, a = d.request("GET", f"/api/v1/telemetry?{bad}", token=False)
        assert code == 400 and a["code"] == "argument" and bad.split("=")[1] in a["reason"], (bad, a)


def test_after_a_restart_the_simulated_axes_resume_where_the_record_left_them(tmp_path):
    d = Daemon(tmp_path)
    try:
        at = axes_mm(ready(d))  # the KQW positions: every axis away from where a new service starts
    finally:
        d.stop()
    last = {a: v * 1e3 for a, v in d.db().execute(
        "SELECT axis, actual FROM telemetry WHERE time = (SELECT MAX(time) FROM telemetry)")}
    fresh = Daemon(tmp_path / "other")
    try:
        rest = axes_mm(fresh.get("/api/v1/status"))
    finally:
        fresh.stop()
    assert max(abs(at[n] - rest[n]) for n in at) > 10, (at, rest)  # the restart has something to show
    d = Daemon(tmp_path)
    try:
        s = d.get("/api/v1/status")
        for n, v in axes_mm(s).items():
            assert abs(v - last[n]) < 1e-6, (n, v, last[n])
        assert s["summary_state"] == "STANDBY"
    finally:
        d.stop()
