"""The record failing under a running dishmotiond (issue 21): a full disk, a damaged or unwritable record.

A full disk is a small tmpfs mounted for the test (root only: CI runs as root; skipped elsewhere), filled by a
file; every mount is undone at the end, also when a test fails. docs/service.md, "Record", states the rules
checked here: a command the record cannot hold is refused with code store (HTTP 503) and never carried out;
the status warns `store`; the service's own stop brings the axes to rest whatever the disk does; a record that
is damaged or cannot be written is refused at start (exit 2).
"""
import contextlib
import errno
import os
import random
import signal
import subprocess
import time

import pytest

from test_dishmotiond import DAEMON, Daemon, axes_mm, ready

ROOT = os.geteuid() == 0


@contextlib.contextmanager
def tmpfs(path, size="8m"):
    path.mkdir(exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size},mode=0700", "tmpfs", str(path)],
                       capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True, timeout=30)


def fill(disk):
    """Fills `disk` to its last byte with one file; its path."""
    filler = disk / "filler"
    with open(filler, "wb", buffering=0) as f:
        block = b"\0" * 65536
        while True:
            try:
                f.write(block)
            except OSError as e:
                assert e.errno == errno.ENOSPC, e
                break
        for n in (4096, 512, 1):
            while True:
                try:
                    f.write(b"\0" * n)
                except OSError:
                    break
    return filler


def demands(s):
    return {a["name"]: a["demand_mm"] for a in s["axes"]}


def start_refused(state):
    """dishmotiond on `state`, expected to refuse to start: its exit code and stderr."""
    r = subprocess.run([DAEMON, "--listen", "127.0.0.1:0", "--state-dir", str(state)], capture_output=True,
                       text=True, timeout=60)
    return r.returncode, r.stderr


@pytest.mark.skipif(not ROOT, reason="mounting a small tmpfs needs root (CI runs as root)")
def test_a_full_disk_refuses_commands_with_503_and_carries_out_none(tmp_path):
    with tmpfs(tmp_path / "disk") as disk:
        d = Daemon(disk, scale=20)
        try:
            ready(d)
            s = d.get("/api/v1/status")
            home, held = axes_mm(s)["AZ1"], demands(s)["AZ1"]
            filler = fill(disk)
            # Until the log must grow (SQLite reuses its pages after a checkpoint), moves may still be taken;
            # each one then is recorded and carried out. Then every one is refused, 503 code store.
            accepted, refused = [], []
            target = home
            for k in range(400):
                target = home + (0.5 if k % 2 else -0.5) * (1 + k % 7)
                code, a = d.request("POST", "/api/v1/commands", {"command": "move", "args": {"AZ1_mm": target}})
                if code == 200 and a["answer"] == "accepted":
                    accepted.append((a["id"], target))
                    continue
                assert code == 503 and a["code"] == "store" and a["refused_by"] == "state", (code, a)
                assert "record cannot be written" in a["reason"], a
                refused.append(target)
                if len(refused) == 5:
                    break
                time.sleep(0.01)
            assert len(refused) == 5, f"the full disk refused nothing in {len(accepted)} moves"
            # None of the refused ones runs: the demand is the last accepted target's (or where it was).
            time.sleep(0.5)
            s = d.wait(lambda s: not s["moving"], what="at rest")
            want = accepted[-1][1] if accepted else held
            assert abs(demands(s)["AZ1"] - want) < 1e-6, (demands(s)["AZ1"], want, refused)
            assert "store" in s["warnings"], s["warnings"]
            detail = next(w for w in s["warning_details"] if w["name"] == "store")
            assert "cannot be written" in detail["text"]
            assert d.proc.poll() is None  # running: no store error aborts it (the audit's SIGABRT)
            # Space again: the next move is taken, recorded and carried out; the warning ends with an event.
            os.remove(filler)
            target = home + 3.0
            code, a = d.request("POST", "/api/v1/commands", {"command": "move", "args": {"AZ1_mm": target}})
            assert code == 200 and a["answer"] == "accepted", a
            s = d.wait(lambda s: "store" not in s["warnings"] and not s["moving"] and
                       abs(demands(s)["AZ1"] - target) < 1e-6, what="the move, the warning gone")
            time.sleep(0.3)  # the recorder's next batch
            texts = [e["text"] for e in d.get("/api/v1/events?last=500")]
            assert any("the record is written again" in t for t in texts), texts[-10:]
            # The record holds exactly the commands that were taken, and none of the refused.
            rows = d.db().execute("SELECT id, args FROM commands WHERE command = 'move'").fetchall()
            assert [r[0] for r in rows] == [i for i, _ in accepted] + [a["id"]], (rows, accepted)
        finally:
            d.stop()


@pytest.mark.skipif(not ROOT, reason="mounting a small tmpfs needs root (CI runs as root)")
def test_sigterm_on_a_full_disk_brings_the_axes_to_rest(tmp_path):
    with tmpfs(tmp_path / "disk") as disk:
        d = Daemon(disk, scale=10)  # slow enough that the poll sees the move under way
        try:
            ready(d)
            d.command("move", AZ1_mm=axes_mm(d.get("/api/v1/status"))["AZ1"] + 30.0)
            d.wait(lambda s: s["moving"], what="moving")
            fill(disk)
            os.kill(d.proc.pid, signal.SIGTERM)
            out, err = d.proc.communicate(timeout=60)
            assert d.proc.returncode == 0, (d.proc.returncode, out, err)
            assert "every axis at rest; exit" in out, out
        finally:
            d.stop()


def test_a_damaged_record_is_refused_at_start(tmp_path):
    # Garbage behind a valid header: the pages of a real record overwritten.
    d = Daemon(tmp_path, scale=20)
    ready(d)
    d.stop()
    record = tmp_path / "state" / "record.sqlite"
    db = d.db()  # the log into the file, and no log left
    db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    db.execute("PRAGMA journal_mode=DELETE")
    db.close()
    size = record.stat().st_size
    assert size > 3 * 4096
    rng = random.Random(21)
    with open(record, "r+b") as f:
        f.seek(2 * 4096)
        f.write(bytes(rng.randrange(256) for _ in range(size - 2 * 4096)))
    code, err = start_refused(tmp_path / "state")
    assert code == 2, err
    assert "record.sqlite" in err and ("damaged" in err or "malformed" in err), err
    # Not a database at all.
    record.write_bytes(b"not a record\n" * 1000)
    code, err = start_refused(tmp_path / "state")
    assert code == 2 and "record.sqlite" in err, err


@pytest.mark.skipif(not ROOT, reason="remounting a tmpfs read-only needs root (CI runs as root)")
def test_a_record_that_cannot_be_written_is_refused_at_start(tmp_path):
    with tmpfs(tmp_path / "disk") as disk:
        d = Daemon(disk, scale=20)
        d.stop()
        r = subprocess.run(["mount", "-o", "remount,ro", str(disk)], capture_output=True, text=True, timeout=30)
        assert r.returncode == 0, r.stderr
        code, err = start_refused(disk / "state")
        assert code == 2 and str(disk / "state") in err, err  # the lock or the record, named with its file
        subprocess.run(["mount", "-o", "remount,rw", str(disk)], capture_output=True, timeout=30)
        # Full: the start's write check fails (the lock's pid, or the record's header).
        fill(disk)
        code, err = start_refused(disk / "state")
        assert code == 2 and str(disk / "state") in err, err
