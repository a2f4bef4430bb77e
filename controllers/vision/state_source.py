"""``--state-source vision``: the policy sees position, velocity and height from the camera.

:class:`VisionStateSource` sits between the MAVLink estimate builder and the policy (any policy:
it replaces fields of the :class:`~controllers.link.estimate.Estimate`, nothing else changes):

- attitude, body rates and the IMU acceleration stay the autopilot's (MAVLink ATTITUDE,
  HIGHRES_IMU); the attitude at each frame's capture time (from a short history) feeds the pose
  fusion;
- ``pos_ned_m`` = the vision CG position in the marker frame (north, east as in the layout; down
  = minus the height above the marker plane), ``agl_m`` = that height, ``vel_ned_mps`` = a
  per-axis Kalman filter (position + velocity) driven by the IMU acceleration and updated with
  each marker fix (latency-compensated to the step time) and, optionally, the optical-flow
  velocity. Nothing of the autopilot's position or velocity is used.
- before the first fix the estimate is "on the ground at the origin" (zeros); without a fix for
  ``lost_after_s`` the filter dead-reckons on the IMU with a weak zero-velocity prior; the
  session does not arm before the first fix (:attr:`ready`) and lands when there has been none
  for ``lost_land_s`` in flight (:meth:`problem`).

Per frame a row goes into the vision log (``--vision-log``; by default next to ``--log`` as
``*.vision.csv``): estimate, ground truth from the simulator's metadata when present, errors,
markers used, reprojection error, detection/solve cost.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np

from ..log import CsvLog
from .estimator import MarkerPoseEstimator, PoseFix, r_from_quat

LOG_COLUMNS = (
    "t_s", "capture_s", "seq", "ok", "n_markers", "reproj_px",
    "est_n_m", "est_e_m", "est_d_m", "est_agl_m", "yaw_vision_rad", "tilt_diff_deg",
    "truth_n_m", "truth_e_m", "truth_agl_m",
    "err_n_m", "err_e_m", "err_agl_m", "err_lateral_m",
    "flow_vn_mps", "flow_ve_mps", "flow_points", "truth_vn_mps", "truth_ve_mps",
    "kf_n_m", "kf_e_m", "kf_d_m", "kf_vn_mps", "kf_ve_mps", "kf_vd_mps",
    "detect_ms", "solve_ms", "reason",
)  # fmt: skip


class AxisKalman:
    """Constant-acceleration-input 2-state filter per axis (position, velocity), NED."""

    def __init__(self, accel_std: float = 0.6, accel_std_no_imu: float = 4.0) -> None:
        self.accel_std = accel_std
        self.accel_std_no_imu = accel_std_no_imu
        self.x = np.zeros((3, 2))  # per axis: p, v
        self.p = np.tile(np.diag([100.0, 10.0]), (3, 1, 1))
        self.t: float | None = None
        self.initialised = False

    def predict(self, t_s: float, accel: np.ndarray | None) -> None:
        if self.t is None:
            self.t = t_s
            return
        dt = t_s - self.t
        self.t = t_s
        if dt <= 0:
            return
        a = np.zeros(3) if accel is None else accel
        q_std = self.accel_std if accel is not None else self.accel_std_no_imu
        self.x[:, 0] += self.x[:, 1] * dt + 0.5 * a * dt * dt
        self.x[:, 1] += a * dt
        f = np.array([[1.0, dt], [0.0, 1.0]])
        g = np.array([0.5 * dt * dt, dt])
        q = np.outer(g, g) * q_std**2
        self.p = f @ self.p @ f.T + q

    def update_position(self, z: np.ndarray, std: np.ndarray) -> None:
        if not self.initialised:
            self.x[:, 0] = z
            self.x[:, 1] = 0.0
            self.p[:] = np.diag([1.0, 1.0])
            self.p[:, 0, 0] = std**2
            self.initialised = True
            return
        self._update(0, z, std)

    def update_velocity(self, z: np.ndarray, std: np.ndarray) -> None:
        if not self.initialised:
            return
        self._update(1, z, std)

    def _update(self, j: int, z: np.ndarray, std: np.ndarray) -> None:
        """Scalar Kalman update of state ``j`` (0 position, 1 velocity) on every axis."""
        for i in range(3):
            s = self.p[i, j, j] + std[i] ** 2
            k = self.p[i, :, j] / s
            self.x[i] += k * (z[i] - self.x[i, j])
            self.p[i] -= np.outer(k, self.p[i, j, :])


class VisionStateSource:
    """``update(estimate) -> estimate`` once per controller step; ``close()`` at the end."""

    def __init__(
        self,
        source,
        estimator: MarkerPoseEstimator,
        log_path: str | None = None,
        use_flow_velocity: bool | None = None,
        lost_after_s: float = 0.5,
        lost_land_s: float = 3.0,
    ) -> None:
        self.source = source
        self.estimator = estimator
        self.kf = AxisKalman()
        self.use_flow = estimator.config.flow if use_flow_velocity is None else use_flow_velocity
        self.lost_after_s = lost_after_s
        self.lost_land_s = lost_land_s
        self.lost_velocity_std_mps = 0.5
        self.log = CsvLog(log_path, list(LOG_COLUMNS)) if log_path else None
        self._att: deque[tuple[float, np.ndarray]] = deque(maxlen=64)
        self.last_fix_s = -math.inf
        self.frames = 0
        self.fixes = 0
        self.detect_s = 0.0
        self.solve_s = 0.0

    @property
    def ready(self) -> bool:
        """A first fix exists (the session does not arm before)."""
        return self.kf.initialised

    def problem(self, t_s: float) -> str | None:
        """Why the estimate can no longer be trusted (the session lands), or None."""
        if self.kf.initialised and t_s - self.last_fix_s > self.lost_land_s:
            return f"VISION: no marker fix for {t_s - self.last_fix_s:.1f} s"
        return None

    def _attitude_at(self, t_s: float) -> np.ndarray | None:
        if not self._att:
            return None
        best = min(self._att, key=lambda a: abs(a[0] - t_s))
        return r_from_quat(best[1])

    def update(self, est):
        t = est.time_s
        self._att.append((t, np.asarray(est.quat_wxyz, float)))
        accel = np.asarray(est.accel_ned_mps2, float) if est.accel_from_imu else None
        self.kf.predict(t, accel)
        for frame in self.source.frames_for_step(t, est.time_boot_ms):
            self.frames += 1
            fix = self.estimator.estimate(frame, self._attitude_at(frame.capture_s))
            self.detect_s += fix.detect_s
            self.solve_s += fix.solve_s
            if fix.ok:
                self.fixes += 1
                self.last_fix_s = t
                age = max(t - fix.capture_s, 0.0)
                z = fix.cg_m + self.kf.x[:, 1] * age if self.kf.initialised else fix.cg_m
                h = max(-float(fix.cg_m[2]), 0.05)
                std = np.array([0.004 + 0.006 * h, 0.004 + 0.006 * h, 0.003 + 0.004 * h])
                self.kf.update_position(z, std)
            if self.use_flow and fix.flow_vel_mps is not None:
                h = max(-float(self.kf.x[2, 0]), 0.05)
                self.kf.update_velocity(fix.flow_vel_mps, np.full(3, 0.05 + 0.05 * h))
            self._log(t, frame, fix)
        if self.kf.initialised and t - self.last_fix_s > self.lost_after_s:
            # no fix for a while (out of the field, too close to the ground between markers):
            # a weak zero-velocity prior keeps the dead reckoning from running away
            self.kf.update_velocity(np.zeros(3), np.full(3, self.lost_velocity_std_mps))
        if not self.kf.initialised:
            pos, vel = np.zeros(3), np.zeros(3)
        else:
            pos, vel = self.kf.x[:, 0].copy(), self.kf.x[:, 1].copy()
        return dataclasses.replace(
            est,
            pos_ned_m=pos,
            vel_ned_mps=vel,
            accel_ned_mps2=accel if accel is not None else np.zeros(3),
            agl_m=float(-pos[2]),
            agl_from_range=False,
        )

    def _log(self, t: float, frame, fix: PoseFix) -> None:
        if self.log is None:
            return
        nan = math.nan
        est = fix.cg_m if fix.cg_m is not None else np.full(3, nan)
        tr = frame.truth or {}
        tp = tr.get("pos_m", [nan, nan, nan])
        tagl = tr.get("agl_m", nan)
        tv = tr.get("vel_ned_mps", [nan, nan, nan])
        fv = fix.flow_vel_mps if fix.flow_vel_mps is not None else np.full(3, nan)
        en, ee, ea = est[0] - tp[0], est[1] - tp[1], -est[2] - tagl
        kx = self.kf.x
        self.log.write(
            [t, frame.capture_s, frame.seq, int(fix.ok), fix.n_markers, fix.reproj_px,
             est[0], est[1], est[2], -est[2], fix.yaw_vision_rad, fix.tilt_diff_deg,
             tp[0], tp[1], tagl, en, ee, ea, math.hypot(en, ee),
             fv[0], fv[1], fix.flow_points, tv[0], tv[1],
             kx[0, 0], kx[1, 0], kx[2, 0], kx[0, 1], kx[1, 1], kx[2, 1],
             fix.detect_s * 1e3, fix.solve_s * 1e3, fix.reason]
        )  # fmt: skip

    def summary(self) -> str:
        n = max(self.frames, 1)
        return (
            f"vision: {self.frames} frames, {self.fixes} fixes, detect "
            f"{1e3 * self.detect_s / n:.2f} ms + solve {1e3 * self.solve_s / n:.2f} ms per frame"
        )

    def close(self) -> None:
        if self.log is not None:
            self.log.close()
        self.source.close()
