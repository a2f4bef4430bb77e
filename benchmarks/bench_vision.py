"""Vision in the loop: estimate error vs truth by height, cost per frame, effect on lockstep speed.

    python benchmarks/bench_vision.py [--frames 40] [--sim-seconds 20] [--no-lockstep]
                                      [--flight-heights 0.5,2,5]

1. Accuracy (in this process): frames rendered by the simulator's camera (default effects:
   noise 2 DN, motion blur) at random poses (tilt ~3 deg, any heading, lateral within +-1.5 m;
   +-0.2 m below 1 m, over the pad) at 0.5-5 m; estimator with the default fusion (roll/pitch
   from an AHRS with 0.002 rad noise like the simulated autopilot, yaw from the markers).
   Altitude and lateral error of the CG vs truth: RMS, max, frames without a fix.
2. Cost per frame (wall, this machine, one thread): camera render (warp + effects), raw/JPEG
   encoding, estimator detection and pose solve.
3. Lockstep real-time factor: ``sitl run`` of a PID hover (``--sim-seconds``) with the
   autopilot's state, with vision at 30 Hz and with vision at 15 Hz, side by side.
4. Optionally (``--flight-heights``): PID hovers on vision at those heights, in-flight errors.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

HEIGHTS = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)


def make_state(n, e, agl, roll, pitch, yaw, rates):
    from harness.dynamics.frames import euler_to_quat
    from harness.dynamics.state import VehicleState

    z = np.zeros(3)
    return VehicleState(
        time_s=0.0, pos_ned_m=np.array([n, e, -(agl - 0.0633)]), vel_ned_mps=z,
        accel_ned_mps2=z, quat_wxyz=euler_to_quat(roll, pitch, yaw),
        euler_rad=np.array([roll, pitch, yaw]), rates_frd_radps=np.asarray(rates, float),
        specific_force_frd_mps2=z, agl_m=agl, lat_deg=0.0, lon_deg=0.0, alt_msl_m=0.0,
        motor_cmd_norm=np.zeros(4), thrust_n=0.0, ground_effect_gain=1.0, on_ground=False,
    )  # fmt: skip


def accuracy_and_cost(frames: int, seed: int) -> None:
    import cv2

    from controllers.vision.estimator import MarkerPoseEstimator, r_from_euler
    from controllers.vision.layout import MarkerLayout
    from controllers.vision.sources import CameraModel, Frame
    from harness.camera_stream import encode_image
    from harness.sensors.camera import CameraConfig, CameraRenderer

    cv2.setNumThreads(1)
    cfg = CameraConfig()
    renderer = CameraRenderer(cfg, np.random.default_rng(seed))
    cam = CameraModel.from_meta(cfg.metadata())
    est = MarkerPoseEstimator(MarkerLayout.load())
    rng = np.random.default_rng(seed)
    print(f"1. accuracy, {frames} frames per height ({cfg.width}x{cfg.height}, fx {cfg.fx:g} px)")
    print("   height | fixes | alt err RMS / max [cm] | lateral RMS / max [cm] | markers")
    render_t, raw_t, jpg_t, det_t, sol_t = [], [], [], [], []
    for h in HEIGHTS:
        alt, lat, nm, ok = [], [], [], 0
        for _ in range(frames):
            span = 0.2 if h < 1.0 else 1.5
            pn, pe = rng.uniform(-span, span, 2)
            roll, pitch = rng.normal(0.0, 0.05, 2)
            yaw = rng.uniform(-math.pi, math.pi)
            s = make_state(pn, pe, h, roll, pitch, yaw, rng.normal(0.0, 0.2, 3))
            t0 = time.perf_counter()
            img = renderer.render(s)
            t1 = time.perf_counter()
            encode_image(img, "raw")
            t2 = time.perf_counter()
            encode_image(img, "jpeg", 90)
            t3 = time.perf_counter()
            render_t.append(t1 - t0)
            raw_t.append(t2 - t1)
            jpg_t.append(t3 - t2)
            r_ahrs, p_ahrs, y_ahrs = np.array([roll, pitch, yaw]) + rng.normal(0, 0.002, 3)
            fix = est.estimate(Frame(img, 0.0, 0, cam), r_from_euler(r_ahrs, p_ahrs, y_ahrs))
            det_t.append(fix.detect_s)
            sol_t.append(fix.solve_s)
            nm.append(fix.n_markers)
            if fix.ok:
                ok += 1
                alt.append(-fix.cg_m[2] - h)
                lat.append(math.hypot(fix.cg_m[0] - pn, fix.cg_m[1] - pe))
        a, la = np.array(alt) * 100, np.array(lat) * 100
        print(
            f"   {h:4.1f} m | {ok:2d}/{frames} | {np.sqrt(np.mean(a**2)):6.2f} / "
            f"{np.abs(a).max():5.2f}"
            f"          | {np.sqrt(np.mean(la**2)):6.2f} / {la.max():5.2f}          | "
            f"{np.mean(nm):4.1f}"
        )

    def ms(x):
        x = np.array(x) * 1e3
        return f"{x.mean():6.2f} ms mean, {np.percentile(x, 95):6.2f} ms p95"

    print("2. cost per frame (wall, 1 thread)")
    print(f"   camera render (warp + effects): {ms(render_t)}")
    print(f"   encode raw                    : {ms(raw_t)}")
    print(f"   encode JPEG q90               : {ms(jpg_t)}")
    print(f"   estimator: marker detection   : {ms(det_t)}")
    print(f"   estimator: pose solve + fusion: {ms(sol_t)}")
    tot = np.array(render_t) + np.array(det_t) + np.array(sol_t)
    print(f"   camera + estimator            : {ms(tot)}")


SCENARIO = """
[scenario]
name = "{name}"
seed = 0
duration_s = {duration}
[vehicle]
clock = "lockstep"
[controller]
command = "{command}"
[[setpoints]]
t_s = 0.0
alt_m = {alt}
[[criteria]]
expr = "not crashed"
[[criteria]]
expr = "rmse_alt_m < 0.1 over [{settle}, {duration}]"
"""


def sitl_run(
    tmp: Path, name: str, command: str, duration: float, camera: str = "", alt: float = 2.0
) -> dict:
    scen = tmp / f"{name}.toml"
    scen.write_text(
        SCENARIO.format(name=name, duration=duration, command=command, settle=duration / 2, alt=alt)
    )
    if camera:
        (tmp / f"{name}.camera.toml").write_text(camera)
    out = tmp / f"out_{name}"
    cmd = [sys.executable, "-m", "harness.cli", "run", str(scen), "--out", str(out),
           "--no-progress", "--no-plots"]  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    summ = out / "summary.json"
    s = json.loads(summ.read_text()) if summ.exists() else {}
    return {"exit": proc.returncode, "wall": wall, "s": s, "err": proc.stderr[-2000:]}


def lockstep(sim_seconds: float) -> None:
    print(f"3. lockstep real-time factor, `sitl run` PID hover, {sim_seconds:g} s sim")
    runs = [
        ("autopilot state", "pid_state", "fly pid --setpoint-alt 2.0", ""),
        ("vision 30 Hz", "pid_vision30", "fly pid --setpoint-alt 2.0 --state-source vision", ""),
        ("vision 15 Hz", "pid_vision15", "fly pid --setpoint-alt 2.0 --state-source vision",
         "[camera]\nrate_hz = 15.0\n"),
    ]  # fmt: skip
    base = None
    with tempfile.TemporaryDirectory(prefix="bench_vision_") as d:
        for label, name, command, camera in runs:
            r = sitl_run(Path(d), name, command, sim_seconds, camera)
            s = r["s"]
            if not s:
                print(f"   {label}: sitl run failed (exit {r['exit']}): {r['err']}")
                continue
            loop = s.get("vehicle_reported_rtf") or float("nan")
            per_tick_us = 1e6 / (36.0 * loop) if loop else float("nan")
            extra = ""
            if base is None:
                base = per_tick_us
            else:
                hz = 15.0 if "15" in label else 30.0
                extra = f", +{(per_tick_us - base) * 36.0 / hz / 1e3:.2f} ms per frame"
            print(
                f"   {label:16s}: vehicle loop {loop:6.1f}x real time ({per_tick_us:7.0f} us "
                f"per tick{extra}); whole run {s['sim_time_s'] / r['wall']:6.1f}x; "
                f"{'passed' if s.get('passed') else 'FAILED'}"
            )
            vis = Path(d) / f"out_{name}" / "controller.vision.csv"
            if vis.exists():
                _print_flight_errors(vis, sim_seconds / 2)


def flights(heights: list[float], sim_seconds: float) -> None:
    print(f"4. in flight: PID hover on vision only, {sim_seconds:g} s sim per height")
    with tempfile.TemporaryDirectory(prefix="bench_vision_h_") as d:
        for h in heights:
            name = f"hover_{h:g}m".replace(".", "_")
            cmd = f"fly pid --setpoint-alt {h:g} --state-source vision"
            r = sitl_run(Path(d), name, cmd, sim_seconds, alt=h)
            s = r["s"]
            verdict = "passed" if s.get("passed") else f"FAILED (exit {r['exit']})"
            print(f"   {h:4.1f} m: {verdict}")
            vis = Path(d) / f"out_{name}" / "controller.vision.csv"
            if vis.exists():
                _print_flight_errors(vis, sim_seconds / 2)


def _print_flight_errors(path: Path, after_s: float) -> None:
    import csv

    rows = [r for r in csv.DictReader(path.open()) if float(r["capture_s"]) >= after_s]
    ok = [r for r in rows if r["ok"] == "1"]
    if not ok:
        return
    ea = np.array([float(r["err_agl_m"]) for r in ok]) * 100
    el = np.array([float(r["err_lateral_m"]) for r in ok]) * 100
    print(
        f"   {'':16s}  in flight (t >= {after_s:g} s): {len(ok)}/{len(rows)} fixes, alt err RMS "
        f"{np.sqrt(np.mean(ea**2)):.2f} cm (max {np.abs(ea).max():.2f}), lateral RMS "
        f"{np.sqrt(np.mean(el**2)):.2f} cm (max {el.max():.2f})"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40, help="rendered frames per height")
    ap.add_argument("--sim-seconds", type=float, default=20.0, help="lockstep runs' sim time")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-lockstep", action="store_true", help="skip the sitl run part")
    ap.add_argument(
        "--flight-heights",
        default="",
        metavar="H1,H2,...",
        help="also hover on vision at these heights [m] and report the in-flight errors",
    )
    args = ap.parse_args()
    import os

    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.1f} (timings scale with it)")
    accuracy_and_cost(args.frames, args.seed)
    if not args.no_lockstep:
        lockstep(args.sim_seconds)
    if args.flight_heights:
        flights([float(h) for h in args.flight_heights.split(",")], max(args.sim_seconds, 20.0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
