"""``fly``'s own CPU cost per step: a recorded run's vehicle traffic replayed into a real ``fly``.

A ``sitl run`` directory holds ``vehicle.tlog``: every packet the vehicle sent, stamped with
simulation time. Replaying it reproduces the controller's whole input, so a deterministic ``fly``
(lockstep: it only reacts to what it receives) writes the same ``controller.csv`` again — a fast
identity check of controller-side changes, and a measurement of the controller alone, without
the vehicle process or the scheduling between the two.

How: ``fly`` runs in this process (``controllers.cli.main``) on a real ``udpin`` socket. A fake
vehicle sends the tlog's packets of one simulation tick as one datagram, the next tick's each
time ``fly`` answers with a SET_ATTITUDE_TARGET (the lockstep hand-off), from inside ``fly``'s
``sendto`` (the time spent there is measured and subtracted). After the last tick it sends two
SIGINTs, as ``sitl run`` ends ``fly`` with two SIGTERMs.

    python benchmarks/bench_controller_replay.py RUN_DIR              # one replay, compare CSV
    python benchmarks/bench_controller_replay.py RUN_DIR --trees /work/main . --repeat 3
    python benchmarks/bench_controller_replay.py RUN_DIR --profile /tmp/fly.prof

``--trees``: replay each source tree (its ``controllers`` package on ``PYTHONPATH``) in a
subprocess, alternating, and print CPU seconds and microseconds per step side by side.
The fly command defaults to the one of ``scenarios/hover_bootstrap.toml``; give another after
``--`` (e.g. ``-- pid`` for a ``pid_hover`` run).
"""

from __future__ import annotations

import argparse
import filecmp
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

DEFAULT_FLY = ["smp", "--setpoint-alt", "2.0", "--units", "100", "--delay", "auto"]
SET_ATTITUDE_TARGET = 82
VEHICLE_SYSTEM = 1


def tick_datagrams(tlog: Path) -> list[bytes]:
    """The vehicle's packets of each simulation tick (same timestamp), joined as one datagram."""
    data = tlog.read_bytes()
    out: list[bytes] = []
    cur: list[bytes] = []
    cur_ts = None
    i, n = 0, len(data)
    while i < n:
        (ts,) = struct.unpack_from(">Q", data, i)
        i += 8
        if data[i] != 0xFD:
            raise ValueError(f"{tlog}: not a MAVLink 2 packet at byte {i}")
        length = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        packet = data[i : i + length]
        i += length
        if packet[5] != VEHICLE_SYSTEM:
            continue  # the controller's own packets
        if ts != cur_ts and cur:
            out.append(b"".join(cur))
            cur = []
        cur_ts = ts
        cur.append(packet)
    if cur:
        out.append(b"".join(cur))
    return out


class _ReplayPort:
    """Stands in for ``fly``'s UDP socket: real I/O, plus the fake vehicle's next tick after
    every SET_ATTITUDE_TARGET ``fly`` sends."""

    def __init__(self, port: socket.socket, ticks: list[bytes]) -> None:
        self._port = port
        self._ticks = iter(ticks)
        self._vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle.bind(("127.0.0.1", 0))
        self._dest = port.getsockname()
        self.vehicle_cpu_s = 0.0
        self.recvfrom = port.recvfrom
        self.fileno = port.fileno
        self.setblocking = port.setblocking
        self.setsockopt = port.setsockopt
        self.getsockname = port.getsockname
        self.next_tick()

    def next_tick(self) -> None:
        t0 = time.process_time()
        tick = next(self._ticks, None)
        if tick is not None:
            self._vehicle.sendto(tick, self._dest)
        else:  # the end of the recording: stop fly as sitl run does (two signals)
            pid = os.getpid()
            for delay in (0.01, 0.05):
                threading.Timer(delay, os.kill, (pid, signal.SIGINT)).start()
        self.vehicle_cpu_s += time.process_time() - t0

    def sendto(self, buf, addr) -> int:
        n = self._port.sendto(buf, addr)
        if buf[0] == 0xFD and buf[7] == SET_ATTITUDE_TARGET and buf[8] == 0 and buf[9] == 0:
            self.next_tick()
        return n

    def close(self) -> None:
        self._port.close()
        self._vehicle.close()

    def __getattr__(self, name):
        return getattr(self._port, name)


def replay(run_dir: Path, fly_args: list[str], out_dir: Path, profile: str | None) -> dict:
    """Replay ``run_dir``'s tlog into ``fly`` in this process; return the measurements."""
    import controllers.link.session as session_mod
    from controllers import cli

    ticks = tick_datagrams(run_dir / "vehicle.tlog")
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port_no = probe.getsockname()[1]
    probe.close()
    ports: list[_ReplayPort] = []
    real_open = session_mod.open_connection

    def open_connection(*args, **kwargs):
        conn = real_open(*args, **kwargs)
        conn.port = _ReplayPort(conn.port, ticks)
        ports.append(conn.port)
        return conn

    session_mod.open_connection = open_connection
    log = out_dir / "controller.csv"
    argv = [*fly_args, "--connect", f"udpin://127.0.0.1:{port_no}", "--log", str(log)]
    argv += ["--duration", "685"]
    os.environ.setdefault("SITL_SEED", "0")
    sys.stderr.flush()
    saved_err = os.dup(2)
    with open(out_dir / "controller.log", "w") as err:
        os.dup2(err.fileno(), 2)
        try:
            t_wall, t_cpu = time.perf_counter(), time.process_time()
            if profile:
                import cProfile

                prof = cProfile.Profile(time.process_time)  # CPU, not wall: the VM is shared
                prof.runcall(cli.main, argv)
                prof.dump_stats(profile)
            else:
                cli.main(argv)
            cpu = time.process_time() - t_cpu
            wall = time.perf_counter() - t_wall
        finally:
            sys.stderr.flush()
            os.dup2(saved_err, 2)
            os.close(saved_err)
    with open(log) as f:
        steps = max(sum(1 for _ in f) - 1, 1)
    cpu -= ports[0].vehicle_cpu_s
    ref = run_dir / "controller.csv"
    same = filecmp.cmp(ref, log, shallow=False) if ref.exists() else None
    return {"steps": steps, "cpu_s": cpu, "us_per_step": cpu / steps * 1e6, "wall_s": wall,
            "identical_csv": same}  # fmt: skip


def compare_trees(args: argparse.Namespace, fly_args: list[str]) -> None:
    """Each tree's replay in its own process, alternating; CPU figures side by side."""
    results: dict[str, list[dict]] = {t: [] for t in args.trees}
    for rep in range(args.repeat):
        for tree in args.trees:
            env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
            cmd = [sys.executable, __file__, "--json", str(args.run_dir), "--", *fly_args]
            res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            r = json.loads(res.stdout.strip().splitlines()[-1])
            results[tree].append(r)
            print(f"rep {rep} {tree}: {r['cpu_s']:.2f} s CPU, {r['us_per_step']:.0f} us/step, "
                  f"csv identical {r['identical_csv']}", flush=True)  # fmt: skip
    base = min(r["us_per_step"] for r in results[args.trees[0]])
    for tree, rs in results.items():
        best = min(r["us_per_step"] for r in rs)
        cpu = min(r["cpu_s"] for r in rs)
        print(f"{tree}: min {cpu:.2f} s CPU per run, {best:.0f} us/step, x{best / base:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("run_dir", type=Path, help="sitl run directory (vehicle.tlog, controller.csv)")
    ap.add_argument("--trees", nargs="+", help="source trees to compare side by side")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--profile", metavar="FILE", help="cProfile the replay into FILE")
    ap.add_argument("--out", type=Path, help="keep the replay's files here (default: temp dir)")
    ap.add_argument("--json", action="store_true", help="print the result as one JSON line")
    ap.add_argument("fly", nargs="*", help="fly subcommand and options (after --)")
    args = ap.parse_args()
    fly_args = args.fly or DEFAULT_FLY
    if args.trees:
        compare_trees(args, fly_args)
        return
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        r = replay(args.run_dir, fly_args, out, args.profile)
    if args.json:
        print(json.dumps(r))
    else:
        print(
            f"{r['steps']} steps: {r['cpu_s']:.2f} s CPU ({r['us_per_step']:.0f} us/step), "
            f"{r['wall_s']:.2f} s wall; controller.csv identical: {r['identical_csv']}"
        )


if __name__ == "__main__":
    main()
