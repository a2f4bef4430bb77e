"""``fly pid``: options of the PID baseline and its registration."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace

from . import PolicyEntry, register
from .pid import (
    DEFAULT_HOVER_THRUST,
    DEFAULT_THRUST_OFFSET,
    AltitudeGains,
    LateralGains,
    PidConfig,
    PidPolicy,
)

_A, _L = AltitudeGains(), LateralGains()


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("PID setpoints")
    g.add_argument(
        "--setpoint-alt",
        type=float,
        default=2.0,
        metavar="M",
        help="height above ground to hold [m]",
    )
    g.add_argument(
        "--setpoint-north",
        type=float,
        default=0.0,
        metavar="M",
        help="north position to hold, local NED from the start point [m]",
    )
    g.add_argument(
        "--setpoint-east",
        type=float,
        default=0.0,
        metavar="M",
        help="east position to hold, local NED from the start point [m]",
    )
    g.add_argument(
        "--setpoint-schedule",
        metavar="FILE.json",
        help='piecewise-constant setpoints over vehicle time, {"setpoints": [{"t_s": 0, '
        '"alt_m": 2, "north_m": 0, "east_m": 0}, ...]} (what `sitl run` writes with '
        "schedule_flag); overrides --setpoint-alt/-north/-east from each entry's t_s",
    )
    g.add_argument(
        "--setpoint-yaw-deg",
        type=float,
        default=None,
        metavar="DEG",
        help="heading to hold [deg]; default: the heading when control starts",
    )
    g = p.add_argument_group("PID thrust model")
    g.add_argument(
        "--thrust-offset",
        type=float,
        default=None,
        metavar="NORM",
        help="dead-band edge of the thrust command: props idle below it [0..1]; default: what "
        "the autopilot reports (SIM_THR_DEADBAND of sitl vehicle; 0 on PX4 and ArduPilot), "
        f"else {DEFAULT_THRUST_OFFSET}",
    )
    g.add_argument(
        "--hover-thrust",
        type=float,
        default=None,
        metavar="NORM",
        help="feed-forward thrust command at hover [0..1]; the integrator trims it; default: "
        "the autopilot's MPC_THR_HOVER (PX4) / MOT_THST_HOVER (ArduPilot), "
        f"else {DEFAULT_HOVER_THRUST}",
    )
    g = p.add_argument_group("PID gains")
    g.add_argument(
        "--kp-alt", type=float, default=_A.kp, metavar="1/S2", help="altitude P gain [m/s^2 per m]"
    )
    g.add_argument(
        "--ki-alt",
        type=float,
        default=_A.ki,
        metavar="1/S3",
        help="altitude I gain [m/s^2 per m s]",
    )
    g.add_argument(
        "--kd-alt",
        type=float,
        default=_A.kd,
        metavar="1/S",
        help="climb-rate (D) gain [m/s^2 per m/s]",
    )
    g.add_argument(
        "--climb-rate",
        type=float,
        default=_A.climb_rate_mps,
        metavar="M/S",
        help="reference ramp rate up [m/s]",
    )
    g.add_argument(
        "--descent-rate",
        type=float,
        default=_A.descent_rate_mps,
        metavar="M/S",
        help="reference ramp rate down [m/s]",
    )
    g.add_argument(
        "--kp-pos",
        type=float,
        default=_L.kp_pos,
        metavar="1/S",
        help="lateral position gain [m/s per m]",
    )
    g.add_argument(
        "--kp-vel",
        type=float,
        default=_L.kp_vel,
        metavar="1/S",
        help="lateral velocity gain [m/s^2 per m/s]",
    )
    g.add_argument(
        "--ki-vel",
        type=float,
        default=_L.ki_vel,
        metavar="1/S2",
        help="lateral velocity I gain [m/s^2 per m]",
    )
    g.add_argument(
        "--max-speed",
        type=float,
        default=_L.max_speed_mps,
        metavar="M/S",
        help="lateral speed limit of the position loop [m/s]",
    )
    g.add_argument(
        "--pid-max-tilt-deg",
        type=float,
        default=_L.max_tilt_deg,
        metavar="DEG",
        help="tilt the PID itself commands at most [deg] (the safety limit is --max-tilt-deg)",
    )


class ScheduledPid:
    """A :class:`PidPolicy` whose setpoint follows a schedule in vehicle time."""

    def __init__(self, policy: PidPolicy, entries: list[dict]) -> None:
        self.policy = policy
        self.signal_names = policy.signal_names
        self.entries = sorted(entries, key=lambda e: float(e["t_s"]))
        self._index = -1

    def set_thrust_model(self, model) -> None:
        self.policy.set_thrust_model(model)

    def reset(self, estimate) -> None:
        self.policy.reset(estimate)

    def close(self) -> None:
        self.policy.close()

    def step(self, est, t_s: float):
        i = self._index
        while i + 1 < len(self.entries) and float(self.entries[i + 1]["t_s"]) <= est.time_s + 1e-6:
            i += 1
        if i != self._index and i >= 0:
            self._index = i
            e, cfg = self.entries[i], self.policy.cfg
            self.policy.cfg = replace(
                cfg,
                alt_sp_m=float(e.get("alt_m", cfg.alt_sp_m)),
                north_sp_m=float(e.get("north_m", cfg.north_sp_m)),
                east_sp_m=float(e.get("east_m", cfg.east_sp_m)),
            )
        return self.policy.step(est, t_s)


def load_schedule(path: str) -> list[dict]:
    try:
        with open(path, encoding="utf-8") as f:
            entries = json.load(f)["setpoints"]
        for e in entries:
            float(e["t_s"])
            for k in ("alt_m", "north_m", "east_m"):
                if k in e:
                    float(e[k])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SystemExit(f"fly pid: --setpoint-schedule {path}: {exc}") from None
    if not entries:
        raise SystemExit(f"fly pid: --setpoint-schedule {path}: no setpoints")
    return entries


def build(args: argparse.Namespace) -> PidPolicy | ScheduledPid:
    alt = AltitudeGains(
        kp=args.kp_alt,
        ki=args.ki_alt,
        kd=args.kd_alt,
        climb_rate_mps=args.climb_rate,
        descent_rate_mps=args.descent_rate,
    )
    lat = LateralGains(
        kp_pos=args.kp_pos,
        kp_vel=args.kp_vel,
        ki_vel=args.ki_vel,
        max_speed_mps=args.max_speed,
        max_tilt_deg=args.pid_max_tilt_deg,
    )
    yaw = None if args.setpoint_yaw_deg is None else math.radians(args.setpoint_yaw_deg)
    policy = PidPolicy(
        PidConfig(
            alt_sp_m=args.setpoint_alt,
            north_sp_m=args.setpoint_north,
            east_sp_m=args.setpoint_east,
            yaw_sp_rad=yaw,
            thrust_offset=args.thrust_offset,
            hover_thrust=args.hover_thrust,
            thrust_max=args.max_thrust,
            altitude=alt,
            lateral=lat,
        )
    )
    if getattr(args, "setpoint_schedule", None):
        return ScheduledPid(policy, load_schedule(args.setpoint_schedule))
    return policy


ENTRY = register(
    PolicyEntry(
        name="pid",
        help="PID baseline: altitude hold on thrust, position hold via roll/pitch, yaw hold",
        description="Fly the PID baseline: take off to --setpoint-alt and hold it and the "
        "north/east position until --duration (vehicle time) or Ctrl-C, then land and disarm.",
        add_arguments=add_arguments,
        build=build,
    )
)
