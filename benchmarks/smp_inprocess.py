"""Fly ``fly smp``'s policy against the JSBSim vehicle in one process, without MAVLink.

A tuning aid (hundreds of seeds in minutes), not the judged path: ``sitl run`` / ``sitl sweep``
over MAVLink in lockstep are the reference. The loop mimics the lockstep vehicle tick: apply the
command answered to the previous sample, step physics, sample sensors, build the controller's
estimate the way ``controllers.link.estimate`` does (IMU specific force rotated to NED + g,
rangefinder height tilt-corrected, the autopilot's estimate for position and velocity), step the
policy. Halts ("controller halted, last command held") are the policy's own ``halts``.

    python benchmarks/smp_inprocess.py --seeds 0-19 --units 100 [--set eta=3e-4 ...]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

from controllers.frames import GRAVITY_MPS2, rotate_body_to_ned
from controllers.link.estimate import Estimate
from controllers.policies.smp import SmpConfig, SmpPolicy
from harness.dynamics.crash import CrashDetector
from harness.dynamics.fdm import FdmConfig, QuadrotorFdm
from harness.dynamics.state import InnerLoopCommand, YawMode
from harness.sensors.suite import SensorSuite, SensorSuiteConfig


def _estimate(t: float, est_state, readings, landed: int) -> Estimate:
    imu, rng = readings.imu, readings.rangefinder
    q = est_state.quat_wxyz
    if imu is not None:
        a = rotate_body_to_ned(tuple(q), tuple(imu.accel_frd_mps2))
        acc = np.array((a[0], a[1], a[2] + GRAVITY_MPS2))
    else:
        acc = np.asarray(est_state.accel_ned_mps2, dtype=float)
    roll, pitch = float(est_state.euler_rad[0]), float(est_state.euler_rad[1])
    if rng is not None and rng.valid:
        agl, from_range = round(rng.distance_m, 2) * math.cos(roll) * math.cos(pitch), True
    else:
        agl, from_range = -float(est_state.pos_ned_m[2]), False
    return Estimate(
        time_s=t, time_boot_ms=int(t * 1000), pos_ned_m=np.array(est_state.pos_ned_m),
        vel_ned_mps=np.array(est_state.vel_ned_mps), accel_ned_mps2=acc,
        quat_wxyz=np.array(q), euler_rad=np.array(est_state.euler_rad),
        rates_frd_radps=np.array(est_state.rates_frd_radps), agl_m=agl,
        agl_from_range=from_range, accel_from_imu=imu is not None, landed_state=landed,
    )  # fmt: skip


PAUSES = ((590.0, 3.0), (620.0, 3.0), (650.0, 3.0))
"""controller_pause windows of scenarios/hover_bootstrap.toml (the vehicle holds the command)."""


def fly(
    cfg: SmpConfig,
    seed: int,
    duration_s: float,
    noise_free: bool = False,
    policy: SmpPolicy | None = None,
    pauses: tuple[tuple[float, float], ...] = PAUSES,
    pilot=None,
    handover_s: float = 0.0,
) -> dict:
    """One run; returns per-tick arrays (t, agl, thrust, phase, |W|) and the crash flag.

    ``pilot`` (a policy, e.g. ``PidPolicy``) flies until ``handover_s``: the SMP policy steps
    beside it on the same estimates (its reservoir sees the flight) but its command is ignored, so
    an episode can start from a hover instead of from the ground.
    """
    fdm = QuadrotorFdm(FdmConfig())
    ss = np.random.SeedSequence(seed)
    suite_cfg = SensorSuiteConfig.noise_free() if noise_free else SensorSuiteConfig()
    suite = SensorSuite(suite_cfg, ss, FdmConfig().origin_alt_msl_m)
    crash = CrashDetector()
    policy = policy if policy is not None else SmpPolicy(cfg)
    n = round(duration_s * 36)
    sub = round(fdm_hz := 360 / 36)
    del fdm_hz
    cmd = InnerLoopCommand()
    out = {k: np.zeros(n) for k in ("t", "agl", "thrust", "phase", "w")}
    crashed_at = None
    for k in range(n):
        fdm.command(cmd)
        fdm.step(sub)
        st = fdm.state()
        if crash.update(st) and crashed_at is None:
            crashed_at = st.time_s
            break
        readings = suite.sample(st)
        est = _estimate(st.time_s, suite.estimate(st), readings, 1 if st.on_ground else 2)
        att, sig = policy.step(est, st.time_s)
        if pilot is not None and st.time_s < handover_s:
            att = pilot.step(est, st.time_s)[0]
        out["t"][k], out["agl"][k], out["thrust"][k] = st.time_s, st.agl_m, att.thrust_norm
        out["phase"][k], out["w"][k] = sig["smp_phase"], sig["w_out_norm"]
        if any(t0 <= st.time_s < t0 + d for t0, d in pauses):
            continue  # controller_pause: the vehicle ignores the new setpoint
        cmd = InnerLoopCommand(
            roll_rad=att.roll_rad, pitch_rad=att.pitch_rad, yaw_rad=att.yaw_rad,
            thrust_norm=att.thrust_norm, yaw_mode=YawMode.ANGLE,
        )  # fmt: skip
    out["crashed_at"] = crashed_at
    out["delay"] = policy.delay_steps
    return out


def judge(run: dict, cfg: SmpConfig, test_from_s: float, rmse_max: float) -> dict:
    t, agl = run["t"], run["agl"]
    valid = t > 0
    air = valid & (agl > 0.3)
    takeoff = None
    # first sustained clearance: above 0.3 m for 5 s
    above = np.convolve(air.astype(float), np.ones(180), "valid") >= 180
    if above.any():
        takeoff = float(t[int(np.argmax(above))])
    m = valid & (t >= test_from_s)
    rmse = float(np.sqrt(np.mean((agl[m] - cfg.alt_sp_m) ** 2))) if m.any() else math.nan
    pre = valid & (t >= test_from_s) & (t < PAUSES[0][0])
    rmse_pre = float(np.sqrt(np.mean((agl[pre] - cfg.alt_sp_m) ** 2))) if pre.any() else math.nan
    err_max = float(np.max(np.abs(agl[m] - cfg.alt_sp_m))) if m.any() else math.nan
    passed = run["crashed_at"] is None and rmse < rmse_max and takeoff is not None
    return {
        "passed": bool(passed), "rmse": rmse, "rmse_pre_halt": rmse_pre, "err_max": err_max,
        "takeoff_s": takeoff,
        "crashed_at": run["crashed_at"], "delay": run["delay"],
        "w_end": float(run["w"][valid][-1]) if valid.any() else math.nan,
    }  # fmt: skip


def _one(args: tuple) -> dict:
    cfg, seed, duration, test_from, rmse_max, noise_free = args
    cfg = replace(cfg, seed=seed)
    t0 = time.perf_counter()
    res = judge(fly(cfg, seed, duration, noise_free), cfg, test_from, rmse_max)
    res["seed"], res["wall_s"] = seed, time.perf_counter() - t0
    return res


def recorded_flight(
    primitive,
    seed: int,
    duration_s: float,
    pauses: tuple[tuple[float, float], ...],
    from_s: float,
    pilot=None,
    handover_s: float = 0.0,
    theta: np.ndarray | None = None,
) -> tuple[np.ndarray, dict]:
    """One flight of the saved ``primitive`` (frozen; readout ``theta`` if given) that records
    its reservoir states every step: the states r (T, N) from ``from_s`` on, and the run's
    ``t``, ``agl``, ``thrust`` and ``climb_mps`` (agl differentiated over the whole flight) at
    the same steps, plus ``crashed_at``. ``pilot``/``handover_s`` as in :func:`fly`.
    """
    cfg = SmpConfig(load_path=str(primitive), seed=seed, states_path="(memory)", states_every=1)
    policy = SmpPolicy(cfg)
    if theta is not None:
        policy.primitive.set_params(theta)
    run = fly(cfg, seed, duration_s, policy=policy, pauses=pauses, pilot=pilot,
              handover_s=handover_s)  # fmt: skip
    r = policy.recorded_states().astype(float)
    valid = run["t"] > 0
    cols = {k: run[k][valid][-len(r) :] for k in ("t", "agl", "thrust")}
    cols["climb_mps"] = np.gradient(cols["agl"], 1.0 / 36.0)
    keep = cols["t"] >= from_s
    out: dict = {k: v[keep] for k, v in cols.items()}
    out["crashed_at"] = run["crashed_at"]
    return r[keep], out


def parse_seeds(text: str) -> list[int]:
    """``"A-B"`` (inclusive) or ``"A,B,..."``."""
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def apply_sets(cfg: SmpConfig, items: list[str]) -> SmpConfig:
    """``--set FIELD=VALUE`` overrides of an SmpConfig: ``a:b:c`` is a tuple of floats, a flag
    takes 0/1 or true/false, else the value takes the field's current type (float when it is
    ``None``)."""
    for item in items:
        k, v = item.split("=", 1)
        cur = getattr(cfg, k)
        if isinstance(cur, bool):
            if v.lower() not in ("0", "1", "true", "false"):
                raise SystemExit(f"--set {item}: {k} is a flag, give 0/1 or true/false")
            val = v.lower() in ("1", "true")
        else:
            val = (
                tuple(float(x) for x in v.split(":"))
                if ":" in v
                else (type(cur)(v) if cur is not None else float(v))
            )
        cfg = replace(cfg, **{k: val})
    return cfg


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0-3")
    p.add_argument("--units", type=int, default=100)
    p.add_argument("--duration", type=float, default=680.0)
    p.add_argument("--learn-s", type=float, default=547.0)
    p.add_argument("--rmse-max", type=float, default=0.3)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--noise-free", action="store_true")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="SmpConfig field override (repeatable)")  # fmt: skip
    a = p.parse_args(argv)
    cfg = apply_sets(SmpConfig(n_units=a.units, delay_steps=None, learning_s=a.learn_s), a.set)
    test_from = 0.2 + 5 + 8.33 + a.learn_s
    jobs = [(cfg, s, a.duration, test_from, a.rmse_max, a.noise_free) for s in parse_seeds(a.seeds)]
    with ProcessPoolExecutor(a.workers) as ex:
        results = list(ex.map(_one, jobs))
    for r in results:
        print(json.dumps(r))
    ok = [r for r in results if r["passed"]]
    crashed = [r["seed"] for r in results if r["crashed_at"] is not None]
    rm = [r["rmse"] for r in results]  # NaN for a run that crashed before the test
    print(
        f"passed {len(ok)}/{len(results)}; crashed {len(crashed)} {crashed}; rmse median "
        f"{np.nanmedian(rm) if not np.isnan(rm).all() else math.nan:.3f}; takeoff median "
        f"{np.median([r['takeoff_s'] or math.inf for r in results]):.1f} s; "
        f"wall/run {np.mean([r['wall_s'] for r in results]):.1f} s",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
