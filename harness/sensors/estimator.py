"""The autopilot's state estimate (what PX4's EKF2 would publish), as truth plus estimation error.

We do not run an EKF: the estimate is the ground truth plus a first-order Gauss-Markov error per
axis (correlated over ``correlation_time_s``), which is what EKF output looks like to a
controller: smooth, slightly wrong, noisier in altitude than in attitude. ATTITUDE,
LOCAL_POSITION_NED and GLOBAL_POSITION_INT are encoded from this estimate; raw sensor messages
(HIGHRES_IMU, GPS_RAW_INT, DISTANCE_SENSOR, ALTITUDE) from the sensor models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.dynamics.frames import euler_to_quat, offset_lat_lon_deg
from harness.dynamics.state import VehicleState, replace_state


@dataclass(slots=True)
class EstimatorConfig:
    """Steady-state standard deviations of the estimation error per axis."""

    pos_horizontal_std_m: float = 0.01
    pos_vertical_std_m: float = 0.01
    vel_std_mps: float = 0.01
    attitude_std_rad: float = 0.002
    correlation_time_s: float = 0.5


def gauss_markov_step(
    value: np.ndarray, sigma: np.ndarray, dt_s: float, tc_s: float, noise: np.ndarray
) -> np.ndarray:
    """x <- phi x + sqrt(1 - phi^2) sigma w: stationary std ``sigma``, correlation time ``tc``."""
    phi = math.exp(-dt_s / tc_s) if tc_s > 0 else 0.0
    return phi * value + math.sqrt(1.0 - phi * phi) * sigma * noise


class EstimatorModel:
    """Error state: 9 Gauss-Markov processes (position NED, velocity NED, roll/pitch/yaw)."""

    def __init__(self, config: EstimatorConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self.error = np.zeros(9)
        self._last_t: float | None = None

    def _sigmas(self) -> tuple[float, ...]:
        c = self.config
        h, v, u, a = c.pos_horizontal_std_m, c.pos_vertical_std_m, c.vel_std_mps, c.attitude_std_rad
        return (h, h, v, u, u, u, a, a, a)

    def sample(self, truth: VehicleState) -> VehicleState:
        c = self.config
        dt = 0.0 if self._last_t is None else truth.time_s - self._last_t
        self._last_t = truth.time_s
        if dt <= 0.0:
            dt = 1.0 / 36.0
        sigmas = self._sigmas()
        if not any(sigmas):  # the noise-free case costs nothing
            self.error[:] = 0.0
            return truth
        self.error = gauss_markov_step(
            self.error, np.array(sigmas), dt, c.correlation_time_s, self._rng.standard_normal(9)
        )
        d_pos, d_vel, d_att = self.error[0:3], self.error[3:6], self.error[6:9]
        euler = truth.euler_rad + d_att
        lat, lon = offset_lat_lon_deg(truth.lat_deg, truth.lon_deg, d_pos[0], d_pos[1])
        return replace_state(
            truth,
            pos_ned_m=truth.pos_ned_m + d_pos,
            vel_ned_mps=truth.vel_ned_mps + d_vel,
            euler_rad=euler,
            quat_wxyz=euler_to_quat(*euler),
            agl_m=truth.agl_m - float(d_pos[2]),
            lat_deg=lat,
            lon_deg=lon,
            alt_msl_m=truth.alt_msl_m - float(d_pos[2]),
        )
