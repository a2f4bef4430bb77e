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

from harness.dynamics.frames import offset_lat_lon_deg, quat_from_euler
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
    phi, gain = _gauss_markov_coefficients(dt_s, tc_s)
    return phi * value + gain * sigma * noise


def _gauss_markov_coefficients(dt_s: float, tc_s: float) -> tuple[float, float]:
    """``phi`` and ``sqrt(1 - phi^2)`` of :func:`gauss_markov_step`."""
    phi = math.exp(-dt_s / tc_s) if tc_s > 0 else 0.0
    return phi, math.sqrt(1.0 - phi * phi)


class EstimatorModel:
    """Error state: 9 Gauss-Markov processes (position NED, velocity NED, roll/pitch/yaw).

    Speed: the error lives in plain floats and the estimate's vectors are built in one array
    (handed out as views, like :meth:`QuadrotorFdm.state`): nine-element numpy arithmetic costs
    more in call overhead than it computes. The arithmetic is :func:`gauss_markov_step`'s, term
    for term in the same order, so the values are bit for bit the same.
    """

    def __init__(self, config: EstimatorConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._error: list[float] = [0.0] * 9
        self._last_t: float | None = None
        self._coef_key: tuple | None = None  # (dt, correlation time, sigmas) of _coef
        self._coef: tuple[float, list[float]] = (0.0, [])  # phi, gain * sigma per element

    @property
    def error(self) -> np.ndarray:
        """The current estimation error (position NED, velocity NED, roll/pitch/yaw), (9,)."""
        return np.array(self._error)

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
            self._error = [0.0] * 9
            return truth
        key = (dt, c.correlation_time_s, sigmas)
        if key != self._coef_key:  # dt is the tick: computed once per run, not per tick
            phi, gain = _gauss_markov_coefficients(dt, c.correlation_time_s)
            # gain * s * w is (gain * s) * w: the products per element are the same bits
            self._coef_key, self._coef = key, (phi, [gain * s for s in sigmas])
        phi, gains = self._coef
        noise = self._rng.standard_normal(9).tolist()
        self._error = err = [
            phi * e + g * w for e, g, w in zip(self._error, gains, noise, strict=True)
        ]
        dn, de, dd, dvn, dve, dvd, droll, dpitch, dyaw = err
        pn, pe, pd = truth.pos_ned_m.tolist()
        vn, ve, vd = truth.vel_ned_mps.tolist()
        roll, pitch, yaw = truth.euler_rad.tolist()
        roll, pitch, yaw = roll + droll, pitch + dpitch, yaw + dyaw
        lat, lon = offset_lat_lon_deg(truth.lat_deg, truth.lon_deg, dn, de)
        v = np.array(
            (
                pn + dn, pe + de, pd + dd,
                vn + dvn, ve + dve, vd + dvd,
                roll, pitch, yaw,
                *quat_from_euler(roll, pitch, yaw),
            )
        )  # fmt: skip
        return replace_state(
            truth,
            pos_ned_m=v[0:3],
            vel_ned_mps=v[3:6],
            euler_rad=v[6:9],
            quat_wxyz=v[9:13],
            agl_m=truth.agl_m - dd,
            lat_deg=lat,
            lon_deg=lon,
            alt_msl_m=truth.alt_msl_m - dd,
        )
