"""The Medicina MSCU over Modbus TCP (docs/protocols.md), driven by an independent client that does what DISCOS's
MedicinaMinorServo component does (MedMinorServoModbus::write_command / read_status, MedMinorServoControl::reset):
pymodbus (Debian's python3-pymodbus), with the structs packed here from the spec (service.md §6), not from the
C++ code. Also mbpoll reading the status registers once, and malformed requests."""

import math
import socket
import struct
import subprocess
import threading
import time

import pytest
from pymodbus.client import ModbusTcpClient

import dishmotion as dm
from helpers import FrontDaemon, connect

POS = dm.operations.medicina_positioner()

# DISCOS's structs (MedMinorServoProtocol.hpp), x86-64 natural alignment, little-endian; register k = bytes 2k, 2k+1.
SETPOS = struct.Struct("<QQII5d4BI5d")          # time, ID, mode, conf, 5 positions, escs enable ack speed_enable,
assert SETPOS.size == 112                       # dummy, 5 speeds
ANSWER = struct.Struct("<QQII")                 # time, ID, returned, error
assert ANSWER.size == 24
STATUS = struct.Struct("<QQ4BIII4BI" + "IId" * 5)  # time, ID, system/warning/pfr/sr, status, mode, conf,
assert STATUS.size == 120                       # escs enable ack speed_enable, dummy, 5 × (enable, state, pos)
SETPOS_REG, ANSWER_REG, STATUS_REG = 1024 // 2, 1152 // 2, 1408 // 2  # DISCOS's byte addresses, halved
EPOCH_1601 = 11644473600.0                      # s from 1601-01-01 to 1970-01-01
SYSTEM_BLOCK, INTERLOCK, PRIMARY, SECONDARY, TO_PRIMARY, TO_SECONDARY = 5, 2, 10, 11, 12, 13
SUCCESS = (PRIMARY, SECONDARY, TO_PRIMARY, TO_SECONDARY)


def to_registers(b):
    return list(struct.unpack(f"<{len(b) // 2}H", b))


def from_registers(regs):
    return struct.pack(f"<{len(regs)}H", *regs)


class Discos:
    """The client side of MedMinorServoModbus and MedMinorServoControl, as DISCOS runs them."""

    def __init__(self, port):
        self.c = ModbusTcpClient("127.0.0.1", port=port, timeout=5)
        assert self.c.connect()
        self.command = dict(mode=1, pos=[0.0] * 5, escs=1, enable=1, ack=0)

    def read(self, address, count):
        r = self.c.read_holding_registers(address, count, slave=1)
        assert not r.isError(), r
        return from_registers(r.registers)

    def status(self):
        v = STATUS.unpack(self.read(STATUS_REG, 60))
        axes = [dict(enable=v[14 + 3 * k], state=v[15 + 3 * k], pos=v[16 + 3 * k]) for k in range(5)]
        return dict(time=v[0] * 1e-7 - EPOCH_1601, id=v[1], system_status=v[2], warning=v[3], mode=v[7],
                    conf=v[8], escs=v[9], enable=v[10], ack=v[11], axes=axes)

    def answer(self):
        t, i, returned, error = ANSWER.unpack(self.read(ANSWER_REG, 12))
        return dict(id=i, returned=returned, error=error)

    def write_command(self, time_s=None, **change):
        """write_command(): read the answer's ID, write the command with ID + 1 and conf 2, poll for the echo."""
        self.command.update(change)
        c = self.command
        last = self.answer()["id"]
        t = time.time() if time_s is None else time_s
        b = SETPOS.pack(int(round((t + EPOCH_1601) * 1e7)), last + 1, c["mode"], 2, *c["pos"], c["escs"],
                        c["enable"], c["ack"], 0, 0, 0, 0, 0, 0, 0)
        assert not self.c.write_registers(SETPOS_REG, to_registers(b), slave=1).isError()
        deadline = time.time() + 2.0  # PROTOCOLTIMEOUT
        while time.time() < deadline:
            a = self.answer()
            if a["id"] == last + 1:
                return a
            time.sleep(0.005)
        raise AssertionError("error reading back command ID")

    def wait(self, pred, timeout=5.0, what=""):
        deadline = time.time() + timeout
        while time.time() < deadline:
            s = self.status()
            if pred(s):
                return s
            time.sleep(0.01)  # DISCOS polls every 10 ms
        raise AssertionError(f"timeout waiting for {what}: {s}")

    def reset(self):
        """MedMinorServoControl::reset(): enable 0 → SYSTEM_BLOCK; enable 1 → INTERLOCK; acknowledge 1 → not
        INTERLOCK; acknowledge 0 → a success code; 5 s each."""
        self.write_command(escs=1, enable=0, ack=0)
        self.wait(lambda s: s["system_status"] == SYSTEM_BLOCK, what="SYSTEM_BLOCK")
        self.write_command(enable=1)
        self.wait(lambda s: s["system_status"] == INTERLOCK, what="INTERLOCK")
        self.write_command(ack=1)
        self.wait(lambda s: s["system_status"] != INTERLOCK, what="ack reply")
        self.write_command(ack=0)
        return self.wait(lambda s: s["system_status"] in SUCCESS, what="success code")


@pytest.fixture
def mscu(tmp_path):
    d = FrontDaemon(tmp_path, scale=10, extra=("--modbus", "127.0.0.1:0"))
    try:
        yield d
    finally:
        d.stop()


def secondary(pos):
    return [pos[a] for a in ("AX", "AY", "AZ1", "AZ2", "AZ3")]


def test_discos_resets_positions_follows_a_program_track_and_transfers_to_the_primary_focus(mscu):
    client = Discos(mscu.fronts["modbus"])
    # Before the reset: blocked, the positions (secondary: the mirror's five) shown, the time the service's.
    s = client.status()
    assert s["system_status"] == SYSTEM_BLOCK and s["mode"] == 1
    api = mscu.get("/api/v1/status")
    assert abs(s["time"] - time.time()) < 600  # the simulated clock starts now, runs 10× faster
    assert [a["pos"] for a in s["axes"]] == pytest.approx([a["actual_mm"] for a in api["axes"][:5]], abs=1e-9)

    s = client.reset()
    assert s["system_status"] == SECONDARY and s["escs"] == 1 and s["enable"] == 1 and s["ack"] == 0
    assert mscu.get("/api/v1/status")["summary_state"] == "ENABLED"
    # Each axis's enable is its drive's reading, taken at the start of a period: the period that enabled the
    # unit read the drives before it enabled them, so the axes may show it one period later (seen under load).
    s = client.wait(lambda s: all(a["enable"] == 1 for a in s["axes"]), timeout=1.0, what="every axis enabled")
    assert all(a["enable"] == 1 for a in s["axes"])

    # A set position in the secondary focus (DISCOS's kinematics gives the actuators' lengths in mm).
    target = [10.0, 20.0, -5.0, -4.0, -3.0]
    a = client.write_command(mode=1, pos=target)
    assert a["returned"] == 1 and a["error"] == 0
    s = client.wait(lambda s: all(abs(x["pos"] - t) < 0.01 for x, t in zip(s["axes"], target)) and
                    all(x["state"] == 0 for x in s["axes"]), timeout=10, what="at the set position")
    assert s["system_status"] == SECONDARY and s["conf"] == 2

    # Outside a stroke: error set, nothing moves, an event; never clamped.
    a = client.write_command(pos=[200.0, 20.0, -5.0, -4.0, -3.0])
    assert a["error"] == 1
    ev = mscu.events("rejection")[-1]
    assert "AX" in ev["text"] and "200.000" in ev["text"] and "stroke" in ev["text"]
    time.sleep(0.05)
    assert [x["pos"] for x in client.status()["axes"]] == pytest.approx(target, abs=0.01)

    # A 60-s program track of time-tagged positions streamed every 0.2 s (of the service's clock, which the
    # status gives), each 1 s ahead: Z up and down by 2 mm, X across by 3 mm.
    def traj(t):
        w = 2 * math.pi / 30.0
        return [10.0 + 3.0 * math.sin(w * t), 20.0, -5.0 + 2 * math.sin(w * t), -4.0 + 2 * math.sin(w * t),
                -3.0 + 2 * math.sin(w * t)]
    t0 = client.status()["time"] + 1.0
    errors, k = [], 0
    while k * 0.2 <= 60.0:
        now = client.status()["time"]
        # Points up to 3 s ahead of the service's clock (0.3 s here at 10×: room for a loaded machine).
        while k * 0.2 <= 60.0 and t0 + k * 0.2 <= now + 3.0:
            a = client.write_command(time_s=t0 + k * 0.2, pos=traj(k * 0.2))
            assert a["error"] == 0, (k, a)
            k += 1
        s = client.status()
        if s["time"] > t0 + 2.0:
            errors.append(max(abs(x["pos"] - p) for x, p in zip(s["axes"], traj(s["time"] - t0))))
        time.sleep(0.01)
    assert len(errors) > 100
    assert max(errors) < 0.05, max(errors)  # following the track: within 50 µm (0.3 mm/s at most)
    assert not [e for e in mscu.events("warning") if "underrun" in e["text"]], "the stream fell behind"
    assert mscu.get("/api/v1/status")["motion_state"] == "TRACKING"

    # The transfer to the primary focus: a set position in mode 0 (YP, ZP: the receiver XXP at 45°). DISCOS
    # sends no elevation to the MSCU, and the service needs none for positions given.
    assert mscu.get("/api/v1/status")["elevation_deg"] is None
    xxp = POS.positions_for("XXP", math.radians(45.0))
    yp, zp = xxp["YP"] * 1e3, xxp["ZP"] * 1e3
    time.sleep(0.3)
    a = client.write_command(mode=0, pos=[yp, zp, 0.0, 0.0, 0.0])
    assert a["error"] == 0, a
    s = client.wait(lambda s: s["system_status"] == TO_PRIMARY, what="TRANSFER_TO_PRIMARY")
    assert s["mode"] == 0
    seen = set()
    s = client.wait(lambda s: seen.add(s["system_status"]) or (
        s["system_status"] == PRIMARY and abs(s["axes"][0]["pos"] - yp) < 0.01 and abs(s["axes"][1]["pos"] - zp) < 0.01),
        timeout=60, what="PRIMARY at XXP")
    assert seen <= {TO_PRIMARY, PRIMARY}, seen
    assert s["mode"] == 0 and s["axes"][2]["enable"] == 0  # the primary focus has two axes
    api = mscu.get("/api/v1/status")
    assert api["axes"][5]["actual_mm"] == pytest.approx(s["axes"][0]["pos"], abs=1e-4)
    # The focus change went in its safe order: in every recorded sample, ZP below the retracted height only
    # with AY past its clearance (the interlock of spec §4, from the record).
    db = mscu.db()
    rows = db.execute("SELECT time, axis, actual FROM telemetry WHERE axis IN ('AY', 'ZP') ORDER BY time").fetchall()
    by_time = {}
    for t, axis, x in rows:
        by_time.setdefault(t, {})[axis] = x
    assert len(by_time) > 50
    for t, v in by_time.items():
        if "ZP" in v and "AY" in v and v["ZP"] < -0.005:
            assert v["AY"] >= 0.070 - 1e-4, (t, v)

    # And back to the secondary focus: TRANSFER_TO_SECONDARY, then SECONDARY on the positions given.
    back = [5.0, 10.0, 1.0, 1.0, 1.0]
    a = client.write_command(mode=1, pos=back)
    assert a["error"] == 0, a
    s = client.wait(lambda s: s["system_status"] == TO_SECONDARY, what="TRANSFER_TO_SECONDARY")
    assert s["mode"] == 1
    s = client.wait(lambda s: s["system_status"] == SECONDARY and
                    all(abs(x["pos"] - t) < 0.01 for x, t in zip(s["axes"], back)), timeout=60, what="SECONDARY")
    assert mscu.get("/api/v1/status")["motion_state"] == "READY"


def test_discos_after_a_focus_change_cut_short_by_disable(mscu):
    """Issue 20: a focus change interrupted by disable left TRANSFER_TO_PRIMARY with nothing moving, and after
    DISCOS's reset every set position was refused by that state (error 2). Now the motion state says where
    the axes are left, and DISCOS's reset and set position are taken."""
    client = Discos(mscu.fronts["modbus"])
    client.reset()
    client.wait(lambda s: all(a["enable"] == 1 for a in s["axes"]), timeout=1.0, what="every axis enabled")
    xxp = POS.positions_for("XXP", math.radians(45.0))
    a = client.write_command(mode=0, pos=[xxp["YP"] * 1e3, xxp["ZP"] * 1e3, 0.0, 0.0, 0.0])
    assert a["error"] == 0, a
    client.wait(lambda s: s["system_status"] == TO_PRIMARY, what="TRANSFER_TO_PRIMARY")
    time.sleep(0.3)  # partway: 3 s of the 10x clock
    mscu.command("disable")
    st = mscu.wait(lambda s: s["summary_state"] == "DISABLED", what="DISABLED", timeout_s=10)
    assert st["motion_state"] == "UNCONFIGURED", st
    # DISCOS's reset; its last write (acknowledge 0) carries the set position it wants, in the secondary focus.
    back = [5.0, 10.0, 1.0, 1.0, 1.0]
    client.command.update(mode=1, pos=back)
    client.reset()
    a = client.answer()
    assert a["returned"] == 1 and a["error"] == 0, a  # before: 2, refused by a transfer that was not running
    client.wait(lambda s: s["system_status"] == SECONDARY and
                all(abs(x["pos"] - t) < 0.01 for x, t in zip(s["axes"], back)), timeout=60,
                what="SECONDARY at the set position")
    again = [6.0, 11.0, 0.0, 0.0, 0.0]
    a = client.write_command(mode=1, pos=again)
    assert a["error"] == 0, a
    client.wait(lambda s: all(abs(x["pos"] - t) < 0.01 for x, t in zip(s["axes"], again)), timeout=30,
                what="the next set position")


def test_mbpoll_reads_the_status_registers(mscu):
    port = mscu.fronts["modbus"]
    r = subprocess.run(["mbpoll", "-m", "tcp", "-p", str(port), "-a", "1", "-t", "4:hex", "-0", "-r", "704",
                        "-c", "60", "-1", "127.0.0.1"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stdout + r.stderr
    values = {}
    for line in r.stdout.splitlines():
        line = line.strip()
        if line.startswith("[") and "]:" in line:
            reg, val = line.split("]:")
            values[int(reg.strip("[ "))] = int(val.strip(), 16)
    assert sorted(values) == list(range(704, 764))
    status = STATUS.unpack(b"".join(struct.pack("<H", values[k]) for k in range(704, 764)))
    assert status[2] == SYSTEM_BLOCK
    assert abs(status[0] * 1e-7 - EPOCH_1601 - time.time()) < 600


def test_malformed_requests_are_refused_and_the_service_goes_on(mscu):
    port = mscu.fronts["modbus"]
    c = ModbusTcpClient("127.0.0.1", port=port, timeout=3)
    assert c.connect()
    # Outside the map, a partial command block, the status block (the unit's), unknown functions.
    assert c.read_holding_registers(0, 10, slave=1).isError()
    assert c.read_holding_registers(760, 20, slave=1).isError()
    assert c.write_registers(SETPOS_REG, [0] * 10, slave=1).isError()
    assert c.write_registers(STATUS_REG, [0] * 60, slave=1).isError()
    assert c.read_coils(0, 8, slave=1).isError()
    assert not c.read_holding_registers(STATUS_REG, 60, slave=1).isError()
    c.close()
    loop0 = mscu.loop()
    # Garbage at the port, a partial frame then silence, a frame that claims more than it carries.
    for junk in (b"\xff" * 300, bytes(range(256)), b"\x00\x01\x00\x00\x00\x06\x01",
                 b"\x00\x01\x00\x00\x00\xff\x01\x10\x02\x00\x00\x38\x70" + b"\x00" * 20):
        with connect(port) as s:
            s.sendall(junk)
            s.settimeout(3)
            try:
                while s.recv(4096):
                    pass
            except (socket.timeout, ConnectionResetError):
                pass
    # A client that connects and never reads, sending requests.
    hog = connect(port)
    frame = b"\x00\x01\x00\x00\x00\x06\x01\x03\x02\xc0\x00\x3c"  # read 60 registers at 704
    hog.settimeout(0.5)
    try:
        for _ in range(2000):
            hog.send(frame)
    except (socket.timeout, OSError):
        pass
    c = ModbusTcpClient("127.0.0.1", port=port, timeout=5)
    assert c.connect()
    assert not c.read_holding_registers(STATUS_REG, 60, slave=1).isError()
    c.close()
    hog.close()
    assert mscu.proc.poll() is None
    loop1 = mscu.loop()
    assert loop1["periods"] > loop0["periods"]


def test_a_dribbling_client_holds_no_other_and_every_reply_keeps_its_frame(mscu):
    """Issue 21: a byte every 0.45 s held every other client (libmodbus's byte timeout is between bytes, not
    per frame), and an unknown function with trailing bytes threw off later replies on its connection."""
    port = mscu.fronts["modbus"]
    frame = b"\x00\x01\x00\x00\x00\x06\x01\x03\x02\xc0\x00\x3c"  # read 60 registers at 704
    slow = connect(port)
    stop = threading.Event()

    def dribble():
        for b in frame * 3:
            if stop.wait(0.45):
                return
            try:
                slow.send(bytes([b]))
            except OSError:
                return

    dribbler = threading.Thread(target=dribble, daemon=True)
    dribbler.start()
    try:
        c = ModbusTcpClient("127.0.0.1", port=port, timeout=3)
        assert c.connect()
        took = []
        end = time.time() + 2.5
        while time.time() < end:
            t = time.perf_counter()
            assert not c.read_holding_registers(STATUS_REG, 60, slave=1).isError()
            took.append(time.perf_counter() - t)
            time.sleep(0.01)
        c.close()
        assert max(took) < 0.1, sorted(took)[-5:]  # was up to 19 s
        # The dribbler is dropped: its frame not whole within 0.5 s of its first byte.
        slow.settimeout(3)
        try:
            assert slow.recv(4096) == b""
        except ConnectionResetError:
            pass
    finally:
        stop.set()
        dribbler.join(timeout=5)
        slow.close()
    # An unknown function with trailing bytes, then a read, on one connection: each answered in its frame.
    with connect(port) as s:
        s.settimeout(3)
        s.sendall(b"\x00\x07\x00\x00\x00\x05\x01\x55\xaa\xbb\xcc" + frame)
        got = b""
        while len(got) < 9 + 129:
            part = s.recv(4096)
            assert part, got
            got += part
    assert got[:9] == b"\x00\x07\x00\x00\x00\x03\x01\xd5\x01", got[:9]  # illegal function, its id
    assert got[9:18] == b"\x00\x01\x00\x00\x00\x7b\x01\x03\x78", got[9:18]  # 120 bytes of registers
    assert len(got) == 9 + 129
