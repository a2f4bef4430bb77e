"""The Policy protocol: what a ``fly`` subcommand plugs into the link layer.

A policy is stepped once per vehicle state sample (vehicle time) while the vehicle is in the
external attitude-control mode (PX4 OFFBOARD). It returns the inner-loop setpoint and a dict of
internal signals that go into the controller CSV log (names fixed up front in ``signal_names``).

A policy may also define ``set_thrust_model(model: ThrustModel) -> None``: the session calls it
once before ``reset`` with what the autopilot reported about its thrust (hover thrust, dead band),
because ``thrust_norm`` means different forces on different vehicles (PX4 SIH hovers near 0.5,
ArduCopter SITL near 0.4, our F450 at 0.63 above a 0.40 dead band).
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


@dataclass(frozen=True, slots=True)
class ThrustModel:
    """What SET_ATTITUDE_TARGET ``thrust_norm`` does on this vehicle, linear around hover.

    ``hover_norm``: the command that hovers (PX4 ``MPC_THR_HOVER``, ArduPilot
    ``MOT_THST_HOVER``); ``idle_norm``: the dead-band edge, at or below which the props give no
    lift (``SIM_THR_DEADBAND`` of our simulator; 0 where the autopilot maps thrust itself, as
    PX4 and ArduPilot do). Lift is taken as proportional to ``thrust_norm - idle_norm``, so one
    m/s^2 costs ``(hover_norm - idle_norm) / g``. ``source`` says where the numbers came from.
    """

    hover_norm: float
    idle_norm: float = 0.0
    source: str = "built-in"

    def __post_init__(self) -> None:
        if not (0.0 <= self.idle_norm < self.hover_norm <= 1.0):
            raise ValueError(
                f"thrust model needs 0 <= idle ({self.idle_norm}) < hover ({self.hover_norm}) <= 1"
            )

    def same_numbers(self, other: ThrustModel) -> bool:
        return self.hover_norm == other.hover_norm and self.idle_norm == other.idle_norm

    def from_model(self, thrust_norm: float, model: ThrustModel) -> float:
        """The command on this vehicle that gives the lift ``thrust_norm`` gives on ``model``
        (relative to hover), e.g. a learner's output in our airframe's units on PX4."""
        if self.same_numbers(model):
            return thrust_norm  # exactly: a run on the reference airframe keeps its bytes
        scale = (self.hover_norm - self.idle_norm) / (model.hover_norm - model.idle_norm)
        out = self.idle_norm + (thrust_norm - model.idle_norm) * scale
        return 0.0 if out < 0.0 else 1.0 if out > 1.0 else out


#: Our JSBSim F450 (aircraft/README.md): dead band up to 0.40, hover 0.627 out of ground effect.
#: The policies' built-in numbers, used when the autopilot reports none.
REFERENCE_THRUST = ThrustModel(hover_norm=0.63, idle_norm=0.40, source="the F450 model's numbers")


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
