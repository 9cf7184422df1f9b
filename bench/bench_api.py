"""The service over loopback (issue 10's performance figures): a real dishmotiond in real time with the seven
simulated Medicina axes, four WebSocket clients reading the stream (samples at 10 Hz and every event), and a
command every 10 ms over HTTP (keep-alive, with the token): command accept latency p50/p99/max as the client
sees it, the loop's jitter and compute (GET /api/v1/loop), and the daemon's resident memory at the start and
the end. With --hostile, the same run measured twice on the same record (issue 21): without other clients,
then with 200 idle connections and four clients reading the whole record (300 000 telemetry rows) page by
page, again and again, and the ratios of the two. Usage: bench_api.py DISHMOTIOND [--seconds S]
[--loop-rate-hz R] [--hostile]."""

import argparse
import http.client
import json
import multiprocessing
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "service"))
from wsclient import WebSocket  # noqa: E402


def rss_mib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return -1


def reader(host, port, stop, count):
    ws = WebSocket(host, port, "/api/v1/stream")
    while not stop.is_set():
        ws.read()
        with count.get_lock():
            count.value += 1
    ws.close()


def telemetry_reader(host, port, stop):
    """The whole record, page by page, again and again (at nice 19: a remote client's load on the service,
    not a local one's on this 2-core machine)."""
    import urllib.parse
    import urllib.request
    os.nice(19)
    url = f"http://{host}:{port}/api/v1/telemetry?from=0&to=4102444800"
    while not stop.is_set():
        page = None
        while not stop.is_set() and (page is None or page["next"] is not None):
            after = "" if page is None else "&after=" + urllib.parse.quote(page["next"])
            with urllib.request.urlopen(url + after, timeout=60) as r:
                page = json.loads(r.read())


def fill_record(state, rows):
    """The record's telemetry copied back in time until it holds `rows` rows (the service stopped)."""
    db = sqlite3.connect(os.path.join(state, "record.sqlite"))
    t0, t1 = db.execute("SELECT MIN(time), MAX(time) FROM telemetry").fetchone()
    rest = ", ".join(r[1] for r in db.execute("PRAGMA table_info(telemetry)"))
    rest = rest[rest.index(",") + 2:]
    k = 0
    while db.execute("SELECT COUNT(*) FROM telemetry").fetchone()[0] < rows:
        k += 1
        db.execute(f"INSERT INTO telemetry SELECT time - ? AS time, {rest} FROM telemetry WHERE time >= ?",
                   (k * (t1 - t0 + 0.1), t0))
    db.commit()
    db.close()
    os.sync()


def fsync_baseline(path, stop, out):
    """What one durable write costs on this disk at the commands' pace, beside the service: 256 bytes written
    and fsynced every 10 ms (sparse fsyncs cost several times back-to-back ones on this machine)."""
    lat = []
    with open(path, "wb") as f:
        while not stop.is_set():
            t = time.perf_counter()
            f.write(b"x" * 256)
            f.flush()
            os.fsync(f.fileno())
            lat.append(time.perf_counter() - t)
            time.sleep(0.01)
    out.put(sorted(lat))


def run(a, state, hostile):
    proc = subprocess.Popen([a.daemon, "--listen", "127.0.0.1:0", "--state-dir", state,
                             "--loop-rate-hz", str(a.loop_rate_hz)], stdout=subprocess.PIPE, text=True)
    held, extra = [], []
    stop = multiprocessing.Event()
    try:
        line = proc.stdout.readline()
        host, port = line.split()[-1].split(":")
        port = int(port)
        token = open(os.path.join(state, "token")).read().strip()
        conn = http.client.HTTPConnection(host, port, timeout=10)
        reconnects = 0

        def post(cmd):
            # A kept-alive connection may have been taken for a newcomer while it waited (docs/service.md,
            # "Security": only one waiting for its next request, nothing of one read): sent again on a new
            # connection, as browsers do, and counted.
            nonlocal conn, reconnects
            t = time.perf_counter()
            for attempt in (0, 1):
                try:
                    conn.request("POST", "/api/v1/commands", json.dumps(cmd),
                                 {"Authorization": "Bearer " + token, "Content-Type": "application/json"})
                    r = conn.getresponse()
                    break
                except (BrokenPipeError, ConnectionResetError, http.client.RemoteDisconnected):
                    if attempt:
                        raise
                    reconnects += 1
                    conn.close()
                    conn = http.client.HTTPConnection(host, port, timeout=10)
            body = json.loads(r.read())
            return time.perf_counter() - t, body

        post({"command": "set_elevation", "args": {"elevation_deg": 45}})
        post({"command": "enable"})
        time.sleep(0.2)
        post({"command": "setup", "args": {"receiver": "KQW"}})
        post({"command": "elevation_tracking", "args": {"on": True}})
        # The four stream readers in processes of their own, so that the commands' client does not share a
        # Python interpreter lock with them (the latency measured is the service's, not the GIL's).
        counts = [multiprocessing.Value("l", 0) for _ in range(4)]
        readers = [multiprocessing.Process(target=reader, args=(host, port, stop, counts[k]), daemon=True)
                   for k in range(4)]
        if hostile:
            held = [socket.create_connection((host, port), timeout=5) for _ in range(200)]
            extra = [multiprocessing.Process(target=telemetry_reader, args=(host, port, stop), daemon=True)
                     for _ in range(4)]
        for r in readers + extra:
            r.start()
        base_q = multiprocessing.Queue()
        base = multiprocessing.Process(target=fsync_baseline,
                                       args=(os.path.join(state, "fsync-baseline"), stop, base_q), daemon=True)
        base.start()
        rss0 = rss_mib(proc.pid)
        lat = []
        end = time.time() + a.seconds
        k = 0
        rss_1min = None
        while time.time() < end:
            if rss_1min is None and time.time() > end - a.seconds + 60:
                rss_1min = rss_mib(proc.pid)
            t0 = time.perf_counter()
            el = 45 + 10 * ((k % 2000) / 2000)
            dt, body = post({"command": "set_elevation", "args": {"elevation_deg": el}} if k % 10
                            else {"command": "set_offset", "args": {"kind": "user", "AX_mm": 0.01 * (k % 7)}})
            assert body["answer"] == "accepted", body
            lat.append(dt)
            k += 1
            time.sleep(max(0.0, 0.01 - (time.perf_counter() - t0)))
        conn.request("GET", "/api/v1/loop")
        loop = json.loads(conn.getresponse().read())
        rss1 = rss_mib(proc.pid)
        stop.set()
        fs = base_q.get(timeout=10)
        base.join(timeout=5)
        for r in readers + extra:
            r.join(timeout=60)
        counts = [c.value for c in counts]
        lat.sort()
        q = lambda p: lat[int(p * (len(lat) - 1))] * 1e3  # noqa: E731
        what = ", 200 idle connections and 4 full-record telemetry readers" if hostile else ""
        print(f"API over loopback, loop {a.loop_rate_hz:.0f} Hz, {a.seconds:.0f} s, 4 WebSocket clients "
              f"({min(counts)}-{max(counts)} messages each){what}, {len(lat)} commands every 10 ms:")
        print(f"  accept latency p50 {q(0.5):.3f} ms, p99 {q(0.99):.3f} ms, max {q(1.0):.3f} ms "
              f"({reconnects} times the kept-alive connection was taken for a newcomer and made again)")
        print(f"  loop: {loop['periods']} periods, {loop['overruns']} overruns; lateness p50 {loop['late_p50_us']:.1f} µs, "
              f"p99 {loop['late_p99_us']:.1f} µs, max {loop['late_max_us']:.1f} µs; compute p50 "
              f"{loop['compute_p50_us']:.2f} µs, p99 {loop['compute_p99_us']:.2f} µs, max {loop['compute_max_us']:.1f} µs")
        print(f"  in the service (the call to the durable answer, lock waits included): p50 "
              f"{loop['command_p50_ms']:.3f} ms, p99 {loop['command_p99_ms']:.3f} ms, max {loop['command_max_ms']:.3f} ms")
        print(f"  resident memory of dishmotiond: {rss0:.1f} MiB at the start, "
              f"{rss_1min if rss_1min is not None else float('nan'):.1f} MiB after a minute, {rss1:.1f} MiB at the end")
        # The baseline, measured during the run (the record commits each command with synchronous=FULL before
        # answering: the accept latency cannot be below one durable write).
        print(f"  baseline during the run: write + fsync of 256 bytes every 10 ms in the state directory p50 "
              f"{fs[len(fs) // 2] * 1e3:.3f} ms, p99 {fs[int(0.99 * (len(fs) - 1))] * 1e3:.3f} ms "
              f"(accept p99 / baseline p99 = {q(0.99) / (fs[int(0.99 * (len(fs) - 1))] * 1e3):.1f})")
        return {"p50": q(0.5), "p99": q(0.99), "late_p99": loop["late_p99_us"]}
    finally:
        stop.set()
        for s in held:
            s.close()
        for r in extra:
            if r.is_alive():
                r.terminate()
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("daemon")
    ap.add_argument("--seconds", type=float, default=30)
    ap.add_argument("--loop-rate-hz", type=float, default=100)
    ap.add_argument("--hostile", action="store_true")
    a = ap.parse_args()
    state = tempfile.mkdtemp(prefix="dm-bench-api-")
    base = run(a, state, False)
    if a.hostile:
        fill_record(state, 300000)
        hostile = run(a, state, True)
        print(f"  hostile / quiet: accept p50 x{hostile['p50'] / base['p50']:.2f}, p99 x{hostile['p99'] / base['p99']:.2f}, "
              f"loop lateness p99 x{hostile['late_p99'] / base['late_p99']:.2f}")


if __name__ == "__main__":
    main()
