"""GPS, barometer and compass failures as the autopilot's estimator lives them: the raw sensor
is off, stuck or wrong, and the estimate (LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE)
degrades the way EKF2 / ArduPilot's EKF3 degrade, with the validity flags of
:class:`~harness.autopilot.estimator_status.EstimatorStatus` that the telemetry and the
failsafes read.

Started by MAV_CMD_INJECT_FAILURE, a scenario's ``failure`` event or ArduPilot's SIM_GPS_DISABLE
/ SIM_BARO_DISABLE / SIM_MAG1_FAIL (:mod:`harness.events.failure_injection`); the generic
``sensor_*`` scenario events perturb raw readings only and leave the estimate alone.

- GPS off: no fixes (GPS_RAW_INT reports no fix, SYS_STATUS GPS unhealthy). The estimate dead
  reckons: a seeded constant acceleration error (std :data:`DEAD_RECKON_ACC_STD_MPS2` per
  horizontal axis) integrates into velocity and position error; after EKF2_NOAID_TOUT the
  horizontal position is invalid, the estimate holds where it was with zero horizontal velocity
  (EKF2's fake-position fusion), no global position is published. LOCAL_POSITION_NED keeps
  coming (unlike PX4, whose stream needs ``xy_valid``): it is the lockstep clock.
- GPS stuck / wrong: the receiver repeats its first fix / reports it 50 m north and 50 m east.
  The estimate fuses it like EKF2: an innovation inside the gate (5 sigma of 0.5 m) pulls the
  horizontal error towards the GPS with a 1 s time constant; one outside is rejected, and after
  :data:`RESET_TIMEOUT_S` of rejections the estimate resets onto the GPS (the jump a position
  controller then flies).
- Baro off: height falls back to the GPS altitude (fused the same way, 2 s); without GPS too it
  dead reckons. Baro stuck / wrong (+20 m): fused with EKF2's baro gate (5 x 3.5 m), reset after
  :data:`RESET_TIMEOUT_S`.
- Compass off: SYS_STATUS MAG unhealthy, no mag fields in HIGHRES_IMU; the heading drifts at a
  seeded gyro-bias rate (std 0.1 deg/s). Compass stuck: the heading is held at its value when
  the compass stuck (it converges there with a 5 s time constant) while the vehicle turns.

On ``ok`` (the failure ends) the estimate resets onto the healthy sensors at once (EKF2's
reset to GPS / baro on recovery) and every flag is valid again.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from harness.dynamics.frames import EARTH_RADIUS_M, offset_lat_lon_deg, quat_from_euler
from harness.dynamics.state import VehicleState, replace_state
from harness.events.channels import PA_PER_M
from harness.events.injections import Injection

RESET_TIMEOUT_S = 7.0  # EKF2 reset_timeout_max: rejected this long -> reset onto the sensor
GPS_GATE_M = 5.0 * 0.5  # EKF2_GPS_P_GATE (sigma) x EKF2_GPS_P_NOISE [m]
BARO_GATE_M = 5.0 * 3.5  # EKF2_BARO_GATE x EKF2_BARO_NOISE [m]
GPS_TC_S, BARO_TC_S, MAG_TC_S = 1.0, 2.0, 5.0
WRONG_GPS_OFFSET_M = 50.0  # north and east
WRONG_BARO_OFFSET_M = 20.0
DEAD_RECKON_ACC_STD_MPS2 = 0.05
MAG_DRIFT_STD_RADPS = math.radians(0.1)
GPS_STALE_S = 1.0  # the baro's GPS-height fallback needs a fix this recent


class Fusion:
    """One estimate quantity (n axes) fusing a faulty measurement: the estimate's error moves
    towards the measurement's error inside the gate, rejected outside, reset after
    :data:`RESET_TIMEOUT_S` of rejections (module docstring)."""

    def __init__(self, n: int, gate_m: float, tc_s: float) -> None:
        self.error = [0.0] * n
        self.gate_m = gate_m
        self.tc_s = tc_s
        self._rejected_since: float | None = None

    def step(self, now_s: float, dt_s: float, meas_error: list[float]) -> bool:
        """Fuse one measurement; returns True when the estimate was reset onto it."""
        innov = [m - e for m, e in zip(meas_error, self.error, strict=True)]
        if math.sqrt(sum(i * i for i in innov)) <= self.gate_m:
            k = 1.0 - math.exp(-max(dt_s, 0.0) / self.tc_s)
            self.error = [e + k * i for e, i in zip(self.error, innov, strict=True)]
            self._rejected_since = None
            return False
        if self._rejected_since is None:
            self._rejected_since = now_s
        elif now_s - self._rejected_since >= RESET_TIMEOUT_S - 1e-9:
            self.error = list(meas_error)
            self._rejected_since = None
            return True
        return False


def shifted(
    est: VehicleState,
    dn: float = 0.0,
    de: float = 0.0,
    dd: float = 0.0,
    dvn: float = 0.0,
    dve: float = 0.0,
    dyaw: float = 0.0,
) -> VehicleState:
    """``est`` with its position moved by (dn, de, dd) [m, NED], its horizontal velocity by
    (dvn, dve) and its yaw by ``dyaw`` [rad]; geodetic position, height and quaternion kept
    consistent."""
    pos = est.pos_ned_m + np.array((dn, de, dd))
    out = {"pos_ned_m": pos, "agl_m": est.agl_m - dd, "alt_msl_m": est.alt_msl_m - dd}
    if dn or de:
        out["lat_deg"], out["lon_deg"] = offset_lat_lon_deg(est.lat_deg, est.lon_deg, dn, de)
    if dvn or dve:
        out["vel_ned_mps"] = est.vel_ned_mps + np.array((dvn, dve, 0.0))
    if dyaw:
        roll, pitch, yaw = est.euler_rad.tolist()
        yaw = math.atan2(math.sin(yaw + dyaw), math.cos(yaw + dyaw))
        out["euler_rad"] = np.array((roll, pitch, yaw))
        out["quat_wxyz"] = np.array(quat_from_euler(roll, pitch, yaw))
    return replace_state(est, **out)


def _north_east_of(reading, est: VehicleState) -> list[float]:
    """Where a GPS fix is relative to the estimate [m north, m east]."""
    dn = math.radians(reading.lat_deg - est.lat_deg) * EARTH_RADIUS_M
    coslat = max(math.cos(math.radians(est.lat_deg)), 1e-6)
    de = math.radians(reading.lon_deg - est.lon_deg) * EARTH_RADIUS_M * coslat
    return [dn, de]


class _NavFailure(Injection):
    """Common parts: the failure kind, the vehicle's estimator status, sim-time steps."""

    uses_readings = True
    uses_estimate = True
    unit = "?"

    def __init__(self, engine, params, rng, kind: str) -> None:
        super().__init__(engine, params, rng)
        self.kind = kind
        self._last_t: float | None = None

    @property
    def status(self):
        return self.engine.vehicle.estimator_status

    def _dt(self, now_s: float) -> float:
        dt = 0.0 if self._last_t is None else max(0.0, now_s - self._last_t)
        self._last_t = now_s
        return dt

    def _mark(self, text: str) -> None:
        self.engine._marks.append(text)


class GpsFailure(_NavFailure):
    """GPS off / stuck / wrong (module docstring)."""

    unit = "gps"

    def start(self, now_s):
        self.t0_s = now_s
        self.meas = None  # the (faulty) fix of this tick, None when none arrived
        self.stuck = None
        self.acc_err = self.rng.normal(0.0, DEAD_RECKON_ACC_STD_MPS2, 2).tolist()
        self.vel_err = [0.0, 0.0]
        self.pos_err = [0.0, 0.0]
        self.held: tuple[float, float] | None = None
        self.fusion = Fusion(2, GPS_GATE_M, GPS_TC_S)
        self._last_fix_s: float | None = None

    def end(self, now_s):
        if self.held is not None:
            self._mark("estimate:xy_valid")
        self.status.xy_valid = self.status.global_valid = True

    def readings(self, now_s, r):
        g = r.gps
        self.meas = None
        if g is None:
            return r
        if self.kind == "off":
            return dataclasses.replace(r, gps=None)
        if self.kind == "stuck":
            if self.stuck is None:
                self.stuck = g
            g = dataclasses.replace(self.stuck, time_s=g.time_s)
        else:  # wrong
            lat, lon = offset_lat_lon_deg(g.lat_deg, g.lon_deg, WRONG_GPS_OFFSET_M,
                                          WRONG_GPS_OFFSET_M)  # fmt: skip
            g = dataclasses.replace(g, lat_deg=lat, lon_deg=lon)
        self.meas = g
        return dataclasses.replace(r, gps=g)

    def estimate(self, now_s, est):
        dt = self._dt(now_s)
        if self.kind != "off":
            if self.meas is not None:
                dt_fix = 0.0 if self._last_fix_s is None else now_s - self._last_fix_s
                self._last_fix_s = now_s
                if self.fusion.step(now_s, dt_fix, _north_east_of(self.meas, est)):
                    self._mark("estimate:reset_to_gps")
            dn, de = self.fusion.error
            return shifted(est, dn, de)
        noaid_s = self.engine._param("EKF2_NOAID_TOUT", 5e6) * 1e-6
        if now_s - self.t0_s < noaid_s - 1e-9:  # dead reckoning on the IMU
            for i in range(2):
                self.vel_err[i] += self.acc_err[i] * dt
                self.pos_err[i] += self.vel_err[i] * dt
            return shifted(est, *self.pos_err, 0.0, *self.vel_err)
        if self.held is None:  # EKF2 gives up: fake position fusion where it was
            p = est.pos_ned_m
            self.held = (float(p[0]) + self.pos_err[0], float(p[1]) + self.pos_err[1])
            self.status.xy_valid = self.status.global_valid = False
            self._mark("estimate:xy_invalid")
        p, v = est.pos_ned_m, est.vel_ned_mps
        return shifted(est, self.held[0] - float(p[0]), self.held[1] - float(p[1]), 0.0,
                       -float(v[0]), -float(v[1]))  # fmt: skip


class BaroFailure(_NavFailure):
    """Barometer off / stuck / wrong (module docstring)."""

    unit = "baro"

    def start(self, now_s):
        self.meas = None
        self.stuck = None
        self.fusion = Fusion(1, BARO_GATE_M, BARO_TC_S)
        self.gps_fusion = Fusion(1, math.inf, BARO_TC_S)
        self.acc_err = float(self.rng.normal(0.0, DEAD_RECKON_ACC_STD_MPS2))
        self.vel_err = 0.0
        self._gps_s: float | None = None
        self._last_meas_s: float | None = None

    def readings(self, now_s, r):
        b = r.baro
        self.meas = None
        if b is None:
            return r
        if self.kind == "off":
            return dataclasses.replace(r, baro=None)
        if self.kind == "stuck":
            if self.stuck is None:
                self.stuck = b
            b = dataclasses.replace(self.stuck, time_s=b.time_s)
        else:  # wrong
            dp_pa = WRONG_BARO_OFFSET_M * PA_PER_M
            b = dataclasses.replace(b, alt_m=b.alt_m + WRONG_BARO_OFFSET_M,
                                    pressure_pa=b.pressure_pa - dp_pa)  # fmt: skip
        self.meas = b
        return dataclasses.replace(r, baro=b)

    def estimate(self, now_s, est):
        dt = self._dt(now_s)
        alt = -float(est.pos_ned_m[2])
        if self.kind != "off":
            if self.meas is not None:
                dt_m = 0.0 if self._last_meas_s is None else now_s - self._last_meas_s
                self._last_meas_s = now_s
                if self.fusion.step(now_s, dt_m, [self.meas.alt_m - alt]):
                    self._mark("estimate:reset_to_baro")
            return shifted(est, dd=-self.fusion.error[0])
        # baro off: GPS height (the fix every injection let through), or dead reckoning
        gps = self.engine.readings_out.gps if self.engine.readings_out is not None else None
        if gps is not None:
            dt_fix = 0.0 if self._gps_s is None else now_s - self._gps_s
            self._gps_s = now_s
            self.gps_fusion.step(now_s, dt_fix, [gps.alt_msl_m - est.alt_msl_m])
        if self._gps_s is not None and now_s - self._gps_s <= GPS_STALE_S:
            self.vel_err = 0.0
        else:
            self.vel_err += self.acc_err * dt
            self.gps_fusion.error[0] += self.vel_err * dt
        return shifted(est, dd=-self.gps_fusion.error[0])


class MagFailure(_NavFailure):
    """Compass off / stuck (module docstring)."""

    unit = "mag"

    def start(self, now_s):
        self.rate = float(self.rng.normal(0.0, MAG_DRIFT_STD_RADPS))
        self.yaw_err = 0.0
        self.stuck_yaw: float | None = None
        if self.kind == "off":
            self.status.mag_healthy = False

    def end(self, now_s):
        self.status.mag_healthy = True

    def estimate(self, now_s, est):
        dt = self._dt(now_s)
        yaw = float(est.euler_rad[2])
        if self.kind == "off":
            self.yaw_err += self.rate * dt
        else:  # stuck: the heading converges on the yaw the compass stuck at
            if self.stuck_yaw is None:
                self.stuck_yaw = yaw
            target = math.atan2(math.sin(self.stuck_yaw - yaw), math.cos(self.stuck_yaw - yaw))
            k = 1.0 - math.exp(-dt / MAG_TC_S)
            diff = math.atan2(math.sin(target - self.yaw_err), math.cos(target - self.yaw_err))
            self.yaw_err += k * diff
        return shifted(est, dyaw=self.yaw_err)


NAV_FAILURES: dict[str, type[_NavFailure]] = {
    "gps": GpsFailure,
    "baro": BaroFailure,
    "mag": MagFailure,
}
