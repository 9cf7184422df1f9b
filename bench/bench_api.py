"""The service over loopback (issue 10's performance figures): a real dishmotiond in real time with the seven
simulated Medicina axes, four WebSocket clients reading the stream (samples at 10 Hz and every event), and a
command every 10 ms over HTTP (keep-alive, with the token): command accept latency p50/p99/max as the client
sees it, the loop's jitter and compute (GET /api/v1/loop), and the daemon's resident memory at the start and
the end. Usage: bench_api.py DISHMOTIOND [--seconds S] [--loop-rate-hz R]."""

import argparse
import http.client
import json
import multiprocessing
import os
import signal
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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("daemon")
    ap.add_argument("--seconds", type=float, default=30)
    ap.add_argument("--loop-rate-hz", type=float, default=100)
    a = ap.parse_args()
    state = tempfile.mkdtemp(prefix="dm-bench-api-")
    proc = subprocess.Popen([a.daemon, "--listen", "127.0.0.1:0", "--state-dir", state,
                             "--loop-rate-hz", str(a.loop_rate_hz)], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        host, port = line.split()[-1].split(":")
        port = int(port)
        token = open(os.path.join(state, "token")).read().strip()
        conn = http.client.HTTPConnection(host, port, timeout=10)

        def post(cmd):
            t = time.perf_counter()
            conn.request("POST", "/api/v1/commands", json.dumps(cmd),
                         {"Authorization": "Bearer " + token, "Content-Type": "application/json"})
            r = conn.getresponse()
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
        stop = multiprocessing.Event()
        readers = [multiprocessing.Process(target=reader, args=(host, port, stop, counts[k]), daemon=True)
                   for k in range(4)]
        for r in readers:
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
        for r in readers:
            r.join(timeout=5)
        counts = [c.value for c in counts]
        lat.sort()
        q = lambda p: lat[int(p * (len(lat) - 1))] * 1e3  # noqa: E731
        print(f"API over loopback, loop {a.loop_rate_hz:.0f} Hz, {a.seconds:.0f} s, 4 WebSocket clients "
              f"({min(counts)}-{max(counts)} messages each), {len(lat)} commands every 10 ms:")
        print(f"  accept latency p50 {q(0.5):.3f} ms, p99 {q(0.99):.3f} ms, max {q(1.0):.3f} ms")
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
    finally:
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


if __name__ == "__main__":
    main()
