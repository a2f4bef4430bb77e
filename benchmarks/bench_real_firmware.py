"""The same ``fly`` on our vehicle and on real firmware, side by side: does it hold 2 m?

Targets (each skipped with a note when its firmware is not built, see harness/runner/firmware.py):

- ``sitl-px4``: ``sitl vehicle --clock lockstep`` (PX4 flavour), ``fly --connect udpin://...``
- ``sitl-ardupilot``: ``sitl vehicle --flavor ardupilot`` over TCP, ``--allow-param-write``
- ``px4-sih``: PX4 SITL with SIH (``SMP_SITL_PX4_DIR``), ``fly --connect udpin://0.0.0.0:14540``
- ``arducopter``: ArduCopter SITL (``SMP_SITL_ARDUCOPTER``), ``fly --connect tcpout://...``

Per target: ``fly pid --setpoint-alt 2 --duration D`` (or ``fly smp``), then from fly's own log
(the estimate it flew on, the only altitude the firmware gives): the settling time (from control
start until |alt - 2| stays within the tolerance to the end of the flight), the RMSE and worst
error over the 60 s after settling, fly's exit code and the firmware's fate (alive / aborted).

    python benchmarks/bench_real_firmware.py --targets sitl-px4,px4-sih,arducopter
    python benchmarks/bench_real_firmware.py --targets arducopter --json out.json
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from harness.runner import firmware
from harness.runner.launcher import free_udp_port

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
TARGETS = ("sitl-px4", "sitl-ardupilot", "px4-sih", "arducopter")


@dataclass
class HoverResult:
    target: str
    policy: str
    fly_exit: int | None
    firmware_alive: bool
    control_s: float  # vehicle seconds under policy control
    settle_s: float  # from control start until within tolerance for good (nan: never)
    window_s: float  # length of the judged window after settling (at most 60 s)
    rmse_m: float
    max_err_m: float
    steady_max_err_m: float  # worst from 5 s after settling to the window's end
    wall_s: float
    held: bool  # settled, a full 60 s window, every sample within tolerance, fly exit 0
    note: str = ""


def hover_stats(
    rows: list[dict], setpoint_m: float, tol_m: float, window_s: float = 60.0
) -> tuple[float, float, float, float, float, float]:
    """(control_s, settle_s, window_s, rmse_m, max_err_m, steady_max_err_m) of fly's log rows
    while flying; the settling moment is the band's edge, so ``steady_max_err_m`` leaves out
    the first 5 s after it."""
    fly = [(float(r["t_s"]), float(r["agl_m"])) for r in rows if r["phase"] == "flying"]
    nan = math.nan
    if not fly:
        return 0.0, nan, 0.0, nan, nan, nan
    t0, t_end = fly[0][0], fly[-1][0]
    settle_at = None
    for t, alt in reversed(fly):  # the last sample outside the band ends the settling
        if abs(alt - setpoint_m) > tol_m:
            break
        settle_at = t
    if settle_at is None:
        return t_end - t0, nan, 0.0, nan, nan, nan
    end = settle_at + window_s
    win = [alt - setpoint_m for t, alt in fly if settle_at <= t < end]
    steady = [abs(alt - setpoint_m) for t, alt in fly if settle_at + 5.0 <= t < end]
    rmse = math.sqrt(sum(e * e for e in win) / len(win))
    span = min(window_s, t_end - settle_at)
    worst = max(abs(e) for e in win)
    return t_end - t0, settle_at - t0, span, rmse, worst, max(steady, default=nan)


def _fly_cmd(policy: str, url: str, duration_s: float, log: Path, extra: list[str]) -> list[str]:
    return [
        PY, "-m", "controllers.cli", policy, "--connect", url, "--setpoint-alt", "2.0",
        "--duration", f"{duration_s:g}", "--log", str(log),
        *extra,
    ]  # fmt: skip


def run_target(
    target: str,
    policy: str,
    duration_s: float,
    tol_m: float,
    work: Path,
    speed: float,
    fly_args: tuple[str, ...] = (),
) -> HoverResult:
    work.mkdir(parents=True, exist_ok=True)
    log = work / "fly.csv"
    fly_out = open(work / "fly.out", "w")  # noqa: SIM115 - closed below
    vehicle = None
    fw = None
    extra: list[str] = []
    t_wall = time.monotonic()
    try:
        if target == "sitl-px4":
            port = free_udp_port()
            url = f"udpin://127.0.0.1:{port}"
            vehicle_cmd = [PY, "-m", "harness.cli", "vehicle", "--clock", "lockstep",
                           "--mavlink", f"udpout://127.0.0.1:{port}"]  # fmt: skip
        elif target == "sitl-ardupilot":
            port = free_udp_port()  # a free TCP port on this host in practice
            url = f"tcpout://127.0.0.1:{port}"
            extra = ["--allow-param-write"]
            vehicle_cmd = [PY, "-m", "harness.cli", "vehicle", "--flavor", "ardupilot",
                           "--clock", "realtime", "--speed", f"{speed:g}", "--no-default-link",
                           "--mavlink", f"tcpin://127.0.0.1:{port}"]  # fmt: skip
        elif target == "px4-sih":
            fw = firmware.start_px4_sih(work, speed_factor=speed)
            url = "udpin://0.0.0.0:14540"
        elif target == "arducopter":
            fw = firmware.start_arducopter(work, speedup=speed)
            url = f"tcpout://127.0.0.1:{firmware.arducopter_port(3)}"
            extra = ["--allow-param-write"]
        else:
            raise ValueError(f"unknown target {target!r}; one of {', '.join(TARGETS)}")
        fly_cmd = _fly_cmd(policy, url, duration_s, log, [*extra, *fly_args])
        if target.startswith("sitl"):
            veh_out = open(work / "vehicle.out", "w")  # noqa: SIM115
            if target == "sitl-px4":  # fly binds first, the vehicle sends to it
                fly = subprocess.Popen(fly_cmd, cwd=ROOT, stdout=fly_out, stderr=subprocess.STDOUT)
                time.sleep(1.0)
                vehicle = subprocess.Popen(vehicle_cmd, cwd=ROOT, stdout=veh_out,
                                           stderr=subprocess.STDOUT)  # fmt: skip
            else:  # the vehicle listens, fly connects
                vehicle = subprocess.Popen(vehicle_cmd, cwd=ROOT, stdout=veh_out,
                                           stderr=subprocess.STDOUT)  # fmt: skip
                time.sleep(2.0)
                fly = subprocess.Popen(fly_cmd, cwd=ROOT, stdout=fly_out, stderr=subprocess.STDOUT)
        else:
            time.sleep(2.0)
            fly = subprocess.Popen(fly_cmd, cwd=ROOT, stdout=fly_out, stderr=subprocess.STDOUT)
        budget = 120 + 3 * duration_s / max(speed, 0.2) + 120
        try:
            code: int | None = fly.wait(timeout=budget)
        except subprocess.TimeoutExpired:
            fly.kill()
            fly.wait()
            code = None
        alive = fw.alive() if fw is not None else (vehicle is not None and vehicle.poll() is None)
        note = ""
        if fw is not None and not alive:
            note = "firmware exited: " + fw.output()[-300:].strip().replace("\n", " | ")
    finally:
        if vehicle is not None and vehicle.poll() is None:
            vehicle.terminate()
            vehicle.wait(10)
        if fw is not None:
            fw.stop()
        fly_out.close()
    rows = []
    if log.is_file():
        with open(log, newline="") as f:
            rows = list(csv.DictReader(f))
    control_s, settle_s, window_s, rmse, max_err, steady = hover_stats(rows, 2.0, tol_m)
    held = code == 0 and not math.isnan(settle_s) and window_s >= 60.0 - 0.5 and max_err <= tol_m
    return HoverResult(
        target, policy, code, alive, control_s, settle_s, window_s, rmse, max_err, steady,
        time.monotonic() - t_wall, held, note,
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--targets", default=",".join(TARGETS), help="comma-separated, of " + ", ".join(TARGETS)
    )
    ap.add_argument("--policy", default="pid", choices=("pid", "smp"))
    ap.add_argument("--duration", type=float, default=100.0, help="fly --duration [vehicle s]")
    ap.add_argument("--tolerance-m", type=float, default=0.15)
    ap.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="speed-up of real-time targets (ArduCopter --speedup, PX4_SIM_SPEED_FACTOR)",
    )
    ap.add_argument("--fly-args", default="", help="more fly options, e.g. '--kp-alt 5'")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--keep", type=Path, help="keep each target's logs under this directory")
    args = ap.parse_args(argv)
    results: list[HoverResult] = []
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        for target in args.targets.split(","):
            try:
                r = run_target(target, args.policy, args.duration, args.tolerance_m,
                               base / target, args.speed, tuple(args.fly_args.split()))  # fmt: skip
            except firmware.FirmwareMissingError as exc:
                print(f"{target}: skipped ({exc})")
                continue
            results.append(r)
            print(
                f"{r.target:15s} {r.policy}: exit {r.fly_exit}, vehicle "
                f"{'alive' if r.firmware_alive else 'DEAD'}, settled after {r.settle_s:.1f} s, "
                f"RMSE {r.rmse_m:.3f} m, worst {r.max_err_m:.3f} m over {r.window_s:.0f} s "
                f"({r.steady_max_err_m:.3f} m from 5 s on) "
                f"-> {'HELD' if r.held else 'NOT HELD'} ({r.wall_s:.0f} s wall) {r.note}",
                flush=True,
            )
    if args.json:
        args.json.write_text(json.dumps([asdict(r) for r in results], indent=1))
    return 0 if results and all(r.held for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
