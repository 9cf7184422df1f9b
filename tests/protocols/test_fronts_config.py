"""The protocol fronts' configuration and security (docs/protocols.md, spec service.md §7): off unless enabled,
loopback unless --allow-remote, the allow-list of client addresses, the configuration file's keys and errors."""

import os
import socket
import subprocess
import threading
import time

from helpers import FrontDaemon, connect

DAEMON = os.environ["DISHMOTIOND"]


def client_from(source, port):
    """A loopback connection from another loopback source address (the whole of 127/8 is this machine)."""
    s = socket.socket()
    s.bind((source, 0))
    s.settimeout(3)
    s.connect(("127.0.0.1", port))
    return s


def answered(s, line=b"p\n"):
    try:
        s.sendall(line)
        return s.recv(128)
    except (ConnectionResetError, BrokenPipeError):
        return b""


def startup_block(d, quiet_s=1.5):
    """The lines the daemon prints after its first (the API, the page, the positioner) and whatever follows
    them within `quiet_s` (the fronts, one line each), read on a thread so that silence ends the wait."""
    lines = [d.proc.stdout.readline() for _ in range(3)]
    assert lines[2].startswith("  positioner "), lines
    rest = []

    def more():
        for line in iter(d.proc.stdout.readline, ""):
            rest.append(line)

    threading.Thread(target=more, daemon=True).start()  # ends at EOF, when the daemon is stopped
    time.sleep(quiet_s)
    return lines + list(rest)


def test_the_fronts_are_off_unless_enabled(tmp_path):
    d = FrontDaemon(tmp_path / "off", extra=())
    try:
        lines = "".join(startup_block(d))
        assert "rotctld" not in lines and "modbus" not in lines, lines
    finally:
        d.stop()
    # The same reading sees a front when there is one (so that the check above can fail).
    d = FrontDaemon(tmp_path / "on", extra=("--modbus", "127.0.0.1:0"), fronts=0)
    try:
        lines = "".join(startup_block(d))
        assert "modbus (Medicina MSCU) on 127.0.0.1:" in lines, lines
    finally:
        d.stop()


def test_the_allow_list_admits_only_its_addresses_from_the_configuration_file(tmp_path):
    cfg = tmp_path / "service.toml"
    cfg.write_text('preset = "rpa"\nrotctld = "127.0.0.1:0"\nallowed_clients = ["127.0.0.2"]\n')
    d = FrontDaemon(tmp_path, extra=("--config", str(cfg)), fronts=1)
    try:
        port = d.fronts["rotctld"]
        with connect(port) as s:  # from 127.0.0.1: not in the list
            assert answered(s) == b""
        with client_from("127.0.0.2", port) as s:
            assert answered(s).count(b"\n") == 2
    finally:
        d.stop()
    assert "127.0.0.1" in d.proc.stderr.read()  # the refused client is named


def test_the_modbus_allow_list_from_the_command_line(tmp_path):
    d = FrontDaemon(tmp_path, extra=("--modbus", "127.0.0.1:0", "--allow-client", "127.0.0.3"))
    try:
        port = d.fronts["modbus"]
        frame = b"\x00\x01\x00\x00\x00\x06\x01\x03\x02\xc0\x00\x3c"  # read 60 registers at 704
        with connect(port) as s:  # from 127.0.0.1: not in the list, closed without an answer
            assert answered(s, frame) == b""
        with client_from("127.0.0.3", port) as s:
            s.sendall(frame)
            reply = b""
            while len(reply) < 9 + 120:
                chunk = s.recv(512)
                assert chunk
                reply += chunk
            assert reply[7] == 3 and reply[8] == 120
    finally:
        d.stop()


def run(tmp_path, *args):
    return subprocess.run([DAEMON, "--state-dir", str(tmp_path / "st"), "--listen", "127.0.0.1:0", *args],
                          capture_output=True, text=True, timeout=30)


def test_bad_front_settings_are_refused_at_start_with_the_value(tmp_path):
    r = run(tmp_path, "--rotctld", "127.0.0.1:0")  # the Medicina positioner is no az/el mount
    assert r.returncode == 2 and "not an XY mount" in r.stderr
    r = run(tmp_path, "--preset", "rpa", "--modbus", "127.0.0.1:0")
    assert r.returncode == 2 and "Medicina positioner" in r.stderr
    r = run(tmp_path, "--preset", "rpa", "--rotctld", "0.0.0.0:4533")
    assert r.returncode == 2 and "not a loopback address" in r.stderr
    r = run(tmp_path, "--preset", "rpa", "--rotctld", "127.0.0.1:99999")
    assert r.returncode == 2 and "[0, 65535]" in r.stderr
    r = run(tmp_path, "--preset", "rpa", "--rotctld", "127.0.0.1:0", "--allow-client", "not-an-address")
    assert r.returncode == 2 and "not-an-address" in r.stderr
    cfg = tmp_path / "bad.toml"
    cfg.write_text('preset = "rpa"\n\nallowed_clients = ["127.0.0.1", "localhost"]\n')
    r = run(tmp_path, "--config", str(cfg))
    assert r.returncode == 2 and f"{cfg}:3:" in r.stderr and "localhost" in r.stderr
