"""The launcher's "has the controller bound its port yet?" check must never hold the port.

A probe that binds the port to ask collides with the controller's own bind in the same moment
(fly then fails with "Address already in use", seen once in CI). On Linux the check reads the
kernel's UDP table instead; this test binds the port in a second thread at the moment the check
runs, many times, and fails if any bind is refused.
"""

from __future__ import annotations

import socket
import threading

import pytest

from harness.runner.command_lines import UDP_TABLES, free_udp_port, udp_port_bound


def test_the_check_sees_a_bound_port_and_a_free_one():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        assert udp_port_bound(port)
    assert not udp_port_bound(port)


def _probe_until(port: int, go: threading.Barrier, done: threading.Event) -> None:
    go.wait()
    while not done.is_set():
        udp_port_bound(port)


@pytest.mark.skipif(not UDP_TABLES[0].exists(), reason="no /proc/net/udp: the bind probe is used")
def test_the_check_never_takes_the_port_from_a_binder():
    refused = 0
    for _ in range(300):
        port = free_udp_port()
        go, done = threading.Barrier(2), threading.Event()
        t = threading.Thread(target=_probe_until, args=(port, go, done))
        t.start()
        go.wait()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                refused += 1
        done.set()
        t.join()
    assert refused == 0
