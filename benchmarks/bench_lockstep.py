"""Raw JSBSim speed of our aircraft vs the full two-process lockstep loop, measured side by side.

    python benchmarks/bench_lockstep.py [--sim-seconds 120] [--repeat 3] [--spin-s 0.002]

1. raw: ``FGFDMExec.run()`` of the smp_quad model at 360 Hz in this process (no Python wrapper),
   holding a hover-ish thrust command: steps/s and real-time factor.
2. wrapper: our ``QuadrotorFdm`` doing what the vehicle does per control tick
   (command + 10 steps + state) — the cost of the SI/NED boundary.
3. lockstep: ``sitl vehicle --clock lockstep`` as a subprocess, and this process as a minimal
   pymavlink controller answering each LOCAL_POSITION_NED with one SET_ATTITUDE_TARGET
   (``fly``'s receive path: busy-poll, DatagramParser; see :func:`lockstep_loop`).
4. lockstep with the position controller on (issue 19): the same, answering with
   SET_POSITION_TARGET_LOCAL_NED in OFFBOARD (hover at 2 m), so the vehicle's cascade runs
   every tick; its ratio to 3. in the same run.

Prints each figure and the ratios lockstep/raw and wrapper/raw per run and their medians over
``--repeat`` runs (default 3): absolute speeds on a shared VM swing 2-3x minute to minute, so
only figures measured side by side mean anything. Target (issue 2): lockstep >= 150x real time
at 36 Hz control / 360 Hz physics and lockstep/raw >= 0.35. See benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import statistics
import subprocess
import sys
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2


def raw_jsbsim(sim_seconds: float, physics_hz: float = 360.0, aircraft: str = "smp_quad") -> float:
    """Steps per second of bare run() on our model (``bench_sitl_run.py`` uses it too)."""
    from harness.dynamics.fdm import FdmConfig, QuadrotorFdm
    from harness.dynamics.state import InnerLoopCommand

    fdm = QuadrotorFdm(FdmConfig(aircraft=aircraft, physics_hz=physics_hz))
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


def lockstep_loop(
    sim_seconds: float, spin_s: float = 0.002, position: bool = False
) -> tuple[float, int]:
    """Real-time factor of the two-process lockstep loop; also returns ticks answered.

    ``position``: answer with SET_POSITION_TARGET_LOCAL_NED (hold 2 m over the start) after
    arming in OFFBOARD, so the vehicle's own position controller (issue 19) flies every tick,
    instead of SET_ATTITUDE_TARGET on the ground.

    The controller is what ``fly`` does on its receive path, minus the policy: non-blocking
    receive with a ``spin_s`` busy-poll (sched_yield) before blocking in select, whole datagrams
    through :class:`link_protocol.datagram.DatagramParser` (frames framed and CRC-checked,
    only LOCAL_POSITION_NED decoded), and the SET_ATTITUDE_TARGET answer framed by the vehicle's
    own :class:`harness.mavlink.wire.Framer` (bytes identical to pymavlink's packer).
    """
    from harness.mavlink.wire import Framer, message_type
    from harness.runner.launcher import free_udp_port
    from link_protocol.datagram import DatagramParser

    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setblocking(False)
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    parser = DatagramParser(mav, wanted={mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED})
    framer = Framer(255, 190)
    sat = message_type(mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET)
    spt = message_type(mavlink2.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED)
    cml = message_type(mavlink2.MAVLINK_MSG_ID_COMMAND_LONG)
    position_mask = 8 | 16 | 32 | 64 | 128 | 256 | 2048  # position + yaw, as MAVSDK sends it
    cmd = [
        sys.executable, "-m", "harness.cli", "vehicle", "--clock", "lockstep",
        "--lockstep-start", "wait", "--mavlink", f"udpout://127.0.0.1:{port}",
        "--duration", str(sim_seconds), "--noise-free",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    answered = 0
    t_first = None
    last = None
    recvfrom, sendto = sock.recvfrom, sock.sendto
    monotonic, sched_yield = time.monotonic, os.sched_yield
    try:
        idle_since = time.perf_counter()
        while True:
            try:
                data, peer = recvfrom(4096)
            except BlockingIOError:
                if proc.poll() is not None or time.perf_counter() - idle_since > 10.0:
                    break
                spin_until = monotonic() + spin_s
                while monotonic() < spin_until:
                    sched_yield()
                    try:
                        data, peer = recvfrom(4096)
                        break
                    except BlockingIOError:
                        pass
                else:
                    select.select([sock], [], [], 0.05)
                    continue
            idle_since = time.perf_counter()
            for msg in parser.parse(data):
                if msg.get_msgId() != mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                    continue
                tb = msg.time_boot_ms
                if t_first is None:
                    t_first = (time.perf_counter(), tb)
                if position:
                    # SET_POSITION_TARGET_LOCAL_NED in wire order: time_boot_ms, x, y, z, v, a,
                    # yaw, yaw rate, type_mask, target system/component, frame (LOCAL_NED)
                    sendto(framer.pack(spt, tb, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                       0.0, 0.0, position_mask, 1, 1, 1), peer)  # fmt: skip
                    if answered == 0:  # arm, then OFFBOARD (COMMAND_LONG in wire order)
                        sendto(framer.pack(cml, 1, 0, 0, 0, 0, 0, 0, 400, 1, 1, 0), peer)
                        sendto(framer.pack(cml, 1, 6, 0, 0, 0, 0, 0, 176, 1, 1, 0), peer)
                else:
                    # SET_ATTITUDE_TARGET in wire order: time_boot_ms, q[4], body rates,
                    # thrust, target system/component, type_mask (ignore body rates)
                    sendto(framer.pack(sat, tb, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1, 1,
                                       0x07), peer)  # fmt: skip
                answered += 1
                last = (time.perf_counter(), tb)
    finally:
        proc.wait(timeout=30)
        sock.close()
    if t_first is None or last is None or answered < 2:
        err = proc.stderr.read().decode() if proc.stderr else ""
        raise RuntimeError(f"the vehicle produced no lockstep telemetry:\n{err}")
    sim = (last[1] - t_first[1]) / 1000.0
    wall = last[0] - t_first[0]
    return sim / wall, answered


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-seconds", type=float, default=120.0)
    parser.add_argument("--repeat", type=int, default=3, help="runs; medians are reported")
    parser.add_argument(
        "--spin-s", type=float, default=0.002, help="controller busy-poll before blocking [s]"
    )
    args = parser.parse_args()
    rows = []
    for i in range(args.repeat):
        # side by side: raw, wrapper and lockstep of one run share the machine's current speed
        rtf_raw = raw_jsbsim(args.sim_seconds) / 360.0
        rtf_wrapped = wrapper_loop(args.sim_seconds) / 360.0
        rtf_lockstep, answered = lockstep_loop(args.sim_seconds, args.spin_s)
        rtf_position, _ = lockstep_loop(args.sim_seconds, args.spin_s, position=True)
        rows.append((rtf_raw, rtf_wrapped, rtf_lockstep, rtf_lockstep / rtf_raw, rtf_position,
                     rtf_position / rtf_lockstep))  # fmt: skip
        print(
            f"run {i + 1}: raw {rtf_raw:6.1f}x  QuadrotorFdm {rtf_wrapped:6.1f}x  lockstep "
            f"{rtf_lockstep:6.1f}x ({answered} ticks)  lockstep/raw {rtf_lockstep / rtf_raw:.3f}"
            f"  position controller {rtf_position:6.1f}x ({rtf_position / rtf_lockstep:.3f} of "
            "lockstep)",
            flush=True,
        )
    cols = [statistics.median(col) for col in zip(*rows, strict=True)]
    raw, wrapped, lockstep, ratio, position, position_ratio = cols
    print(f"medians of {args.repeat} runs:")
    print(
        f"raw JSBSim run()        : {raw * 360.0:10.0f} steps/s = {raw:6.1f}x real time at 360 Hz"
    )
    print(f"QuadrotorFdm per tick   : {wrapped * 360.0:10.0f} steps/s = {wrapped:6.1f}x real time")
    print(f"lockstep, 2 processes   : {lockstep:6.1f}x real time (36 Hz control)")
    print(f"ratio wrapper / raw     : {wrapped / raw:.3f}")
    print(f"ratio lockstep / raw    : {ratio:.3f}   (median of the per-run ratios; target >= 0.35)")
    print(f"lockstep target 150x    : {'met' if lockstep >= 150 else 'NOT met'}")
    print(f"lockstep, position ctl  : {position:6.1f}x real time (OFFBOARD position targets)")
    print(f"ratio position / attitude: {position_ratio:.3f}   (median of the per-run ratios)")


if __name__ == "__main__":
    main()
