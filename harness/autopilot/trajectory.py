"""What a flight mode asks of the position controller, and the one trajectory generator the
autonomous modes share.

:class:`TrajectorySetpoint` is PX4's ``trajectory_setpoint``: NED position, velocity and
acceleration, each axis NaN when not controlled, plus yaw and yaw rate. :class:`Constraints` are
the mode's speed and tilt limits (PX4's ``vehicle_constraints``). :class:`StraightLine` moves a
reference point towards a target with a speed and acceleration limit and a braking curve that
stops on the target (what PX4's auto modes do with their jerk-limited smoothing, simplified to
an acceleration limit); everything on simulation time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

NAN = math.nan
_NAN3 = (NAN, NAN, NAN)


def finite3(v: tuple[float, float, float]) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


@dataclass(frozen=True, slots=True)
class TrajectorySetpoint:
    """A mode's demand for this tick (SI, NED). NaN on an axis: not controlled there. ``yaw_rad``
    NaN: keep the yaw the mode holds (or turn at ``yaw_rate_radps`` when that is finite)."""

    pos_ned_m: tuple[float, float, float] = _NAN3
    vel_ned_mps: tuple[float, float, float] = _NAN3
    acc_ned_mps2: tuple[float, float, float] = _NAN3
    yaw_rad: float = NAN
    yaw_rate_radps: float = NAN

    def valid(self) -> bool:
        """PX4's input check: every axis has a finite position, velocity or acceleration, and
        north/east come in pairs (a north position without an east one is meaningless)."""
        p, v, a = self.pos_ned_m, self.vel_ned_mps, self.acc_ned_mps2
        fin = math.isfinite
        for i in range(3):
            if not (fin(p[i]) or fin(v[i]) or fin(a[i])):
                return False
        return fin(p[0]) == fin(p[1]) and fin(v[0]) == fin(v[1]) and fin(a[0]) == fin(a[1])


@dataclass(frozen=True, slots=True)
class Constraints:
    """Limits a mode flies with: horizontal speed, climb and descent rate [m/s], tilt [rad]."""

    speed_xy_mps: float
    speed_up_mps: float
    speed_down_mps: float
    tilt_rad: float
    #: how fast the held yaw may turn towards a new yaw setpoint [rad/s] (PX4 MPC_YAWRAUTO_MAX)
    yaw_rate_radps: float = math.inf


def hold_at(
    pos: tuple[float, float, float], yaw_rad: float = NAN, vel=(0.0, 0.0, 0.0)
) -> TrajectorySetpoint:
    return TrajectorySetpoint(pos_ned_m=pos, vel_ned_mps=vel, yaw_rad=yaw_rad)


class StraightLine:
    """An acceleration-limited reference point that travels to a target and stops on it.

    Each :meth:`step` aims the reference's velocity along the line to the target at
    ``min(cruise, sqrt(2 a d))`` (``d`` the remaining distance: the braking curve, in its
    discrete-time form), changes it by
    at most the acceleration limits times ``dt``, and moves the reference; it lands exactly on
    the target instead of stepping past it. The output is the reference position with its
    velocity as the feed-forward, which the position controller tracks.
    """

    def __init__(self) -> None:
        self.pos: tuple[float, float, float] | None = None
        self.vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.arrived = False

    def reset(self, pos: tuple[float, float, float], vel=(0.0, 0.0, 0.0)) -> None:
        self.pos = (float(pos[0]), float(pos[1]), float(pos[2]))
        self.vel = (float(vel[0]), float(vel[1]), float(vel[2]))
        self.arrived = False

    def step(
        self,
        dt_s: float,
        target: tuple[float, float, float],
        speed_xy: float,
        speed_up: float,
        speed_down: float,
        acc_xy: float,
        acc_z: float,
    ) -> TrajectorySetpoint:
        assert self.pos is not None, "reset() first"
        px, py, pz = self.pos
        dx, dy, dz = target[0] - px, target[1] - py, target[2] - pz
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        vx, vy, vz = self.vel
        if dist < 1e-4:
            self.pos = (target[0], target[1], target[2])
            self.vel = (0.0, 0.0, 0.0)
            self.arrived = True
            return TrajectorySetpoint(pos_ned_m=self.pos, vel_ned_mps=self.vel)
        ux, uy, uz = dx / dist, dy / dist, dz / dist
        uh = math.hypot(ux, uy)
        vmax = math.inf
        amax = math.inf
        if uh > 1e-9:
            vmax = speed_xy / uh
            amax = acc_xy / uh
        if abs(uz) > 1e-9:
            vmax = min(vmax, (speed_up if uz < 0 else speed_down) / abs(uz))
            amax = min(amax, acc_z / abs(uz))
        # the braking curve of a discrete-time reference: it stops on the target decelerating
        # at most amax per step (the continuous sqrt(2 a d) would overshoot, then jump)
        h = 0.5 * amax * dt_s
        speed = min(vmax, math.sqrt(2.0 * amax * dist + h * h) - h)
        wx, wy, wz = ux * speed, uy * speed, uz * speed
        # change the velocity by at most the acceleration limits (horizontal, vertical)
        ex, ey, ez = wx - vx, wy - vy, wz - vz
        eh = math.hypot(ex, ey)
        lim_h = acc_xy * dt_s
        if eh > lim_h > 0.0:
            ex, ey = ex * lim_h / eh, ey * lim_h / eh
        lim_z = acc_z * dt_s
        ez = max(-lim_z, min(lim_z, ez))
        vx, vy, vz = vx + ex, vy + ey, vz + ez
        nx, ny, nz = px + vx * dt_s, py + vy * dt_s, pz + vz * dt_s
        # stepped onto or past the target: stop there
        if (target[0] - nx) * ux + (target[1] - ny) * uy + (target[2] - nz) * uz <= 0.0:
            self.pos = (target[0], target[1], target[2])
            self.vel = (0.0, 0.0, 0.0)
            self.arrived = True
        else:
            self.pos = (nx, ny, nz)
            self.vel = (vx, vy, vz)
            self.arrived = False
        return TrajectorySetpoint(pos_ned_m=self.pos, vel_ned_mps=self.vel)
