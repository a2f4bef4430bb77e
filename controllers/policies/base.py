"""The Policy protocol: what a ``fly`` subcommand plugs into the link layer.

A policy is stepped once per vehicle state sample (vehicle time) while the vehicle is in the
external attitude-control mode (PX4 OFFBOARD). It returns the inner-loop setpoint and a dict of
internal signals that go into the controller CSV log (names fixed up front in ``signal_names``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    from ..link.estimate import Estimate


@dataclass(frozen=True, slots=True)
class AttitudeThrust:
    """Setpoint for the attitude-stabilised inner loop (SET_ATTITUDE_TARGET, type_mask 0x07).

    ``roll_rad``, ``pitch_rad``, ``yaw_rad``: ZYX Euler angles, NED/FRD [rad];
    ``thrust_norm``: raw collective thrust 0..1 *including* the aircraft's dead band.
    """

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    thrust_norm: float


@runtime_checkable
class Policy(Protocol):
    """A controller. ``signal_names`` lists the keys of the signals dict returned by ``step``."""

    signal_names: tuple[str, ...]

    def reset(self, estimate: Estimate) -> None:
        """Called once, with the first estimate, when the policy takes control."""

    def step(self, estimate: Estimate, t_s: float) -> tuple[AttitudeThrust, dict[str, float]]:
        """One control step. ``t_s``: vehicle time since the policy took control [s]."""
        ...

    def close(self) -> None:
        """Called once at the end (save learned weights etc.)."""
