"""``fly pid``: options of the PID baseline and its registration."""

from __future__ import annotations

import argparse
import math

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
        default=DEFAULT_THRUST_OFFSET,
        metavar="NORM",
        help="dead-band edge of the thrust command: props idle below it [0..1]",
    )
    g.add_argument(
        "--hover-thrust",
        type=float,
        default=DEFAULT_HOVER_THRUST,
        metavar="NORM",
        help="feed-forward thrust command at hover [0..1]; the integrator trims it",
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


def build(args: argparse.Namespace) -> PidPolicy:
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
    return PidPolicy(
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
