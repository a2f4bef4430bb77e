"""Raw JSBSim speed of our aircraft vs the full two-process lockstep loop, measured side by side.

    python benchmarks/bench_lockstep.py [--sim-seconds 120]

1. raw: ``FGFDMExec.run()`` of the smp_quad model at 360 Hz in this process (no Python wrapper),
   holding a hover-ish thrust command: steps/s and real-time factor.
2. wrapper: our ``QuadrotorFdm`` doing what the vehicle does per control tick
   (command + 10 steps + state) — the cost of the SI/NED boundary.
3. lockstep: ``sitl vehicle --clock lockstep`` as a subprocess, and this process as a minimal
   pymavlink controller answering each LOCAL_POSITION_NED with one SET_ATTITUDE_TARGET.

Prints each figure and the ratios lockstep/raw and wrapper/raw. Target (issue 2): lockstep
>= 150x real time at 36 Hz control / 360 Hz physics and lockstep/raw >= 0.35.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2


def raw_jsbsim(sim_seconds: float, physics_hz: float = 360.0) -> float:
    """Steps per second of bare run() on our model."""
    from harness.dynamics.fdm import FdmConfig, QuadrotorFdm
    from harness.dynamics.state import InnerLoopCommand

    fdm = QuadrotorFdm(FdmConfig(physics_hz=physics_hz))
    fdm.command(InnerLoopCommand(thrust_norm=0.62))
    exec_ = fdm.jsbsim_exec
    n = int(sim_seconds * physics_hz)
    t0 = time.perf_counter()
    for _ in range(n):
        exec_.run()
    return n / (time.perf_counter() - t0)


def wrapper_loop(sim_seconds: float, physics_hz: float = 360.0, control_hz: float = 36.0) -> float:
    """Physics steps per second through QuadrotorFdm, as the vehicle loop drives it."""
    from harness.dynamics.fdm import FdmConfig, QuadrotorFdm
    from harness.dynamics.state import InnerLoopCommand

    fdm = QuadrotorFdm(FdmConfig(physics_hz=physics_hz))
    steps = round(physics_hz / control_hz)
    ticks = int(sim_seconds * control_hz)
    command = InnerLoopCommand(thrust_norm=0.62)
    t0 = time.perf_counter()
    for _ in range(ticks):
        fdm.command(command)
        fdm.step(steps)
        fdm.state()
    return ticks * steps / (time.perf_counter() - t0)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def lockstep_loop(sim_seconds: float) -> tuple[float, int]:
    """Real-time factor of the two-process lockstep loop; also returns ticks answered."""
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setblocking(False)  # busy-poll like the vehicle does: no vCPU halt between ticks
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    cmd = [
        sys.executable, "-m", "harness.cli", "vehicle", "--clock", "lockstep",
        "--lockstep-start", "wait", "--mavlink", f"udpout://127.0.0.1:{port}",
        "--duration", str(sim_seconds), "--noise-free",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    q = (1.0, 0.0, 0.0, 0.0)
    answered = 0
    t_first = None
    peer = None
    try:
        idle_since = time.perf_counter()
        while True:
            try:
                data, peer = sock.recvfrom(4096)
            except BlockingIOError:
                if proc.poll() is not None or time.perf_counter() - idle_since > 10.0:
                    break
                continue
            idle_since = time.perf_counter()
            for msg in mav.parse_buffer(data) or ():
                if msg.get_msgId() != mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                    continue
                if t_first is None:
                    t_first = (time.perf_counter(), msg.time_boot_ms)
                out = mav.set_attitude_target_encode(
                    msg.time_boot_ms, 1, 1, 0x07, q, 0.0, 0.0, 0.0, 0.0
                ).pack(mav)
                sock.sendto(out, peer)
                answered += 1
                last = (time.perf_counter(), msg.time_boot_ms)
            if proc.poll() is not None:
                break
    finally:
        proc.wait(timeout=30)
        sock.close()
    if t_first is None or answered < 2:
        err = proc.stderr.read().decode() if proc.stderr else ""
        raise RuntimeError(f"the vehicle produced no lockstep telemetry:\n{err}")
    sim = (last[1] - t_first[1]) / 1000.0
    wall = last[0] - t_first[0]
    return sim / wall, answered


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=120.0)
    args = parser.parse_args()
    raw = raw_jsbsim(args.sim_seconds)
    wrapped = wrapper_loop(args.sim_seconds)
    rtf_lockstep, answered = lockstep_loop(args.sim_seconds)
    rtf_raw = raw / 360.0
    rtf_wrapped = wrapped / 360.0
    print(f"raw JSBSim run()        : {raw:10.0f} steps/s = {rtf_raw:6.1f}x real time at 360 Hz")
    print(f"QuadrotorFdm per tick   : {wrapped:10.0f} steps/s = {rtf_wrapped:6.1f}x real time")
    print(f"lockstep, 2 processes   : {rtf_lockstep:6.1f}x real time (36 Hz control, "
          f"{answered} ticks answered)")
    print(f"ratio wrapper / raw     : {rtf_wrapped / rtf_raw:.3f}")
    print(f"ratio lockstep / raw    : {rtf_lockstep / rtf_raw:.3f}   (target >= 0.35)")
    print(f"lockstep target 150x    : {'met' if rtf_lockstep >= 150 else 'NOT met'}")


if __name__ == "__main__":
    main()
