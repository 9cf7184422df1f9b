"""DishmotionDS under load (issue 13's performance figures): three real dishmotiond in real time (telemetry at
10 Hz), each scanning so that its axes never rest, one DishmotionDS (property file) with a positioner device for
each, driven from PyTango. Measures, as a Tango client sees them:

- a command's round trip through Tango (client -> device -> service, recorded durably -> answer), SetElevation,
  against the same command straight to the service over HTTP (the baseline) and a Tango call that does not leave
  the device (State);
- event latency: a change event on ActualPositions, dated with its sample's time on the service's clock, received
  by the client, against the service's own WebSocket stream read directly (the baseline), over the same seconds
  with the three devices streaming.

The services run on the real clock (--time-scale 1), so their clock is this machine's.
Usage: bench_tango.py DISHMOTIOND DISHMOTIONDS [--count N] [--seconds S]."""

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

import tango

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "service"))
from wsclient import WebSocket  # noqa: E402
from ports import free_port  # noqa: E402  (omniORB is given its endpoint: it cannot report one it picked)


def pct(xs):
    xs = sorted(xs)
    return {"p50_ms": round(xs[len(xs) // 2] * 1e3, 3), "p99_ms": round(xs[int(len(xs) * 0.99)] * 1e3, 3),
            "max_ms": round(xs[-1] * 1e3, 3), "n": len(xs)}


def post(url, token, command, args=None):
    req = urllib.request.Request(url + "/api/v1/commands", method="POST",
                                 data=json.dumps({"command": command, "args": args or {}}).encode(),
                                 headers={"Authorization": "Bearer " + token, "Content-Type": "application/json"})
    return json.load(urllib.request.urlopen(req, timeout=10))


def status(url):
    return json.load(urllib.request.urlopen(url + "/api/v1/status", timeout=10))


def wait(pred, timeout_s=60):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if pred():
            return
        time.sleep(0.1)
    raise RuntimeError("timed out")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("daemon")
    ap.add_argument("ds")
    ap.add_argument("--count", type=int, default=500)
    ap.add_argument("--seconds", type=float, default=20)
    a = ap.parse_args()
    procs = []
    with tempfile.TemporaryDirectory() as tmp:
        try:
            services = []
            for i in range(3):
                state = os.path.join(tmp, f"a{i}")
                p = subprocess.Popen([a.daemon, "--listen", "127.0.0.1:0", "--state-dir", state],
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
                procs.append(p)
                url = "http://" + p.stdout.readline().split()[-1]
                services.append((url, open(os.path.join(state, "token")).read().strip(), state))
            names = [f"dm/positioner/{i + 1}" for i in range(3)]
            props = os.path.join(tmp, "props")
            with open(props, "w") as f:
                f.write(f"DishmotionDS/bench/DEVICE/DishmotionPositioner: {', '.join(names)}\n")
                for n, (url, _, state) in zip(names, services):
                    f.write(f"{n}->ServiceURL: {url}\n{n}->TokenFile: {os.path.join(state, 'token')}\n")
            port = free_port()
            log = open(os.path.join(tmp, "ds.log"), "w+")
            ds = subprocess.Popen([a.ds, "bench", f"-file={props}", "-ORBendPoint", f"giop:tcp:127.0.0.1:{port}"],
                                  stdout=log, stderr=subprocess.STDOUT)
            procs.append(ds)
            deadline = time.time() + 20
            while "Ready to accept request" not in open(log.name).read():
                if time.time() > deadline or ds.poll() is not None:
                    raise RuntimeError("DishmotionDS did not start: " + open(log.name).read())
                time.sleep(0.05)
            devices = [tango.DeviceProxy(f"tango://127.0.0.1:{port}/{n}#dbase=no") for n in names]

            # Every antenna set up, then scanning for the whole run (axes moving: an event at every sample).
            for url, token, _ in services:
                post(url, token, "set_elevation", {"elevation_deg": 45.0})
                post(url, token, "enable")
            for url, token, _ in services:
                wait(lambda: status(url)["summary_state"] == "ENABLED")
                post(url, token, "set_elevation", {"elevation_deg": 45.0})
                assert post(url, token, "setup", {"receiver": "KQW"})["answer"] == "accepted"
            for url, token, _ in services:
                wait(lambda: status(url)["motion_state"] == "READY")
                a_ = post(url, token, "scan", {"axis": "z", "range_mm": 40.0, "duration_s": 600.0})
                assert a_["answer"] == "accepted", a_

            # Event latency, the three devices and the three direct streams over the same seconds, in windows of
            # 7 s: without a Tango database, Debian 12's Tango 9.3.4 publishes the server's heartbeat under a name
            # its clients do not subscribe to (docs/tango.md, "Known limits"), so a subscription older than 10 s
            # gets API_EventTimeout (and PyTango 9.3.6 may crash re-subscribing). With a database it does not.
            tango_lat, ws_lat, stop = [], [], threading.Event()
            recording = threading.Event()

            def on_event(e):
                if not e.err and recording.is_set():
                    tango_lat.append(time.time() - e.attr_value.time.totime())

            def read_stream(url):
                host, p = url[len("http://"):].split(":")
                ws = WebSocket(host, int(p), "/api/v1/stream")
                while not stop.is_set():
                    m = json.loads(ws.read())
                    if m["type"] == "sample" and recording.is_set():
                        ws_lat.append(time.time() - m["time"])
                ws.close()

            readers = [threading.Thread(target=read_stream, args=(url,), daemon=True) for url, _, _ in services]
            for r in readers:
                r.start()
            # Commands meanwhile: through Tango, straight to the service, and Tango's own State.
            via_tango, direct, state = [], [], []
            windows = max(1, round(a.seconds / 6))
            elapsed = 0.0
            for w in range(windows):
                ids = [d.subscribe_event("ActualPositions", tango.EventType.CHANGE_EVENT, on_event) for d in devices]
                time.sleep(0.5)
                recording.set()
                began = time.time()
                for k in range(w * a.count // windows, (w + 1) * a.count // windows):
                    d = devices[k % 3]
                    url, token, _ = services[k % 3]
                    t0 = time.perf_counter()
                    ans = json.loads(d.SetElevation(45.0))
                    via_tango.append(time.perf_counter() - t0)
                    assert ans["answer"] == "accepted", ans
                    t0 = time.perf_counter()
                    assert post(url, token, "set_elevation", {"elevation_deg": 45.0})["answer"] == "accepted"
                    direct.append(time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    d.state()
                    state.append(time.perf_counter() - t0)
                rest = 6.0 - (time.time() - began)
                if rest > 0:
                    time.sleep(rest)
                recording.clear()
                elapsed += time.time() - began
                for d, i in zip(devices, ids):
                    d.unsubscribe_event(i)
            stop.set()
            out = {
                "command_via_tango": pct(via_tango),
                "command_direct_http": pct(direct),
                "tango_state_read": pct(state),
                "event_latency_tango": pct(tango_lat),
                "sample_latency_websocket": pct(ws_lat),
                "events_per_s": round(len(tango_lat) / elapsed, 1),  # three devices at 10 Hz: 30
            }
        finally:
            for p in reversed(procs):
                if p.poll() is None:
                    os.kill(p.pid, signal.SIGTERM)
                    p.wait(timeout=30)
    for k, v in out.items():
        print(f"{k:26s} {json.dumps(v)}")
    print(f"{'command p99 ratio':26s} via Tango / direct HTTP = "
          f"{out['command_via_tango']['p99_ms'] / out['command_direct_http']['p99_ms']:.2f}")
    print(f"{'event p99 ratio':26s} Tango event / WebSocket sample = "
          f"{out['event_latency_tango']['p99_ms'] / out['sample_latency_websocket']['p99_ms']:.2f}")


if __name__ == "__main__":
    sys.exit(main())
