"""GPS receiver: fixes at its own rate, describing the state ``lag_s`` ago, with noise."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from harness.dynamics.frames import offset_lat_lon_deg
from harness.dynamics.state import VehicleState
from harness.sensors.readings import GpsReading


@dataclass(slots=True)
class GpsConfig:
    """Like ArduPilot's SIM_GPS_HZ / SIM_GPS_LAG_MS / SIM_GPS_NOISE."""

    rate_hz: float = 10.0
    lag_s: float = 0.1
    horizontal_noise_std_m: float = 0.3
    vertical_noise_std_m: float = 0.5
    velocity_noise_std_mps: float = 0.05
    satellites_visible: int = 12
    enabled: bool = True


class GpsModel:
    def __init__(self, config: GpsConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._history: deque[VehicleState] = deque(maxlen=256)
        self._next_fix_s = 0.0

    def sample(self, state: VehicleState) -> GpsReading | None:
        """Return a fix when one is due at ``state.time_s``, else ``None``."""
        self._history.append(state)
        c = self.config
        if not c.enabled or state.time_s + 1e-9 < self._next_fix_s:
            return None
        self._next_fix_s += 1.0 / c.rate_hz
        if self._next_fix_s <= state.time_s:  # rate changed or a long gap: do not burst
            self._next_fix_s = state.time_s + 1.0 / c.rate_hz
        old = self._delayed(state.time_s - c.lag_s)
        rng = self._rng
        d_north, d_east = rng.normal(0.0, c.horizontal_noise_std_m, 2)
        d_up = rng.normal(0.0, c.vertical_noise_std_m)
        lat_deg, lon_deg = offset_lat_lon_deg(old.lat_deg, old.lon_deg, d_north, d_east)
        vel = old.vel_ned_mps + rng.normal(0.0, c.velocity_noise_std_mps, 3)
        return GpsReading(
            time_s=old.time_s,
            lat_deg=lat_deg,
            lon_deg=lon_deg,
            alt_msl_m=old.alt_msl_m + float(d_up),
            vel_ned_mps=vel,
            eph_m=max(c.horizontal_noise_std_m, 0.01),
            epv_m=max(c.vertical_noise_std_m, 0.01),
            fix_type=3,
            satellites_visible=c.satellites_visible,
        )

    def _delayed(self, t_s: float) -> VehicleState:
        for old in reversed(self._history):
            if old.time_s <= t_s + 1e-9:
                return old
        return self._history[0]
