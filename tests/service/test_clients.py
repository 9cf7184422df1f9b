"""Hostile HTTP clients against a real dishmotiond (issue 21): idle connections, slowloris, clients that never
read, a body that never arrives, full-range telemetry reads. The status and STOP stay reachable (docs/service.md, "Security": at most 64
connections, a newcomer takes the place of the one that has waited longest for its next request, every step
under a deadline). Every socket is closed at the end, and the service stopped by its pid.
"""
import contextlib
import json
import os
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
import urllib.request

from test_dishmotiond import Daemon, ready


def address(d):
    host, port = d.url[len("http://"):].rsplit(":", 1)
    return host, int(port)


def timed_get(d, path):
    t = time.perf_counter()
    with urllib.request.urlopen(d.url + path, timeout=5) as r:
        assert r.status == 200
        r.read()
    return time.perf_counter() - t


def timed_stop(d):
    t = time.perf_counter()
    code, a = d.request("POST", "/api/v1/commands", {"command": "stop"})
    assert code == 200 and a["answer"] == "accepted", (code, a)
    return time.perf_counter() - t


def p99(values):
    v = sorted(values)
    return v[min(len(v) - 1, int(round(0.99 * (len(v) - 1))))]


def test_idle_slow_and_never_reading_clients_leave_the_status_and_stop_reachable(tmp_path):
    d = Daemon(tmp_path, scale=20)
    held = []
    done = threading.Event()
    try:
        ready(d)
        host, port = address(d)
        # 200 idle connections.
        for _ in range(200):
            held.append(socket.create_connection((host, port), timeout=5))
        # 20 slowloris: a request's headers one byte every 0.5 s.
        slow = [socket.create_connection((host, port), timeout=5) for _ in range(20)]
        held += slow

        def dribble():
            text = b"GET /api/v1/status HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + b"a" * 200
            for k in range(len(text)):
                if done.is_set():
                    return
                for s in slow:
                    with contextlib.suppress(OSError):
                        s.send(text[k:k + 1])
                time.sleep(0.5)

        dribbler = threading.Thread(target=dribble, daemon=True)
        dribbler.start()
        # 10 clients that send requests and never read their answers.
        for _ in range(10):
            s = socket.create_connection((host, port), timeout=5)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            with contextlib.suppress(OSError):
                s.sendall(b"GET /api/v1/axes HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n" * 2000)
            held.append(s)
        # Meanwhile an operator: status reads and stops, each on a new connection.
        reads = [timed_get(d, "/api/v1/status") for _ in range(100)]
        stops = [timed_stop(d) for _ in range(100)]
        assert p99(reads) <= 0.1, sorted(reads)[-5:]
        assert p99(stops) <= 0.1, sorted(stops)[-5:]
        # The dribblers and the non-readers are dropped by their deadlines (10 s): their sockets see the end.
        time.sleep(11)
        ended = 0
        for s in slow:
            s.settimeout(0.5)
            try:
                ended += s.recv(65536) == b""
            except (ConnectionResetError, BrokenPipeError):
                ended += 1
            except socket.timeout:
                pass
        assert ended == len(slow), f"{ended} of {len(slow)} dribbling clients dropped"
        assert d.get("/api/v1/status")["summary_state"] == "ENABLED"
    finally:
        done.set()
        for s in held:
            s.close()
        d.stop()


def test_a_body_that_never_arrives_is_dropped_and_a_chunked_one_too_large_is_413(tmp_path):
    d = Daemon(tmp_path, scale=20)
    try:
        host, port = address(d)
        # A stated length, never sent: the connection is closed at the request's deadline (10 s).
        s = socket.create_connection((host, port), timeout=15)
        s.sendall(b"POST /api/v1/commands HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 1000\r\n\r\n{")
        t = time.perf_counter()
        first = s.recv(65536)
        waited = time.perf_counter() - t
        s.close()
        assert first == b"", first[:200]  # closed: the deadline shuts the socket, nothing more is said
        assert 8 <= waited <= 13, waited
        # A chunked body beyond 1 MiB: 413, as for a stated length.
        s = socket.create_connection((host, port), timeout=15)
        s.sendall(b"POST /api/v1/commands HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\n")
        chunk = b"x" * 65536
        with contextlib.suppress(OSError):
            for _ in range(20):
                s.sendall(b"%x\r\n" % len(chunk) + chunk + b"\r\n")
        answer = s.recv(65536)
        s.close()
        assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
        assert d.get("/api/v1/status")["summary_state"] == "STANDBY"
    finally:
        d.stop()


def vm_hwm_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    raise AssertionError("no VmHWM")


def test_four_full_range_telemetry_readers_delay_no_command_and_lose_no_sample(tmp_path):
    # A record of 300 000 rows: a short run's rows copied back in time by SQL.
    d = Daemon(tmp_path, scale=20)
    try:
        ready(d)
        time.sleep(0.5)
    finally:
        d.stop()
    db = d.db()
    t0, t1, n0 = db.execute("SELECT MIN(time), MAX(time), COUNT(*) FROM telemetry").fetchone()
    cols = [r[1] for r in db.execute("PRAGMA table_info(telemetry)")]
    rest = ", ".join(cols[1:])
    k = 0
    while db.execute("SELECT COUNT(*) FROM telemetry").fetchone()[0] < 300000:
        k += 1
        db.execute(f"INSERT INTO telemetry SELECT time - ? AS time, {rest} FROM telemetry WHERE time >= ?",
                   (k * (t1 - t0 + 0.1), t0))
    db.commit()
    total = db.execute("SELECT COUNT(*) FROM telemetry").fetchone()[0]
    db.close()
    os.sync()  # the copy on the disk now: its writeback would otherwise stall the commands' fsyncs below
    d = Daemon(tmp_path, scale=20)
    # Each reader a process of its own, at nice 19: the clients of a real service are on other machines;
    # here they must not share one interpreter's lock with the client that measures the commands, nor take
    # this 2-core machine's CPU from the service that serves them (decoding a page takes them longer than
    # the service takes to make it).
    script = """
import json, sys, time, urllib.parse, urllib.request
url, total, until = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
passes = 0
while time.time() < until or passes == 0:
    page, rows = None, 0
    while page is None or page["next"] is not None:
        after = "" if page is None else "&after=" + urllib.parse.quote(page["next"])
        with urllib.request.urlopen(url + after, timeout=30) as r:
            page = json.loads(r.read())
        assert len(page["rows"]) <= 2000, len(page["rows"])
        rows += len(page["rows"])
    assert rows >= total, (rows, total)
    passes += 1
print(passes)
"""
    readers = []
    try:
        ready(d)
        hwm0 = vm_hwm_mb(d.proc.pid)
        started = d.get("/api/v1/status")["time"]
        until = time.time() + 15
        readers = [subprocess.Popen([sys.executable, "-c", script, d.url + "/api/v1/telemetry?from=0&to=4102444800",
                                     str(total), str(until)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    preexec_fn=lambda: os.nice(19))
                   for _ in range(4)]
        time.sleep(1)
        latencies = []
        while time.time() < until:
            t = time.perf_counter()
            code, a = d.request("POST", "/api/v1/commands",
                                {"command": "set_elevation", "args": {"elevation_deg": 44 + len(latencies) % 3}})
            latencies.append(time.perf_counter() - t)
            assert code == 200 and a["answer"] == "accepted", a
            time.sleep(0.02)
        for r in readers:
            out, err = r.communicate(timeout=120)
            assert r.returncode == 0, err
            assert int(out) >= 1  # every reader read the whole record at least once
        assert len(latencies) >= 100
        assert p99(latencies) <= 0.05, sorted(latencies)[-5:]
        # The readers' memory is their pages' (2 000 rows at most), not the record's.
        assert vm_hwm_mb(d.proc.pid) - hwm0 < 150, (hwm0, vm_hwm_mb(d.proc.pid))
        # No sample lost: no record queue overflow, and the samples since the readers started every
        # telemetry period (0.1 s of the service's clock).
        assert "record_queue_full" not in d.get("/api/v1/status")["warnings"]
        events = d.get("/api/v1/events?last=1000")
        assert not [e for e in events if "record_queue_full" in e["text"]], events
        time.sleep(0.3)
        times = [r[0] for r in d.db().execute("SELECT DISTINCT time FROM telemetry WHERE time > ? ORDER BY time",
                                              (started,))]
        assert len(times) > 50
        gaps = [b - a for a, b in zip(times, times[1:])]
        assert max(gaps) < 0.15, max(gaps)
    finally:
        for r in readers:
            if r.poll() is None:
                r.kill()
                r.wait()
        d.stop()
