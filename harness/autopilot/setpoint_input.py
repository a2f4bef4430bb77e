"""Setpoint input of the commander: SET_ATTITUDE_TARGET and MANUAL_CONTROL, validated,
clamped and stored (an accepted attitude setpoint refreshes the offboard signal).

A mixin of :class:`~harness.autopilot.commander.Commander`; split off because it is the
per-tick hot path, apart from the mode and arming rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from harness.autopilot.mav_constants import (
    MAX_ROLLPITCH_RATE_RADPS,
    MAX_YAW_RATE_RADPS,
    TM_ATTITUDE_IGNORE,
    TM_PITCH_RATE_IGNORE,
    TM_ROLL_RATE_IGNORE,
    TM_THROTTLE_IGNORE,
    TM_YAW_RATE_IGNORE,
)
from harness.dynamics.frames import euler_from_quat
from harness.dynamics.state import AttitudeMode, InnerLoopCommand, YawMode, fast_constructor


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """SET_ATTITUDE_TARGET content (MAVLink units: quaternion w,x,y,z; thrust 0..1; rad/s)."""

    quat_wxyz: tuple[float, float, float, float]
    body_rates_frd_radps: tuple[float, float, float]
    thrust_norm: float
    type_mask: int = 0
    time_boot_ms: int = 0


@dataclass(frozen=True, slots=True)
class ManualSetpoint:
    """MANUAL_CONTROL content normalised: x pitch, y roll, r yaw in [-1, 1], z throttle in [0, 1].

    ``x``: stick forward positive (nose down); ``y``: right positive; ``r``: yaw right positive.
    Axes the sender marked invalid (INT16_MAX) arrive as 0 (z as 0.5).
    """

    x: float
    y: float
    z: float
    r: float


def _finite(*values: float) -> bool:
    """Every value is finite (``map`` in C, no generator: this runs twice per control tick)."""
    return all(map(math.isfinite, values))


#: (type_mask bit, limit) of the body rates roll, pitch, yaw in SET_ATTITUDE_TARGET
_RATE_AXES = (
    (TM_ROLL_RATE_IGNORE, MAX_ROLLPITCH_RATE_RADPS),
    (TM_PITCH_RATE_IGNORE, MAX_ROLLPITCH_RATE_RADPS),
    (TM_YAW_RATE_IGNORE, MAX_YAW_RATE_RADPS),
)


#: every body rate ignored (what ``fly`` sends: attitude + thrust): the rate loop has no work
_ALL_RATES_IGNORE = TM_ROLL_RATE_IGNORE | TM_PITCH_RATE_IGNORE | TM_YAW_RATE_IGNORE


#: InnerLoopCommand by position, all nine fields (its frozen __init__ costs 2x; once a tick)
_new_command = fast_constructor(InnerLoopCommand)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class SetpointInput:
    """``handle_setpoint`` (mixin of :class:`~harness.autopilot.commander.Commander`)."""

    def handle_setpoint(self, now_s: float, setpoint: AttitudeSetpoint | ManualSetpoint) -> bool:
        """Validate and store a setpoint; accepted attitude setpoints refresh the offboard signal.

        Non-finite fields or a degenerate quaternion: rejected (counted, no signal refresh).
        Thrust outside [0, 1] and rates beyond PX4's rate limits: clamped (counted).
        """
        if isinstance(setpoint, ManualSetpoint):
            return self._handle_manual(now_s, setpoint)
        sp = setpoint
        tm = int(sp.type_mask)
        w, x, y, z = sp.quat_wxyz
        rr, pr, yr = sp.body_rates_frd_radps
        use_att = not (tm & TM_ATTITUDE_IGNORE)
        use_thr = not (tm & TM_THROTTLE_IGNORE)
        clamped = False
        if use_att:
            if not _finite(w, x, y, z):
                self.stats.setpoints_rejected += 1
                return False
            n = math.sqrt(w * w + x * x + y * y + z * z)
            tol = self.conventions.quaternion_tolerance
            if n < 0.5 or n > 2.0 or (tol is not None and abs(n - 1.0) > tol):
                self.stats.setpoints_rejected += 1
                return False
            w, x, y, z = w / n, x / n, y / n, z / n
        rates = [0.0, 0.0, 0.0]
        # no rate loop when every rate is ignored (what fly sends); zip stops at the empty axes
        rate_axes = () if tm & _ALL_RATES_IGNORE == _ALL_RATES_IGNORE else _RATE_AXES
        for i, ((bit, lim), val) in enumerate(zip(rate_axes, (rr, pr, yr), strict=False)):
            if tm & bit:
                continue
            if not math.isfinite(val):
                self.stats.setpoints_rejected += 1
                return False
            if abs(val) > lim:
                clamped = True
                val = _clamp(val, -lim, lim)
            rates[i] = val
        thrust = self._offboard_thrust
        if use_thr:
            thrust = sp.thrust_norm
            if not math.isfinite(thrust):
                self.stats.setpoints_rejected += 1
                return False
            if thrust < 0.0 or thrust > 1.0:
                clamped = True
                thrust = _clamp(thrust, 0.0, 1.0)
        if use_att:
            roll, pitch, yaw = euler_from_quat(w, x, y, z)
            # roll, pitch, yaw, yaw rate, thrust, yaw mode, attitude mode, roll/pitch rate
            cmd = _new_command(
                roll, pitch, yaw, rates[2], thrust, YawMode.ANGLE, AttitudeMode.ANGLE, 0.0, 0.0
            )
        else:
            cmd = _new_command(
                0.0, 0.0, 0.0, rates[2], thrust, YawMode.RATE, AttitudeMode.BODY_RATE, rates[0],
                rates[1],
            )  # fmt: skip
        if clamped:
            self.stats.setpoints_clamped += 1
        self.stats.setpoints_accepted += 1
        self._offboard_thrust = thrust
        self._offboard_cmd = cmd
        self.last_setpoint_s = now_s
        if self._offboard_trajectory:
            self._use_trajectory_setpoints(False)
        return True

    def _handle_manual(self, now_s: float, sp: ManualSetpoint) -> bool:
        vals = (sp.x, sp.y, sp.z, sp.r)
        if not _finite(*vals):
            self.stats.setpoints_rejected += 1
            return False
        x, y, r = (_clamp(v, -1.0, 1.0) for v in (sp.x, sp.y, sp.r))
        z = _clamp(sp.z, 0.0, 1.0)
        if (x, y, z, r) != vals:
            self.stats.manual_clamped += 1
        self._manual = ManualSetpoint(x, y, z, r)
        self.last_manual_s = now_s
        self.stats.manual_accepted += 1
        return True
