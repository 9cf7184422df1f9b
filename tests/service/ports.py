"""A free loopback port, for the tests and benchmarks that start a program which cannot bind port 0 and report
what it got (rotctld -t, indiserver, omniORB's endpoint for a Tango device server). Another process may take
the port between this call and the program's bind: the callers retry."""

import socket


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port
