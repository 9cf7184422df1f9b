"""The protocol fronts over loopback (issue 11's performance figures): two real dishmotiond in real time, the
loop at 100 Hz, one serving the RPA XY mount with rotctld, one the Medicina positioner with the MSCU over
Modbus TCP. Measures, as the client sees them: rotctld `p` (a reading) and `P` (a command, recorded durably
before its answer) latency; Modbus reads of the status block (60 registers, DISCOS's 10-ms poll) and a set
position's write-and-poll handshake (DISCOS's write_command); and the loop's overruns meanwhile. The baseline
in the same run: a TCP echo round trip over loopback. Usage: bench_protocols.py DISHMOTIOND [--count N]."""

import argparse
import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

from pymodbus.client import ModbusTcpClient


def start(daemon, state, *extra):
    p = subprocess.Popen([daemon, "--listen", "127.0.0.1:0", "--state-dir", state, *extra], stdout=subprocess.PIPE,
                         stderr=subprocess.DEVNULL, text=True)
    url = "http://" + p.stdout.readline().split()[-1]
    port = None
    while port is None:
        m = re.match(r"\s+(rotctld|modbus) .*on 127\.0\.0\.1:(\d+)", p.stdout.readline())
        if m:
            port = int(m.group(2))
    return p, url, port


def post(url, token, command):
    req = urllib.request.Request(url + "/api/v1/commands", data=json.dumps({"command": command}).encode(),
                                 method="POST", headers={"Authorization": "Bearer " + token})
    return json.load(urllib.request.urlopen(req, timeout=10))


def loop(url):
    return json.load(urllib.request.urlopen(url + "/api/v1/loop", timeout=10))


def pct(xs):
    xs = sorted(xs)
    return {"p50_us": xs[len(xs) // 2] * 1e6, "p99_us": xs[int(len(xs) * 0.99)] * 1e6, "max_us": xs[-1] * 1e6,
            "n": len(xs)}


def echo_baseline(n):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()

    def serve():
        c, _ = srv.accept()
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        while True:
            d = c.recv(128)
            if not d:
                break
            c.sendall(d)
    threading.Thread(target=serve, daemon=True).start()
    s = socket.create_connection(srv.getsockname())
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    t = []
    for _ in range(n):
        t0 = time.perf_counter()
        s.sendall(b"p\n")
        s.recv(128)
        t.append(time.perf_counter() - t0)
    s.close()
    return pct(t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("daemon")
    ap.add_argument("--count", type=int, default=3000)
    a = ap.parse_args()
    out = {"echo_baseline": echo_baseline(a.count)}
    with tempfile.TemporaryDirectory() as tmp:
        rpa, rurl, rport = start(a.daemon, os.path.join(tmp, "rpa"), "--preset", "rpa", "--rotctld", "127.0.0.1:0")
        med, murl, mport = start(a.daemon, os.path.join(tmp, "med"), "--modbus", "127.0.0.1:0")
        try:
            token = open(os.path.join(tmp, "rpa", "token")).read().strip()
            post(rurl, token, "enable")
            time.sleep(0.5)
            l0 = loop(rurl), loop(murl)
            s = socket.create_connection(("127.0.0.1", rport))
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            get, put = [], []
            for k in range(a.count):
                t0 = time.perf_counter()
                s.sendall(b"p\n")
                r = s.recv(128)
                get.append(time.perf_counter() - t0)
                assert r.count(b"\n") == 2, r
                if k % 10 == 0:  # a command every tenth request (gpredict: one P per poll at most)
                    t0 = time.perf_counter()
                    s.sendall(f"P {180 + (k % 200) / 10:.2f} 45.00\n".encode())
                    r = s.recv(128)
                    put.append(time.perf_counter() - t0)
                    assert r == b"RPRT 0\n", r
                if k % 400 == 399:
                    time.sleep(1.0)  # below the front's 500 lines a second a client (440 lines sent)
            s.close()
            out["rotctld_get_pos"] = pct(get)
            out["rotctld_set_pos"] = pct(put)

            c = ModbusTcpClient("127.0.0.1", port=mport)
            c.connect()
            reads, writes = [], []
            for k in range(a.count):
                t0 = time.perf_counter()
                r = c.read_holding_registers(704, 60, slave=1)
                reads.append(time.perf_counter() - t0)
                assert not r.isError()
                if k % 10 == 0:
                    # write_command: read the answer's ID, write the command with ID + 1, poll for the echo.
                    t0 = time.perf_counter()
                    ans = c.read_holding_registers(576, 12, slave=1)
                    last = struct.unpack("<QQII", struct.pack("<12H", *ans.registers))[1]
                    b = struct.pack("<QQII5d4BI5d", 0, last + 1, 1, 2, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0)
                    c.write_registers(512, list(struct.unpack("<56H", b)), slave=1)
                    while True:
                        ans = c.read_holding_registers(576, 12, slave=1)
                        if struct.unpack("<QQII", struct.pack("<12H", *ans.registers))[1] == last + 1:
                            break
                    writes.append(time.perf_counter() - t0)
            c.close()
            out["modbus_read_status"] = pct(reads)
            out["modbus_handshake"] = pct(writes)  # the unit not reset: the ID echoed, nothing moved
            l1 = loop(rurl), loop(murl)
            out["loop_overruns"] = {"rpa": l1[0]["overruns"] - l0[0]["overruns"],
                                    "medicina": l1[1]["overruns"] - l0[1]["overruns"],
                                    "periods": l1[0]["periods"] - l0[0]["periods"]}
            out["loop_late_p99_us"] = {"rpa": l1[0]["late_p99_us"], "medicina": l1[1]["late_p99_us"]}
        finally:
            for p in (rpa, med):
                os.kill(p.pid, signal.SIGTERM)
                p.wait(timeout=30)
    for k, v in out.items():
        print(f"{k:24s} {json.dumps(v)}")
    for k in ("rotctld_get_pos", "modbus_read_status"):
        print(f"{k:24s} p99 / echo p99 = {out[k]['p99_us'] / out['echo_baseline']['p99_us']:.1f}")


if __name__ == "__main__":
    sys.exit(main())
