"""Hostile HTTP clients against a real dishmotiond (issue 21): idle connections, slowloris, clients that never
read, a body that never arrives. The status and STOP stay reachable (docs/service.md, "Security": at most 64
connections, a newcomer takes the place of the one that has waited longest for its next request, every step
under a deadline). Every socket is closed at the end, and the service stopped by its pid.
"""
import contextlib
import socket
import threading
import time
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
