"""A simplified simulation loop: ``fly smp``'s policy against the JSBSim vehicle in one process,
without MAVLink, for the policy search and screening of :mod:`tuning` (hundreds of seeds in
minutes).

Not the judged path: ``sitl run`` / ``sitl sweep`` over MAVLink in lockstep are the reference, and
this loop is not byte-identical to them (no autopilot, no link, no events engine). It mimics the
lockstep vehicle tick: apply the command answered to the previous sample, step physics, sample
sensors, build the controller's estimate the way ``controllers.link.estimate`` does (IMU specific
force rotated to NED + g, rangefinder height tilt-corrected, the autopilot's estimate for position
and velocity), step the policy. Halts ("controller halted, last command held") are the policy's
own ``halts``; ``pauses`` are the vehicle's ``controller_pause`` windows.
"""

from __future__ import annotations

import math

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
