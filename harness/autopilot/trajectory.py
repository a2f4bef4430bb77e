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
    """A jerk- and acceleration-limited reference point that travels to a target and stops on it.

    Each :meth:`step` aims the reference's velocity along the line to the target at
    ``min(cruise, sqrt(2 a d'))``, the braking curve (in its discrete-time form, ``d'`` the
    remaining distance less what the deceleration needs to build up at the jerk limit), turns its
    acceleration towards what reaching that velocity takes by at most ``jerk * dt``, within the
    acceleration limits, and moves the reference; it lands exactly on the target instead of
    stepping past it. The output is the reference position with its velocity and acceleration as
    the feed-forward, which the position controller tracks (PX4's auto modes smooth their
    trajectories the same way, with ``MPC_JERK_AUTO`` and ``MPC_ACC_HOR``).
    """

    def __init__(self) -> None:
        self.pos: tuple[float, float, float] | None = None
        self.vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.acc: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.arrived = False

    def reset(self, pos: tuple[float, float, float], vel=(0.0, 0.0, 0.0)) -> None:
        self.pos = (float(pos[0]), float(pos[1]), float(pos[2]))
        self.vel = (float(vel[0]), float(vel[1]), float(vel[2]))
        self.acc = (0.0, 0.0, 0.0)
        self.arrived = False

    def _stop_on(self, target: tuple[float, float, float]) -> TrajectorySetpoint:
        self.pos = (target[0], target[1], target[2])
        self.vel = self.acc = (0.0, 0.0, 0.0)
        self.arrived = True
        return TrajectorySetpoint(pos_ned_m=self.pos, vel_ned_mps=self.vel)

    def step(
        self,
        dt_s: float,
        target: tuple[float, float, float],
        speed_xy: float,
        speed_up: float,
        speed_down: float,
        acc_xy: float,
        acc_z: float,
        jerk: float = math.inf,
    ) -> TrajectorySetpoint:
        assert self.pos is not None, "reset() first"
        px, py, pz = self.pos
        dx, dy, dz = target[0] - px, target[1] - py, target[2] - pz
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        vx, vy, vz = self.vel
        if dist < 1e-4 and abs(vx) + abs(vy) + abs(vz) < 1e-3:
            return self._stop_on(target)
        ux, uy, uz = (dx / dist, dy / dist, dz / dist) if dist > 0 else (0.0, 0.0, 0.0)
        uh = math.hypot(ux, uy)
        vmax = math.inf
        amax = math.inf
        if uh > 1e-9:
            vmax = speed_xy / uh
            amax = acc_xy / uh
        if abs(uz) > 1e-9:
            vmax = min(vmax, (speed_up if uz < 0 else speed_down) / abs(uz))
            amax = min(amax, acc_z / abs(uz))
        if not math.isfinite(amax):
            amax = min(acc_xy, acc_z)
        # the braking curve of a discrete-time reference, started earlier by the distance the
        # deceleration takes to build up at the jerk limit
        along = vx * ux + vy * uy + vz * uz
        ramp = max(along, 0.0) * amax / jerk if math.isfinite(jerk) and jerk > 0 else 0.0
        d_eff = max(dist - ramp, 0.0)
        h = 0.5 * amax * dt_s
        speed = min(vmax, math.sqrt(2.0 * amax * d_eff + h * h) - h)
        wx, wy, wz = ux * speed, uy * speed, uz * speed
        if dt_s <= 0.0:
            return TrajectorySetpoint(pos_ned_m=self.pos, vel_ned_mps=self.vel)
        # the acceleration towards it: what reaches it this step, or, with a jerk limit, the
        # velocity-space braking curve sqrt(2 J |dv|) (so that the acceleration is back at 0
        # when the velocity arrives: no overshoot of the cruise speed)
        ex, ey, ez = wx - vx, wy - vy, wz - vz
        ax, ay, az = ex / dt_s, ey / dt_s, ez / dt_s
        if math.isfinite(jerk) and jerk > 0:
            en = math.sqrt(ex * ex + ey * ey + ez * ez)
            hj = 0.5 * jerk * dt_s
            a_cap = math.sqrt(2.0 * jerk * en + hj * hj) - hj
            an = math.sqrt(ax * ax + ay * ay + az * az)
            if an > a_cap:
                ax, ay, az = ax * a_cap / an, ay * a_cap / an, az * a_cap / an
        ah = math.hypot(ax, ay)
        if ah > acc_xy > 0.0:
            ax, ay = ax * acc_xy / ah, ay * acc_xy / ah
        az = max(-acc_z, min(acc_z, az))
        # ... reached from the last one at the jerk limit
        if math.isfinite(jerk) and jerk > 0:
            lim = jerk * dt_s
            bx, by, bz = self.acc
            jx, jy, jz = ax - bx, ay - by, az - bz
            jh = math.hypot(jx, jy)
            if jh > lim:
                jx, jy = jx * lim / jh, jy * lim / jh
            jz = max(-lim, min(lim, jz))
            ax, ay, az = bx + jx, by + jy, bz + jz
        vx, vy, vz = vx + ax * dt_s, vy + ay * dt_s, vz + az * dt_s
        nx, ny, nz = px + vx * dt_s, py + vy * dt_s, pz + vz * dt_s
        # stepped onto or past the target: stop there
        if (target[0] - nx) * ux + (target[1] - ny) * uy + (target[2] - nz) * uz <= 0.0:
            return self._stop_on(target)
        self.pos = (nx, ny, nz)
        self.vel = (vx, vy, vz)
        self.acc = (ax, ay, az)
        self.arrived = False
        return TrajectorySetpoint(pos_ned_m=self.pos, vel_ned_mps=self.vel, acc_ned_mps2=self.acc)
