"""Hamlib's rotctld protocol on the RPA XY mount (docs/protocols.md), tested with the real clients: `rotctl -m 2`
(Debian's libhamlib-utils), an exchange compared line by line with `rotctld -m 1` (Hamlib's dummy rotator), a
gpredict-style client following a pass, refusals with their events, and malformed input."""

import math
import os
import re
import signal
import socket
import subprocess
import time

import pytest

import dishmotion as dm
from helpers import FrontDaemon, connect, free_port

MOUNT = dm.rpa_xy_mount()
EL_LIMIT = math.degrees(MOUNT.elevation_limit)


@pytest.fixture
def mount(tmp_path):
    d = FrontDaemon(tmp_path, scale=10, extra=("--preset", "rpa", "--rotctld", "127.0.0.1:0"))
    try:
        d.command("enable")
        d.wait(lambda s: s["summary_state"] == "ENABLED", what="ENABLED")
        yield d
    finally:
        d.stop()


def complete(cmd, data):
    """Whether `data` is the whole reply to `cmd` (rotctld's framing: RPRT ends a setter's or an extended reply;
    a getter's values end with their last line)."""
    if re.search(rb"RPRT -?\d+\n$", data):
        return True
    c = cmd.lstrip()
    if c[:1] in "+;|,":
        return False
    if c.startswith("\\dump_state"):
        return data.endswith(b"done\n")
    if c in ("p", "\\get_pos"):
        return data.count(b"\n") == 2
    if c in ("_", "s", "\\get_info", "\\get_status"):
        return data.count(b"\n") == 1
    return False


def exchange(sock, cmd, timeout=5.0):
    sock.sendall(cmd.encode() + b"\n")
    data = b""
    deadline = time.time() + timeout
    while not complete(cmd, data):
        sock.settimeout(max(0.01, deadline - time.time()))
        try:
            chunk = sock.recv(4096)
        except socket.timeout:
            raise AssertionError(f"no complete reply to {cmd!r}: {data!r}")
        if not chunk:
            break
        data += chunk
    return data.decode()


def rotctl(port, *args):
    r = subprocess.run(["rotctl", "-m", "2", "-r", f"127.0.0.1:{port}", *args], capture_output=True, text=True,
                       timeout=30)
    return r.returncode, r.stdout, r.stderr


def direction(d):
    p = d.get("/api/v1/status")["pose"]
    return p["azimuth_deg"] % 360.0, p["elevation_deg"]


def wait_at(d, az, el, tol=0.05):
    def there(s):
        p = s["pose"]
        daz = (p["azimuth_deg"] - az + 180.0) % 360.0 - 180.0
        return not s["moving"] and abs(daz) < tol and abs(p["elevation_deg"] - el) < tol
    return d.wait(there, what=f"at az {az} el {el}")


def test_rotctl_sets_gets_stops_parks_and_reads_the_real_limits(mount):
    port = mount.fronts["rotctld"]
    # set: the direction through Bock's kinematics; get: the forward kinematics of the actual lengths.
    rc, out, err = rotctl(port, "P", "200", "40")
    assert rc == 0, err
    wait_at(mount, 200.0, 40.0)
    rc, out, err = rotctl(port, "p")
    assert rc == 0, err
    az, el = (float(x) for x in out.split())
    saz, sel = direction(mount)
    assert abs(az - round(saz, 2)) < 0.006 and abs(el - round(sel, 2)) < 0.006
    assert abs(az - 200.0) < 0.05 and abs(el - 40.0) < 0.05
    # stop: a slew under way ends at rest, short of its target.
    assert rotctl(port, "P", "120", "70")[0] == 0
    mount.wait(lambda s: s["moving"], what="moving")
    assert rotctl(port, "S")[0] == 0
    s = mount.wait(lambda s: not s["moving"] and s["motion_state"] == "READY", what="stopped")
    assert abs(s["pose"]["elevation_deg"] - 70.0) > 0.1
    # park: the stow at the zenith.
    assert rotctl(port, "K")[0] == 0
    mount.wait(lambda s: s["motion_state"] == "PARKED", what="PARKED")
    assert abs(direction(mount)[1] - 90.0) < 0.05
    # info
    rc, out, _ = rotctl(port, "_")
    assert rc == 0 and "dishmotion" in out and "RPA" in out
    # dump_state: rotctl read the mount's real limits at open: below the elevation limit it refuses by itself
    # (Hamlib's rot_set_position against min_el), and nothing reaches the service.
    # (Counted by what a command leaves: a record and, refused, a rejection event; the park's own events may
    # still be on their way to the record.)
    def commands():
        return mount.db().execute("SELECT COUNT(*) FROM commands").fetchone()[0], len(mount.events("rejection"))
    before = commands()
    rc, out, err = rotctl(port, "P", "100", f"{EL_LIMIT - 2:.1f}")
    assert rc != 0
    time.sleep(0.3)
    assert commands() == before
    with connect(port) as s:
        dump = exchange(s, "\\dump_state")
    assert dump == (f"1\n2\nmin_az=0.000000\nmax_az=360.000000\nmin_el={EL_LIMIT:.6f}\nmax_el=90.000000\n"
                    "south_zero=0\nrot_type=AzEl\ndone\n")


SCRIPT = ["\\dump_state", "p", "+p", ";p", "|p", ",p", "P 100 40", "+P 101 41", ";P 102 42", "\\set_pos 103 43",
          "+\\get_pos", "S", "+S", "K", "+K", "\\stop", "\\park", "_", "+_", ";_", "\\get_info", "s", "+s",
          "M 2 50", "+M 8 50", "\\move 16 20", "+\\dump_state", ";\\dump_state", "P 100 40", "R 1"]


def shape(cmd, reply):
    """A reply with what depends on the mount (numbers, the info text, the motion flags, the model) replaced: the
    framing, labels, separators and codes are what must agree."""
    ext = cmd[:1] in "+;|,"
    base = cmd.lstrip("+;|,")
    r = reply
    if base in ("_", "\\get_info"):
        r = re.sub(r"Info: [^\n;|,]*", "Info: <info>", r) if ext else re.sub(r"^[^\n]*\n", "<info>\n", r)
    if base in ("s", "\\get_status"):
        r = (re.sub(r"Status flags: [A-Z_ ]*", "Status flags: <flags>", r) if ext
             else re.sub(r"^[A-Z_ ]*\n", "<flags>\n", r))
    r = re.sub(r"-?\d+\.\d+", "<num>", r)
    if base == "\\dump_state":
        r = re.sub(r"Rotor Model: \d+", "Rotor Model: <model>", r)
        r = re.sub(r"^1\n\d+\n", "1\n<model>\n", r)
    return r


def test_the_replies_have_rotctlds_framing_line_for_line(mount, tmp_path):
    ours = mount.fronts["rotctld"]
    ref_port = free_port()
    ref = subprocess.Popen(["rotctld", "-m", "1", "-T", "127.0.0.1", "-t", str(ref_port)], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    try:
        with connect(ref_port) as r, connect(ours) as o:
            for cmd in SCRIPT:
                a, b = exchange(r, cmd), exchange(o, cmd)
                if cmd.startswith("R"):
                    # reset: the dummy has one (RPRT 0); this mount has none in Hamlib's sense (RIG_ENAVAIL).
                    assert a == "RPRT 0\n" and b == "RPRT -11\n"
                    continue
                assert shape(cmd, a).split("\n") == shape(cmd, b).split("\n"), (cmd, a, b)
                time.sleep(0.05)
            # q closes, on both.
            for s in (r, o):
                s.sendall(b"q\n")
                s.settimeout(5)
                assert s.recv(16) == b""
    finally:
        os.kill(ref.pid, signal.SIGTERM)
        ref.wait(timeout=10)


def test_a_gpredict_style_client_follows_a_pass(mount):
    """gpredict's rotator controller: `P %.2f %.2f`, one recv(128) for the answer, `p` polled every 0.7 s."""
    with connect(mount.fronts["rotctld"]) as s:
        s.settimeout(5)
        assert s.send(b"P 150.00 30.00\n") and s.recv(128) == b"RPRT 0\n"
        wait_at(mount, 150.0, 30.0)
        # A pass (on the service's clock, ten times real time: 0.5°/s of azimuth, 0.2°/s of elevation).
        lags = []
        for k in range(12):
            az, el = 150.0 + 3.5 * k, 30.0 + 1.4 * k
            s.send(f"P {az:.2f} {el:.2f}\n".encode())
            assert s.recv(128) == b"RPRT 0\n"
            time.sleep(0.7)
            s.send(b"p\n")
            reply = s.recv(128)
            lines = reply.decode().split("\n")
            assert len(lines) == 3 and lines[2] == "", reply  # both values, whole, in the one recv()
            got_az, got_el = float(lines[0]), float(lines[1])
            lags.append(math.hypot(got_az - az, got_el - el))
        assert max(lags) < 0.1, lags  # 0.7 s of real time is 7 s of the mount's: each point reached


def test_unreachable_directions_are_refused_with_an_event_and_nothing_moves(mount):
    port = mount.fronts["rotctld"]
    with connect(port) as s:
        assert exchange(s, "P 200 40") == "RPRT 0\n"
        wait_at(mount, 200.0, 40.0)
        before = mount.get("/api/v1/status")["axes"]
        cases = {"P 100 5": "elevation",                 # below the elevation limit
                 "P 135 15": "stroke",                   # a length outside its stroke (MOUNT.check_strokes)
                 "P 150 11": "triangle"}                 # an axis angle outside its triangle
        for cmd, why in cases.items():
            assert exchange(s, cmd) == "RPRT -1\n", cmd
            ev = mount.events("rejection")[-1]
            assert ev["text"].startswith("point from rotctld") and why in ev["text"], (cmd, ev)
        assert exchange(s, "+P 100 5") == "set_pos: 100 5\nRPRT -1\n"
        after = mount.get("/api/v1/status")["axes"]
        assert [a["demand_mm"] for a in after] == [a["demand_mm"] for a in before]
        # Not enabled: refused by the state (RIG_ERJCTED), not by the values.
        mount.command("disable")
        mount.wait(lambda st: st["summary_state"] == "DISABLED", what="DISABLED")
        assert exchange(s, "P 100 40") == "RPRT -9\n"
        assert exchange(s, "S") == "RPRT 0\n"  # nothing moves: nothing to stop
    # The library agrees that the stroke case is outside the strokes.
    p = MOUNT.inverse(math.radians(135), math.radians(15))
    with pytest.raises(Exception):
        MOUNT.check_strokes(p.x, p.y)


@pytest.fixture
def realtime_mount(tmp_path):
    """On the real clock (100 Hz, a 10 ms period): what "never misses a period" means for the hardware."""
    d = FrontDaemon(tmp_path, scale=1, extra=("--preset", "rpa", "--rotctld", "127.0.0.1:0"))
    try:
        yield d
    finally:
        d.stop()


def test_malformed_input_and_bad_clients_leave_the_service_and_its_loop_running(realtime_mount):
    mount = realtime_mount
    port = mount.fronts["rotctld"]
    loop0 = mount.loop()
    with connect(port) as s:
        for bad, want in [("P", "RPRT -1\n"), ("P 1", "RPRT -1\n"), ("P nan 40", "RPRT -1\n"),
                          ("P inf 40", "RPRT -1\n"), ("P 10abc 40", "RPRT -1\n"), ("M SIDEWAYS 5", "RPRT -1\n"),
                          ("M 2 500", "RPRT -1\n"), ("Z", "RPRT -4\n"), ("\\no_such_command", "RPRT -4\n"),
                          ("\\dump_caps", "RPRT -11\n"), ("x" * 300, "RPRT -1\n")]:
            assert exchange(s, bad) == want, bad
        # Binary garbage, then a valid command on the same connection.
        s.sendall(bytes(range(256)).replace(b"\n", b"") + b"\n")
        time.sleep(0.2)
        s.settimeout(0.5)
        try:
            s.recv(4096)
        except socket.timeout:
            pass
        assert exchange(s, "p").count("\n") == 2
        # A line of 100 kB with no end: refused once, dropped, the connection goes on.
        s.sendall(b"y" * 100_000)
        time.sleep(0.2)
        s.sendall(b"\n")
        s.settimeout(2)
        got = b""
        while not got.endswith(b"\n"):
            got += s.recv(4096)
        assert got == b"RPRT -1\n"
        assert exchange(s, "p").count("\n") == 2
    # A partial line, then the client goes away.
    with connect(port) as s:
        s.sendall(b"P 100")
    # A client that sends and never reads: dropped once its replies fill the socket (5 s send timeout).
    hog = connect(port)
    hog.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    try:
        hog.settimeout(0.5)
        sent = 0
        try:
            while sent < 4_000_000:
                sent += hog.send(b"p\n" * 4096)
        except (socket.timeout, OSError):
            pass
        # Meanwhile other clients are served.
        with connect(port) as s:
            assert exchange(s, "p").count("\n") == 2
    finally:
        hog.close()
    # Too many clients at once: at most 16 are served, the others closed at once.
    many = [connect(port) for _ in range(20)]
    served = closed = 0
    try:
        time.sleep(0.3)
        for c in many:
            c.settimeout(3)
            try:
                c.sendall(b"p\n")
                reply = c.recv(64)
            except (ConnectionResetError, BrokenPipeError):
                reply = b""
            if reply:
                served += 1
            else:
                closed += 1
    finally:
        for c in many:
            c.close()
    assert served <= 16 and closed >= 4, (served, closed)
    time.sleep(0.3)
    with connect(port) as s:
        assert exchange(s, "p").count("\n") == 2
    loop1 = mount.loop()
    assert mount.proc.poll() is None
    assert loop1["periods"] > loop0["periods"]
    # The loop kept its period: at most one overrun while the fronts were battered (a stall of the virtual
    # machine can cause one; the fronts run on their own threads and never touch the loop).
    assert loop1["overruns"] - loop0["overruns"] <= 1, (loop0, loop1)
