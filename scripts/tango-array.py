#!/usr/bin/python3
"""An array of dishmotion antennas on a real Tango control system, on one machine (docs/tango.md, "An array on
one machine"): for tests, demos and a first look.

    scripts/tango-array.py up --antennas N --state-dir DIR [--tango-port P] [--time-scale S]
                              [--operators USER,…]
    scripts/tango-array.py down --state-dir DIR

`up` starts, all on the loopback address and all in DIR:
  1. a private MariaDB (data directory DIR/mysql, its socket DIR/mysql.sock, no TCP port at all: the socket's
     directory is the user's only), the Tango schema loaded from Debian's tango-db on the first `up`;
  2. Tango's database server DataBaseds on 127.0.0.1:P (P free when not given, read back from the IOR it
     exports into the database);
  3. N dishmotiond (the simulated Medicina positioner) on free ports, state directories DIR/antenna-K;
  4. the devices registered in the database: dishmotion/positioner/1..N (DishmotionPositioner, with their
     ServiceURL and TokenFile), dishmotion/array/1 (DishmotionArray, its Positioners), in the server
     DishmotionDS/array, with the positions' event criteria as attribute properties;
  5. Tango's access control (TangoAccessControl 1, Debian's tango-accesscontrol): every user may read, the
     operators (default: the user running the tool, who runs the servers) may also write and command;
  6. Tango's Starter for this host (tango/admin/HOST, Debian's tango-starter), which starts the server
     DishmotionDS array, declared in the database as controlled on this host at startup level 1 (and
     restarts it when it dies after a minute's run: AutoRestartDuration); the server is found by its clients
     through the database.
It prints `TANGO_HOST=127.0.0.1:P` first, then a line per device, and DIR/array.json (the pids, the services'
URLs, the server's command line), then stays in the foreground until `down` is run for DIR, SIGTERM or Ctrl-C,
and stops everything it started, by pid, in reverse order; on an error while starting, too. Exit 0 when
stopped, 1 on an error (said on stderr, with the log of the process that failed).

The programs: dishmotiond and DishmotionDS from the build tree that DISHMOTION_BUILD names, else build/release,
else the PATH; DataBaseds from /usr/lib/tango (Debian's tango-db).
"""
import argparse
import json
import os
import pwd
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import tango

SERVER = "DishmotionDS/array"
ARRAY = "dishmotion/array/1"
# The positions' event criteria, kept in the database as attribute properties (Tango applies them when the
# server starts; set_attribute_config changes them there): mm.
POSITION_EVENTS = {"abs_change": "0.0001", "archive_abs_change": "0.01", "archive_period": "10000"}
POSITION_ATTRIBUTES = ("DemandPositions", "ActualPositions", "FollowingErrors", "Offsets")
# Debian's tango-db: its schema (create_db_tables.sql and the stored procedures, then the rows of the
# database's own devices) and its server.
SCHEMA = "/usr/share/dbconfig-common/data/tango-db/install/mysql"
DATABASEDS = "/usr/lib/tango/DataBaseds"
ACCESS_CONTROL = "/usr/lib/tango/TangoAccessControl"
STARTER = "/usr/lib/tango/Starter"
ACCESS_DEVICE = "sys/access_control/1"
PID_FILE, STATE_FILE = "tango-array.pid", "array.json"
START_TIMEOUT_S = 60


class Failed(Exception):
    pass


def positioner(k):
    return f"dishmotion/positioner/{k}"


def program(name):
    """dishmotiond or DishmotionDS: DISHMOTION_BUILD, then build/release, then the PATH."""
    root = Path(__file__).resolve().parent.parent
    for build in (os.environ.get("DISHMOTION_BUILD"), root / "build" / "release"):
        if build and (Path(build) / "daemon" / name).is_file():
            return str(Path(build) / "daemon" / name)
    found = shutil.which(name)
    if not found:
        raise Failed(f"{name} not found: not in $DISHMOTION_BUILD/daemon, build/release/daemon or the PATH")
    return found


def wait_for(pred, timeout_s, what, proc=None, log=None):
    """Polls pred() until it is true; fails naming `what` on timeout or when `proc` exits first."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            raise Failed(f"{what}: the process exited with {proc.returncode}{tail(log)}")
        time.sleep(0.05)
    raise Failed(f"{what}: not within {timeout_s} s{tail(log)}")


def tail(log, lines=20):
    if not log or not Path(log).exists():
        return ""
    text = Path(log).read_text(errors="replace").splitlines()[-lines:]
    return f"; the last lines of {log}:\n" + "\n".join(text)


def iiop_port(ior):
    """The port of the first IIOP profile of a stringified CORBA IOR (CORBA 3.0 §13.6.2 and §15.7.2: a CDR
    encapsulation, its first octet the byte order; the profile's body another encapsulation holding the
    IIOP version, the host and the port)."""
    data = bytes.fromhex(ior[4:])

    class Reader:
        def __init__(self, b):
            self.b, self.i, self.le = b, 1, b[0] == 1

        def ulong(self):
            self.i = (self.i + 3) & ~3
            v = int.from_bytes(self.b[self.i:self.i + 4], "little" if self.le else "big")
            self.i += 4
            return v

        def ushort(self):
            self.i = (self.i + 1) & ~1
            v = int.from_bytes(self.b[self.i:self.i + 2], "little" if self.le else "big")
            self.i += 2
            return v

        def octets(self):
            n = self.ulong()
            v = self.b[self.i:self.i + n]
            self.i += n
            return v

    r = Reader(data)
    r.octets()  # the type id
    for _ in range(r.ulong()):
        tag, body = r.ulong(), r.octets()
        if tag == 0:  # TAG_INTERNET_IOP
            p = Reader(body)
            p.i += 2  # the IIOP version
            p.octets()  # the host
            return p.ushort()
    raise Failed(f"no IIOP profile in the IOR {ior[:40]}…")


def alive(pid):
    """Running (a zombie, dead but not reaped by its parent, is not)."""
    try:
        return "\nState:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False


class Array:
    def __init__(self, state, antennas, tango_port, time_scale, operators):
        self.state, self.antennas, self.tango_port, self.time_scale = state, antennas, tango_port, time_scale
        self.operators = operators
        self.started = []  # (what, Popen), in the order started
        self.services = []  # (url, state dir, token file)
        self.root = os.geteuid() == 0

    # -- processes ------------------------------------------------------------------------------------------
    def spawn(self, what, argv, log, env=None):
        out = open(log, "ab")
        try:
            proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    env=env, start_new_session=True)
        finally:
            out.close()
        self.started.append((what, proc))
        return proc

    def stop_all(self):
        if any(what == "Starter" for what, _ in self.started):
            self.stop_server()
        for what, proc in reversed(self.started):
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    print(f"tango-array: {what} (pid {proc.pid}) did not stop within 30 s: killed", file=sys.stderr)
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait()
        self.started.clear()

    def mysql(self, *sql, database=None):
        argv = ["mysql", "--no-defaults", f"--socket={self.socket}", "--user=root", "--batch", "--skip-column-names"]
        if database:
            argv.append(database)
        r = subprocess.run(argv + ["-e", " ".join(sql)], capture_output=True, text=True, timeout=60)
        if r.returncode != 0:
            raise Failed(f"mysql {' '.join(sql)[:60]}: {r.stderr.strip()}")
        return r.stdout

    # -- the steps ------------------------------------------------------------------------------------------
    def start_mariadb(self):
        data, self.socket = self.state / "mysql", self.state / "mysql.sock"
        if len(str(self.socket)) > 100:  # sun_path holds 108 bytes
            raise Failed(f"the state directory's path is too long for a Unix socket ({self.socket}: "
                         f"{len(str(self.socket))} characters, at most 100)")
        user = ["--user=root"] if self.root else []
        log = self.state / "mysql.log"
        if not (data / "mysql").is_dir():
            r = subprocess.run(["mariadb-install-db", "--no-defaults", f"--datadir={data}", "--skip-test-db",
                                "--auth-root-authentication-method=normal", *user],
                               capture_output=True, text=True, timeout=120)
            if r.returncode != 0:
                raise Failed(f"mariadb-install-db in {data} failed: {r.stdout[-2000:]}{r.stderr[-2000:]}")
        if self.socket.exists():
            self.socket.unlink()  # left by a MariaDB that was killed
        proc = self.spawn("MariaDB", ["/usr/sbin/mariadbd", "--no-defaults", f"--datadir={data}",
                                      f"--socket={self.socket}", "--skip-networking", f"--log-error={log}",
                                      f"--pid-file={self.state / 'mysql.pid'}", "--skip-log-bin",
                                      "--innodb-buffer-pool-size=32M",
                                      # Tango 9.3's schema: a TIMESTAMP NOT NULL column is stamped when not
                                      # given (MariaDB ≥ 10.10 defaults otherwise) and not strict
                                      "--explicit-defaults-for-timestamp=OFF", "--sql-mode=NO_ENGINE_SUBSTITUTION",
                                      *user], self.state / "mysql.out")
        wait_for(lambda: self.socket.exists(), START_TIMEOUT_S, "MariaDB's socket", proc, log)
        if "tango" not in self.mysql("SHOW DATABASES;").split():
            self.mysql("CREATE DATABASE tango;")
            self.mysql(f"source {SCHEMA};", database="tango")
        # The access control of an earlier `up` would refuse this tool's registration: set again at the end.
        self.mysql("DELETE FROM property WHERE object = 'CtrlSystem' AND name = 'Services';", database="tango")

    def start_database_server(self):
        home = self.state / "databaseds-home"
        home.mkdir(exist_ok=True)
        # DataBaseds reaches MySQL as MYSQL_USER at MYSQL_HOST; the client library takes the socket of
        # "localhost" from ~/.my.cnf.
        (home / ".my.cnf").write_text(f"[client]\nsocket={self.socket}\n")
        env = dict(os.environ, HOME=str(home), MYSQL_USER="root", MYSQL_HOST="localhost", MYSQL_DATABASE="tango")
        env.pop("MYSQL_PASSWORD", None)
        self.mysql_env = env
        log = self.state / "databaseds.log"
        port = self.tango_port if self.tango_port else ""
        proc = self.spawn("DataBaseds", [DATABASEDS, "2", "-ORBendPoint", f"giop:tcp:127.0.0.1:{port}"], log, env)

        def exported():
            row = self.mysql("SELECT ior FROM device WHERE name = 'sys/database/2' AND exported = 1",
                             f"AND pid = {proc.pid};", database="tango").strip()
            return row if row.startswith("IOR:") else None

        wait_for(lambda: "Ready to accept request" in log.read_text(errors="replace"), START_TIMEOUT_S,
                 "DataBaseds ready", proc, log)
        self.tango_host = f"127.0.0.1:{iiop_port(wait_for(exported, 10, 'DataBaseds exported', proc, log))}"

    def start_access_control(self):
        """TangoAccessControl on the same MySQL; then the rules, through its commands (as astor would), and
        the control system's Services property that makes every client ask it."""
        log = self.state / "TangoAccessControl.log"
        env = dict(self.mysql_env, TANGO_HOST=self.tango_host)
        proc = self.spawn("TangoAccessControl", [ACCESS_CONTROL, "1", "-ORBendPoint", "giop:tcp:127.0.0.1:"], log, env)
        wait_for(lambda: "Ready to accept request" in log.read_text(errors="replace"), START_TIMEOUT_S,
                 "TangoAccessControl ready", proc, log)
        ac = tango.DeviceProxy(f"tango://{self.tango_host}/{ACCESS_DEVICE}")
        # Its default (init_tac_tables): user * writes every device from every address. Made read-only; each
        # operator writes every device (its servers export themselves into the database, a write), from the
        # address (the clients say theirs; this machine's, not the loopback one).
        users = set(ac.GetUsers())
        for user in users:
            rules = list(ac.GetDeviceByUser(user))  # device, rights, device, rights…
            for dev, rights in zip(rules[::2], rules[1::2]):
                ac.RemoveDeviceForUser([user, dev, rights])
        ac.AddDeviceForUser(["*", "*/*/*", "read"])
        if "*" not in users:
            ac.AddAddressForUser(["*", "*.*.*.*", "FF.FF.FF.FF"])
        for op in self.operators:
            ac.AddDeviceForUser([op, "*/*/*", "write"])
            if op not in users:
                ac.AddAddressForUser([op, "*.*.*.*", "FF.FF.FF.FF"])
        tango.Database(*self.tango_host.split(":")).put_property(
            "CtrlSystem", {"Services": [f"AccessControl/tango:{ACCESS_DEVICE}"]})

    def start_services(self):
        daemon = program("dishmotiond")
        for k in range(1, self.antennas + 1):
            d = self.state / f"antenna-{k}"
            log = self.state / f"dishmotiond-{k}.log"
            if log.exists():
                log.unlink()
            proc = self.spawn(f"dishmotiond {k}", [daemon, "--listen", "127.0.0.1:0", "--state-dir", str(d),
                                                   "--time-scale", str(self.time_scale)], log)

            def listening(log=log):
                for line in log.read_text(errors="replace").splitlines():
                    if line.startswith("dishmotiond listening on "):
                        return line.split()[-1]
                return None

            address = wait_for(listening, START_TIMEOUT_S, f"dishmotiond {k} listening", proc, log)
            self.services.append((f"http://{address}", str(d), str(d / "token")))

    @staticmethod
    def device_info(name, cls):
        info = tango.DbDevInfo()  # PyTango 9.3: no keyword constructor
        info.name, info._class, info.server = name, cls, SERVER
        return info

    def register(self):
        db = tango.Database(*self.tango_host.split(":"))
        names = [positioner(k) for k in range(1, self.antennas + 1)]
        # A server registered before with more antennas: its surplus devices go.
        for old in db.get_device_class_list(SERVER)[::2]:
            if old.startswith("dishmotion/positioner/") and old not in names:
                db.delete_device(old)
        for name, (url, _, token) in zip(names, self.services):
            db.add_device(self.device_info(name, "DishmotionPositioner"))
            db.put_device_property(name, {"ServiceURL": [url], "TokenFile": [token]})
            db.put_device_attribute_property(name, {a: POSITION_EVENTS for a in POSITION_ATTRIBUTES})
        db.add_device(self.device_info(ARRAY, "DishmotionArray"))
        db.put_device_property(ARRAY, {"Positioners": names})
        # The Starter of this host, and the server declared as its: controlled (mode 1), startup level 1.
        self.host = socket.gethostname().split(".")[0]
        self.starter = f"tango/admin/{self.host}"
        starter = tango.DbDevInfo()
        starter.name, starter._class, starter.server = self.starter, "Starter", f"Starter/{self.host}"
        db.add_device(starter)
        (self.state / "starter").mkdir(exist_ok=True)
        db.put_device_property(self.starter, {
            "StartDsPath": [str(Path(program("DishmotionDS")).parent)], "StartServersAtStartup": ["false"],
            "AutoRestartDuration": ["1"], "InterStartupLevelWait": ["1"], "KeepLogFiles": ["false"],
            "LogFileHome": [str(self.state / "starter")]})
        server = tango.DbServerInfo()
        server.name, server.host, server.mode, server.level = SERVER, self.host, 1, 1
        db.put_server_info(server)

    def server_pid(self):
        """The running DishmotionDS's pid, from its admin device's entry in the database; None when none."""
        info = tango.Database(*self.tango_host.split(":")).get_device_info(f"dserver/{SERVER}")
        try:
            exe = Path(f"/proc/{info.pid}/exe").resolve().name if info.pid > 0 and info.exported else ""
        except OSError:
            exe = ""
        return info.pid if exe == "DishmotionDS" else None

    def start_server(self):
        """The Starter, which starts the server. Its children take their endpoint from
        the environment (omniORB reads ORBendPoint there): the loopback address, a port of the system's choice,
        found by clients through the database."""
        env = dict(os.environ, TANGO_HOST=self.tango_host, ORBendPoint="giop:tcp:127.0.0.1:")
        log = self.state / "Starter.log"
        self.ds_argv = [program("DishmotionDS"), "array"]
        proc = self.spawn("Starter", [STARTER, self.host], log, env)
        wait_for(lambda: "Ready to accept request" in log.read_text(errors="replace"), START_TIMEOUT_S,
                 "the Starter ready", proc, log)
        # Started by the Starter on request, as astor does (at a host's boot StartServersAtStartup does it).
        # A server that never ran is not in its lists yet (they come from the servers' exported host), but
        # DevStart takes it: its entry in the database says where its program is.
        tango.DeviceProxy(f"tango://{self.tango_host}/{self.starter}").DevStart(SERVER)
        self.ds_pid = wait_for(self.server_pid, START_TIMEOUT_S, "DishmotionDS started by the Starter", proc, log)
        admin = tango.DeviceProxy(f"tango://{self.tango_host}/dserver/{SERVER}")
        wait_for(lambda: admin.state() == tango.DevState.ON, START_TIMEOUT_S, "DishmotionDS exported", proc, log)

    def servers_of_this_array(self):
        """The pids of the DishmotionDS processes of this array: the Starter runs its servers detached (their
        parent is init), so they are found by their program and this array's TANGO_HOST in their environment
        (/proc/PID/exe and environ), whatever the database has recorded yet."""
        mark = f"TANGO_HOST={self.tango_host}".encode()
        found = []
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                if (d / "exe").resolve().name == "DishmotionDS" and mark in (d / "environ").read_bytes().split(b"\0"):
                    found.append(int(d.name))
            except OSError:
                pass
        return found

    def stop_server(self):
        """The Starter first (so that it restarts nothing), then the servers it started: by the pid the
        database has (this one or one the Starter restarted) and any other of this array's (one not yet
        exported)."""
        for what, proc in self.started:
            if what == "Starter" and proc.poll() is None:
                os.kill(proc.pid, signal.SIGTERM)
                proc.wait(timeout=30)
        pids = set(self.servers_of_this_array())
        try:
            pid = self.server_pid()
        except tango.DevFailed:
            pid = None
        if pid:
            pids.add(pid)
        for pid in pids:
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                continue
        end = time.monotonic() + 30
        while any(alive(p) for p in pids) and time.monotonic() < end:
            time.sleep(0.05)
        for pid in pids:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)

    def up(self):
        self.start_mariadb()
        self.start_database_server()
        self.start_services()
        self.register()
        self.start_access_control()
        self.start_server()
        pids = {what: proc.pid for what, proc in self.started}
        pids["DishmotionDS"] = self.ds_pid
        (self.state / STATE_FILE).write_text(json.dumps({
            "tango_host": self.tango_host, "pids": pids, "server": SERVER, "server_argv": self.ds_argv,
            "starter": self.starter,
            "positioners": [{"device": positioner(k), "url": url, "state_dir": d, "token_file": token}
                            for k, (url, d, token) in enumerate(self.services, 1)],
            "array": ARRAY, "operators": self.operators}, indent=2) + "\n")
        print(f"TANGO_HOST={self.tango_host}", flush=True)
        for k, (url, d, _) in enumerate(self.services, 1):
            print(f"{positioner(k)} {url} {d}", flush=True)
        print(f"{ARRAY} {','.join(positioner(k) for k in range(1, self.antennas + 1))}", flush=True)


def up(args):
    state = Path(args.state_dir).resolve()
    state.mkdir(parents=True, exist_ok=True)
    os.chmod(state, 0o700)
    pid_file = state / PID_FILE
    if pid_file.exists():
        pid = int(pid_file.read_text().strip() or 0)
        if pid and Path(f"/proc/{pid}").exists():
            print(f"tango-array: {state} is up already (pid {pid}): run down first", file=sys.stderr)
            return 1
    pid_file.write_text(f"{os.getpid()}\n")
    stopping = []

    def on_signal(signum, _frame):
        stopping.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    operators = [u for u in args.operators.split(",") if u] if args.operators else [pwd.getpwuid(os.geteuid()).pw_name]
    array = Array(state, args.antennas, args.tango_port, args.time_scale, operators)
    try:
        array.up()
        reported = set()
        while True:
            for what, proc in array.started:
                if proc.poll() is not None and proc.pid not in reported:
                    reported.add(proc.pid)
                    print(f"tango-array: {what} (pid {proc.pid}) exited with {proc.returncode}", file=sys.stderr,
                          flush=True)
            time.sleep(0.2)
    except KeyboardInterrupt:
        return 0
    except Exception as e:  # noqa: BLE001: said, then everything stopped
        reason = e.args[0].desc if isinstance(e, tango.DevFailed) else str(e)
        print(f"tango-array: {reason}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        array.stop_all()
        pid_file.unlink(missing_ok=True)


def down(args):
    pid_file = Path(args.state_dir).resolve() / PID_FILE
    try:
        pid = int(pid_file.read_text().strip())
    except (OSError, ValueError):
        print(f"tango-array: nothing up in {args.state_dir} (no {PID_FILE})", file=sys.stderr)
        return 1
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        pid_file.unlink(missing_ok=True)
        print(f"tango-array: the array of {args.state_dir} (pid {pid}) had exited", file=sys.stderr)
        return 0
    end = time.monotonic() + 90
    while Path(f"/proc/{pid}").exists() and pid_file.exists() and time.monotonic() < end:
        time.sleep(0.1)
    if pid_file.exists():
        print(f"tango-array: pid {pid} did not stop within 90 s", file=sys.stderr)
        return 1
    return 0


def positive(text):
    v = int(text)
    if not 1 <= v <= 64:
        raise argparse.ArgumentTypeError(f"{v}: 1 … 64 antennas")
    return v


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    u = sub.add_parser("up", help="start an array and stay in the foreground until down")
    u.add_argument("--antennas", type=positive, required=True)
    u.add_argument("--state-dir", required=True)
    u.add_argument("--tango-port", type=int, default=0, help="DataBaseds's port (default: a free one)")
    u.add_argument("--time-scale", type=float, default=1.0, help="the services' simulated clock (default 1)")
    u.add_argument("--operators", help="the users who may command (default: this one); every user may read")
    d = sub.add_parser("down", help="stop the array started with this state directory")
    d.add_argument("--state-dir", required=True)
    args = ap.parse_args()
    return up(args) if args.what == "up" else down(args)


if __name__ == "__main__":
    sys.exit(main())
