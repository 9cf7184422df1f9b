"""Shared by the protocol tests: a real dishmotiond with its protocol fronts on free loopback ports (port 0, read
back from what it prints), a temporary state directory, stopped by its pid."""

import os
import re
import socket
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "service"))
from test_dishmotiond import Daemon  # noqa: E402  (the service tests' helper: HTTP API, token, stop by pid)
from ports import free_port  # noqa: E402,F401  (re-exported for the protocol and Tango tests)


class FrontDaemon(Daemon):
    """A Daemon whose stdout also names the protocol fronts' ports: `self.fronts["rotctld"]` = port."""

    def __init__(self, tmp, scale=10, extra=(), fronts=None):
        super().__init__(tmp, scale=scale, extra=extra)
        self.fronts = {}
        # How many fronts it prints: those on the command line unless told (a configuration file's).
        wanted = fronts if fronts is not None else sum(1 for a in extra if a in ("--rotctld", "--modbus"))
        deadline = time.time() + 10
        while len(self.fronts) < wanted and time.time() < deadline:
            line = self.proc.stdout.readline()
            m = re.match(r"\s+(rotctld|modbus) .*on 127\.0\.0\.1:(\d+)", line)
            if m:
                self.fronts[m.group(1)] = int(m.group(2))
        assert len(self.fronts) == wanted, self.fronts

    def loop(self):
        return self.get("/api/v1/loop")

    def events(self, kind=None):
        ev = self.get("/api/v1/events?since=0")
        return [e for e in ev if kind is None or e["kind"] == kind]


def connect(port, timeout=5.0):
    deadline = time.time() + timeout
    while True:
        try:
            return socket.create_connection(("127.0.0.1", port), timeout=timeout)
        except OSError:
            if time.time() > deadline:
                raise
            time.sleep(0.05)
