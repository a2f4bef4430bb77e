"""An example ``fly`` policy plug-in: a PD height hold on the thrust, level attitude.

Installed (``pip install examples/fly_plugin_hover``), it adds ``fly pd-hover``; nothing in
smp-sitl changes. The protocol is in docs/policies.md: ``ENTRY`` is a ``PolicyEntry`` whose
``build(args)`` returns an object with ``signal_names``, ``reset``, ``step`` and ``close``.
"""

from __future__ import annotations

import argparse

from controllers.policies import AttitudeThrust, PolicyEntry, ThrustModel

GRAVITY_MPS2 = 9.80665


class PdHover:
    """thrust = hover + (kp (alt_sp - agl) - kd climb) * (hover - idle) / g; level, yaw held."""

    signal_names = ("alt_err_m", "climb_mps")

    def __init__(self, alt_sp_m: float, kp: float, kd: float) -> None:
        self.alt_sp_m, self.kp, self.kd = alt_sp_m, kp, kd
        self.thrust = ThrustModel(hover_norm=0.63, idle_norm=0.40)  # until the vehicle says
        self.yaw_rad = 0.0

    def set_thrust_model(self, model: ThrustModel) -> None:
        """What the autopilot reported (MPC_THR_HOVER / MOT_THST_HOVER, our dead band)."""
        self.thrust = model

    def reset(self, estimate) -> None:
        self.yaw_rad = float(estimate.euler_rad[2])

    def step(self, estimate, t_s: float) -> tuple[AttitudeThrust, dict[str, float]]:
        err = self.alt_sp_m - estimate.agl_m
        climb = -float(estimate.vel_ned_mps[2])
        accel_up = self.kp * err - self.kd * climb
        m = self.thrust
        thrust = m.hover_norm + accel_up * (m.hover_norm - m.idle_norm) / GRAVITY_MPS2
        thrust = min(max(thrust, 0.0), 0.9)
        return AttitudeThrust(0.0, 0.0, self.yaw_rad, thrust), {
            "alt_err_m": err,
            "climb_mps": climb,
        }

    def close(self) -> None:
        pass


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--setpoint-alt", type=float, default=2.0, metavar="M", help="height [m]")
    p.add_argument("--kp", type=float, default=3.0, help="height gain [1/s^2]")
    p.add_argument("--kd", type=float, default=3.0, help="climb-rate gain [1/s]")


def build(args: argparse.Namespace) -> PdHover:
    if args.kp <= 0 or args.kd <= 0:
        raise ValueError("--kp and --kd must be > 0")
    return PdHover(args.setpoint_alt, args.kp, args.kd)


ENTRY = PolicyEntry(
    name="pd-hover",
    help="example plug-in: PD height hold on the thrust, level attitude",
    add_arguments=add_arguments,
    build=build,
    description="A PD hold of --setpoint-alt on the thrust (no integrator: it sits a little "
    "below the setpoint when the hover thrust is off). Installed from examples/fly_plugin_hover.",
)
