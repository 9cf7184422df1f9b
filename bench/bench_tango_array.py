#!/usr/bin/python3
"""Arrays on a real Tango system (issue 24's figures): scripts/tango-array.py brings up N antennas (a private
MariaDB, DataBaseds, the Starter, access control, N dishmotiond on simulated drives in real time, the loop at
100 Hz, and one DishmotionDS with a device per antenna and the array), then, as one PyTango client found
through TANGO_HOST:

- SetupAll through dishmotion/array/1: the time from the call to every antenna's answer (Tango::Group,
  asynchronous, each answer durable in its service's record), p50/p99 over the rounds; each round from rest
  (the first from UNCONFIGURED, then READY on KQW), a fresh SetElevation to every positioner before it (not
  timed); against one positioner's Setup in the same run (the baseline);
- with every antenna scanning (its axes never at rest), a change-event subscriber on every positioner's
  ActualPositions for S seconds: the events it receives per second, and their latency from the sample's time
  on the service's clock (the real clock here) to the callback;
- over the same seconds, the CPU (user + system, /proc/PID/stat) and resident memory (VmRSS) of each process:
  per dishmotiond, and DishmotionDS, DataBaseds and MariaDB whole.

Usage: bench_tango_array.py [--antennas 4,8,16] [--rounds 40] [--seconds 20]; DISHMOTION_BUILD names the build
tree (default build/release). Prints one JSON object per N."""

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

import tango

ROOT = Path(__file__).resolve().parent.parent
TICK = os.sysconf("SC_CLK_TCK")


def pct(xs, scale=1e3):
    xs = sorted(xs)
    return {"p50": round(xs[len(xs) // 2] * scale, 3), "p99": round(xs[min(len(xs) - 1, int(len(xs) * 0.99))] * scale, 3),
            "max": round(xs[-1] * scale, 3), "n": len(xs)}


def cpu_s(pid):
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / TICK  # utime, stime (proc(5), fields 14 and 15)


def rss_mib(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def get(url, path):
    with urllib.request.urlopen(url + path, timeout=10) as r:
        return json.loads(r.read().decode())


def wait(pred, timeout_s, what):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            if pred():
                return
        except tango.DevFailed:
            pass
        time.sleep(0.05)
    raise RuntimeError(f"timed out: {what}")


def run(n, rounds, seconds, tmp):
    state = Path(tmp) / f"array-{n}"
    env = dict(os.environ, DISHMOTION_BUILD=os.environ.get("DISHMOTION_BUILD", str(ROOT / "build" / "release")))
    tool = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "tango-array.py"), "up", "--antennas", str(n),
                             "--state-dir", str(state)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    try:
        first = tool.stdout.readline()
        if not first.startswith("TANGO_HOST="):
            raise RuntimeError(f"the array did not come up: {first}{tool.stderr.read()}")
        for _ in range(n + 1):
            tool.stdout.readline()
        info = json.loads((state / "array.json").read_text())
        # Names through this array's database, given in full: one process measures several arrays, and a
        # client's default database (TANGO_HOST) is fixed at its first use.
        db = f"tango://{info['tango_host']}/"
        array = tango.DeviceProxy(db + "dishmotion/array/1")
        devices = [tango.DeviceProxy(db + p["device"]) for p in info["positioners"]]
        for d in devices:
            wait(lambda d=d: d.state() != tango.DevState.UNKNOWN, 30, f"{d.name()} linked")
        for d in devices:
            d.SetElevation(45.0)
        array.EnableAll()
        wait(lambda: all(d.state() != tango.DevState.STANDBY for d in devices), 30, "enabled")
        urls = [p["url"] for p in info["positioners"]]
        times = []
        for _ in range(rounds):
            for d in devices:
                d.SetElevation(45.0)
            t = time.perf_counter()
            answers = array.SetupAll("KQW")
            times.append(time.perf_counter() - t)
            # A setup is refused while one is STARTING (DISCOS's rule): the next round once each has completed,
            # as its service's record says.
            ids = [json.loads(a.split(": ", 1)[1])["id"] for a in answers]
            wait(lambda: all(get(u, f"/api/v1/commands/{i}").get("completion") for u, i in zip(urls, ids)), 180,
                 "every setup completed")
        # Baseline in the same run: one positioner's Setup, the same command to one antenna.
        one = []
        for _ in range(rounds):
            devices[0].SetElevation(45.0)
            t = time.perf_counter()
            answer = devices[0].Setup("KQW")
            one.append(time.perf_counter() - t)
            i = json.loads(answer)["id"]
            wait(lambda: get(urls[0], f"/api/v1/commands/{i}").get("completion"), 180, "the setup completed")
        wait(lambda: all(d.MotionState == "READY" for d in devices), 180, "all READY")
        for d in devices:
            d.Scan(json.dumps({"axis": "z", "range_mm": 40.0, "duration_s": 600.0}))
        wait(lambda: all(d.MotionState == "SCANNING" for d in devices), 30, "all scanning")

        lock, latencies, count = threading.Lock(), [], [0]

        def on_event(e):
            if not e.err:
                lag = time.time() - e.attr_value.time.totime()
                with lock:
                    latencies.append(lag)
                    count[0] += 1

        ids = [d.subscribe_event("ActualPositions", tango.EventType.CHANGE_EVENT, on_event) for d in devices]
        time.sleep(1.0)  # the subscriptions' first values
        with lock:
            latencies.clear()
            count[0] = 0
        pids = dict(info["pids"])
        pids.pop("DishmotionDS", None)
        ds = tango.Database(*info["tango_host"].split(":")).get_device_info("dserver/DishmotionDS/array").pid
        pids["DishmotionDS"] = ds
        cpu0, t0 = {k: cpu_s(p) for k, p in pids.items()}, time.monotonic()
        time.sleep(seconds)
        cpu1, t1 = {k: cpu_s(p) for k, p in pids.items()}, time.monotonic()
        rss = {k: rss_mib(p) for k, p in pids.items()}
        with lock:
            received, lags = count[0], list(latencies)
        for d, i in zip(devices, ids):
            d.unsubscribe_event(i)
        share = {k: (cpu1[k] - cpu0[k]) / (t1 - t0) * 100 for k in pids}
        services = [k for k in pids if k.startswith("dishmotiond")]
        return {
            "antennas": n,
            "setup_all_ms": pct(times),
            "setup_one_ms": pct(one),
            "events_per_s": round(received / (t1 - t0), 1),
            "events_per_s_per_antenna": round(received / (t1 - t0) / n, 2),
            "event_latency_ms": pct(lags) if lags else None,
            "cpu_percent_of_a_core": {
                "per_dishmotiond_mean": round(sum(share[k] for k in services) / n, 2),
                "DishmotionDS": round(share["DishmotionDS"], 2),
                "DishmotionDS_per_antenna": round(share["DishmotionDS"] / n, 2),
                "DataBaseds": round(share["DataBaseds"], 2), "MariaDB": round(share["MariaDB"], 2)},
            "rss_mib": {"per_dishmotiond_mean": round(sum(rss[k] for k in services) / n, 1),
                        "DishmotionDS": round(rss["DishmotionDS"], 1), "DataBaseds": round(rss["DataBaseds"], 1),
                        "MariaDB": round(rss["MariaDB"], 1)},
        }
    finally:
        if tool.poll() is None:
            os.kill(tool.pid, signal.SIGTERM)  # the tool stops everything it started, by pid
            try:
                tool.wait(timeout=120)
            except subprocess.TimeoutExpired:
                os.kill(tool.pid, signal.SIGKILL)
                tool.wait()


def main():
    ap = argparse.ArgumentParser(description="dishmotion arrays on a real Tango system")
    ap.add_argument("--antennas", default="4,8,16")
    ap.add_argument("--rounds", type=int, default=40)
    ap.add_argument("--seconds", type=float, default=20)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="dm-array-") as tmp:
        for n in (int(x) for x in a.antennas.split(",")):
            print(json.dumps(run(n, a.rounds, a.seconds, tmp)), flush=True)


if __name__ == "__main__":
    main()
