"""CPU cost of a lockstep hand-off: a UDP ping-pong between two processes, across CPUs or on one.

Each tick of a lockstep run is one round trip: the vehicle sends its burst and blocks until the
controller's answer wakes it, and the controller blocks until the next burst. This measures the
waiting side's CPU time per round trip (``time.process_time``; user + system) with a peer that
busy-works 100 us before it answers, once with the two processes free to run on any CPU and once
with both pinned to one CPU (what ``sitl sweep`` does when its runs fit the CPUs, see
``harness.study.cli.pin_cpus_for``), alternating, min/median over ``--repeat`` blocks.

    python benchmarks/bench_wakeup.py [--round-trips 4000] [--repeat 6]

On the 2-vCPU development VM: ~36 us per round trip across CPUs, ~5 us on one CPU.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import time

PEER_WORK_S = 1e-4


def _peer(sock: socket.socket, back: tuple[str, int]) -> None:
    """Echo every datagram after ``PEER_WORK_S`` of busy work; exit on ``b"q"``."""
    while True:
        data, _ = sock.recvfrom(100)
        if data == b"q":
            os._exit(0)
        t = time.perf_counter()
        while time.perf_counter() - t < PEER_WORK_S:
            pass
        sock.sendto(data, back)


def _round_trips(sock: socket.socket, peer: tuple[str, int], n: int) -> float:
    """CPU us per round trip of this process: send, block in poll, read the answer."""
    poller = select.poll()
    poller.register(sock.fileno(), select.POLLIN)
    t = time.process_time()
    for _ in range(n):
        sock.sendto(b"p", peer)
        while not poller.poll(500.0):
            pass
        sock.recvfrom(100)
    return (time.process_time() - t) / n * 1e6


def measure(cpu: int | None, n: int) -> float:
    """One block of ``n`` round trips; both processes on ``cpu`` if given, else unpinned."""
    me = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    me.bind(("127.0.0.1", 0))
    other.bind(("127.0.0.1", 0))
    saved = os.sched_getaffinity(0)
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    pid = os.fork()
    if pid == 0:
        _peer(other, me.getsockname())
    try:
        return _round_trips(me, other.getsockname(), n)
    finally:
        me.sendto(b"q", other.getsockname())
        os.waitpid(pid, 0)
        os.sched_setaffinity(0, saved)
        me.close()
        other.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--round-trips", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=6)
    args = ap.parse_args()
    cpu = min(os.sched_getaffinity(0))
    res: dict[str, list[float]] = {"any CPU": [], f"one CPU ({cpu})": []}
    for _ in range(args.repeat):
        res["any CPU"].append(measure(None, args.round_trips))
        res[f"one CPU ({cpu})"].append(measure(cpu, args.round_trips))
    for name, v in res.items():
        v.sort()
        print(f"{name:12s} min {v[0]:6.2f}  median {v[len(v) // 2]:6.2f} us CPU per round trip")


if __name__ == "__main__":
    main()
