"""CrashDetector: latches a crash on a hard touch-down, a tip-over on the ground or a NaN state."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from harness.dynamics.state import VehicleState


@dataclass
class CrashLimits:
    max_touchdown_speed_mps: float = 3.0  # vertical speed (down) when a contact first touches
    max_ground_tilt_rad: float = math.radians(60.0)  # tilt while on the ground
    max_impact_speed_mps: float = 6.0  # total speed on first contact (sideways crash)


@dataclass
class CrashDetector:
    """``update(state) -> crashed``; ``crashed`` and ``reason`` latch until ``reset()``."""

    limits: CrashLimits = field(default_factory=CrashLimits)
    crashed: bool = False
    reason: str = ""
    crash_time_s: float = math.nan
    _was_on_ground: bool = True
    _prev_vel: np.ndarray | None = None

    def reset(self) -> None:
        self.crashed = False
        self.reason = ""
        self.crash_time_s = math.nan
        self._was_on_ground = True
        self._prev_vel = None

    def _latch(self, state: VehicleState, reason: str) -> bool:
        self.crashed = True
        self.reason = reason
        self.crash_time_s = state.time_s
        return True

    def update(self, state: VehicleState) -> bool:
        if self.crashed:
            return True
        lim = self.limits
        # One scalar sum is NaN/inf iff some element is: a single check in the common case
        # (plain float sums of .tolist(): numpy's reductions cost more than the 13 additions).
        total = (
            sum(state.pos_ned_m.tolist())
            + sum(state.vel_ned_mps.tolist())
            + sum(state.quat_wxyz.tolist())
            + sum(state.rates_frd_radps.tolist())
            + state.agl_m
        )
        if not math.isfinite(total):
            for name in ("pos_ned_m", "vel_ned_mps", "quat_wxyz", "rates_frd_radps"):
                if not np.all(np.isfinite(getattr(state, name))):
                    return self._latch(state, f"non-finite state ({name})")
            return self._latch(state, "non-finite state (agl_m)")
        vel = state.vel_ned_mps
        if state.on_ground:
            if not self._was_on_ground:
                # use the faster of this and the previous sample: contact forces may already
                # have braked the vehicle within the step in which it touched down
                v = vel if self._prev_vel is None else self._prev_vel
                vd = max(float(vel[2]), float(v[2]))
                speed = max(float(np.linalg.norm(vel)), float(np.linalg.norm(v)))
                if vd > lim.max_touchdown_speed_mps:
                    return self._latch(state, f"hard touch-down at {vd:.1f} m/s")
                if speed > lim.max_impact_speed_mps:
                    return self._latch(state, f"impact at {speed:.1f} m/s")
            _w, x, y, _z = state.quat_wxyz.tolist()
            cos_tilt = 1.0 - 2.0 * (x * x + y * y)  # body z . NED down
            tilt = math.acos(max(-1.0, min(1.0, cos_tilt)))
            if tilt > lim.max_ground_tilt_rad:
                return self._latch(
                    state, f"tipped over on the ground ({math.degrees(tilt):.0f} deg)"
                )
        self._was_on_ground = state.on_ground
        self._prev_vel = vel
        return False
