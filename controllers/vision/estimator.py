"""Marker-based pose: ArUco detection, PnP with the known layout, fusion with the AHRS attitude.

Per frame (:meth:`MarkerPoseEstimator.estimate`):

1. detect markers (``cv2.aruco.ArucoDetector``, dictionary cut to the layout's ids, sub-pixel
   corners); keep ids of the layout; 4 correspondences per marker (all markers in one solve);
2. ``solvePnP`` (IPPE, planar) + Levenberg-Marquardt refinement -> camera rotation and centre in
   the marker frame, reprojection RMS;
3. attitude fusion (``attitude``): ``pnp`` keeps the vision rotation; ``mavlink`` uses the
   autopilot's attitude at the capture time; ``fused`` (default) takes roll and pitch from the
   autopilot (the AHRS is better at tilt than a small camera, and a tilt error of 1 deg is 3.5 cm
   of lateral error at 2 m) and yaw from the markers (the AHRS heading drifts; the markers define
   north). With a given rotation the camera centre is *linear* in the rays: the point closest to
   all corner rays, weighted by the inverse squared depth (~ pixel error);
4. CG = camera centre - R_m_body @ mount offset.

Optical flow (``flow=True``): Lucas-Kanade on corners tracked from the previous frame; every
tracked ground point gives the camera displacement between the frames from the two rays, the
known attitudes and the height (ground plane D = 0): a velocity measurement that does not need a
marker in view at the previous frame's position.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cv2
import numpy as np

from link_protocol.frames import dcm_rows

from .layout import MarkerLayout
from .sources import CameraModel, Frame


def euler_from_r(r: np.ndarray) -> tuple[float, float, float]:
    """ZYX roll, pitch, yaw of a body -> NED rotation matrix."""
    roll = math.atan2(r[2, 1], r[2, 2])
    pitch = -math.asin(max(-1.0, min(1.0, r[2, 0])))
    yaw = math.atan2(r[1, 0], r[0, 0])
    return roll, pitch, yaw


def r_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
            [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
            [-sp, sr * cp, cr * cp],
        ]
    )


def r_from_quat(q) -> np.ndarray:
    """Body -> NED rotation matrix of the quaternion (w, x, y, z): the wire's convention."""
    return np.array(dcm_rows(q))


@dataclass(frozen=True)
class VisionConfig:
    attitude: str = "fused"  # fused | mavlink | pnp
    max_reproj_px: float = 3.0  # reject a PnP solution above this RMS [px] ...
    max_reproj_rel: float = 0.04  # ... or this fraction of the mean marker side (close range)
    flow: bool = False
    flow_max_corners: int = 80
    adaptive_win_px: int = 7
    min_perimeter_rate: float = 0.05

    def __post_init__(self) -> None:
        if self.attitude not in ("fused", "mavlink", "pnp"):
            raise ValueError(f"vision attitude must be fused, mavlink or pnp, got {self.attitude}")


@dataclass
class PoseFix:
    """One frame's result. Positions in the marker frame (NED axes, ground D = 0) [m]."""

    capture_s: float
    ok: bool
    n_markers: int = 0
    camera_m: np.ndarray | None = None
    cg_m: np.ndarray | None = None
    r_m_body: np.ndarray | None = None
    yaw_vision_rad: float = math.nan
    tilt_diff_deg: float = math.nan  # vision vs autopilot tilt
    reproj_px: float = math.nan
    flow_vel_mps: np.ndarray | None = None
    flow_points: int = 0
    detect_s: float = 0.0
    solve_s: float = 0.0
    reason: str = ""


class MarkerPoseEstimator:
    def __init__(self, layout: MarkerLayout, config: VisionConfig | None = None) -> None:
        self.layout = layout
        self.config = config or VisionConfig()
        p = cv2.aruco.DetectorParameters()
        p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        p.adaptiveThreshWinSizeMin = self.config.adaptive_win_px
        p.adaptiveThreshWinSizeMax = self.config.adaptive_win_px
        p.minMarkerPerimeterRate = self.config.min_perimeter_rate
        self.detector = cv2.aruco.ArucoDetector(layout.dictionary(), p)
        self._index = layout.index_of()
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray] | None = None

    def detect(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 4, 2) corners and (N,) layout indices of the markers of the layout in the image."""
        corners, ids, _ = self.detector.detectMarkers(image)
        if ids is None:
            return np.zeros((0, 4, 2)), np.zeros(0, int)
        pairs = zip(corners, ids.ravel(), strict=True)
        keep = [(c.reshape(4, 2), self._index[int(i)]) for c, i in pairs if int(i) in self._index]
        if not keep:
            return np.zeros((0, 4, 2)), np.zeros(0, int)
        return np.stack([k[0] for k in keep]), np.array([k[1] for k in keep])

    @staticmethod
    def _normalised(cam: CameraModel, px: np.ndarray) -> np.ndarray:
        """Pixel -> normalised image coordinates (undistorted), (N, 2)."""
        if not np.any(cam.dist):
            k = cam.k
            return np.stack([(px[:, 0] - k[0, 2]) / k[0, 0], (px[:, 1] - k[1, 2]) / k[1, 1]], 1)
        pts = cv2.undistortPoints(px.reshape(-1, 1, 2).astype(np.float64), cam.k, cam.dist)
        return pts.reshape(-1, 2)

    @staticmethod
    def center_from_rays(points_m: np.ndarray, rays_m: np.ndarray, weights=None) -> np.ndarray:
        """Least-squares point closest to the lines ``p_i + s d_i`` (camera centre)."""
        d = rays_m / np.linalg.norm(rays_m, axis=1, keepdims=True)
        w = np.ones(len(d)) if weights is None else weights
        proj = np.eye(3)[None] - d[:, :, None] * d[:, None, :]  # (N, 3, 3)
        a = np.einsum("n,nij->ij", w, proj)
        b = np.einsum("n,nij,nj->i", w, proj, points_m)
        return np.linalg.solve(a, b)

    def estimate(self, frame: Frame, r_m_body_prior: np.ndarray | None = None) -> PoseFix:
        cam = frame.camera
        if cam is None:
            return PoseFix(frame.capture_s, False, reason="no camera model (intrinsics)")
        t0 = time.perf_counter()
        corners, idx = self.detect(frame.image)
        t1 = time.perf_counter()
        fix = PoseFix(frame.capture_s, False, n_markers=len(idx), detect_s=t1 - t0)
        self._solve(frame, fix, corners, idx, r_m_body_prior)
        fix.solve_s = time.perf_counter() - t1
        return fix

    def _solve(
        self,
        frame: Frame,
        fix: PoseFix,
        corners: np.ndarray,
        idx: np.ndarray,
        r_m_body_prior: np.ndarray | None,
    ) -> None:
        """Pose (and flow) of one frame's detected markers into ``fix``; ``fix.reason`` if none."""
        cam = frame.camera
        if len(idx) == 0:
            fix.reason = "no marker"
            self._flow(frame, fix, r_m_body_prior, None)
            return
        obj = self.layout.corners_m[idx].reshape(-1, 3)
        img = corners.reshape(-1, 2).astype(np.float64)
        ok, rvec, tvec = cv2.solvePnP(obj, img, cam.k, cam.dist, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            fix.reason = "PnP failed"
            return
        if len(idx) > 1:
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, cam.k, cam.dist, rvec, tvec)
        proj, _ = cv2.projectPoints(obj, rvec, tvec, cam.k, cam.dist)
        fix.reproj_px = float(np.sqrt(np.mean((proj.reshape(-1, 2) - img) ** 2)))
        side_px = float(np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2)))
        if fix.reproj_px > max(self.config.max_reproj_px, self.config.max_reproj_rel * side_px):
            fix.reason = f"reprojection {fix.reproj_px:.1f} px"
            return
        r_cam_m, _ = cv2.Rodrigues(rvec)
        r_m_cam_v = r_cam_m.T
        centre = -r_m_cam_v @ tvec.reshape(3)
        r_m_body_v = r_m_cam_v @ cam.r_body_cam.T
        _roll_v, _pitch_v, yaw_v = euler_from_r(r_m_body_v)
        fix.yaw_vision_rad = yaw_v
        mode = self.config.attitude if r_m_body_prior is not None else "pnp"
        if mode == "pnp":
            r_m_body = r_m_body_v
        else:
            roll_a, pitch_a, _yaw_a = euler_from_r(r_m_body_prior)
            tilt_v = math.acos(max(-1.0, min(1.0, r_m_body_v[2, 2])))
            tilt_a = math.acos(max(-1.0, min(1.0, r_m_body_prior[2, 2])))
            fix.tilt_diff_deg = math.degrees(tilt_v - tilt_a)
            r_m_body = r_m_body_prior if mode == "mavlink" else r_from_euler(roll_a, pitch_a, yaw_v)
            r_m_cam = r_m_body @ cam.r_body_cam
            xy = self._normalised(cam, img)
            rays = np.column_stack([xy, np.ones(len(xy))]) @ r_m_cam.T
            depth = np.maximum((obj - centre) @ r_m_cam[:, 2], 0.05)
            centre = self.center_from_rays(obj, rays, 1.0 / depth**2)
        fix.camera_m = centre
        fix.r_m_body = r_m_body
        fix.cg_m = centre - r_m_body @ cam.mount_offset_frd_m
        fix.ok = True
        self._flow(frame, fix, r_m_body_prior if r_m_body_prior is not None else r_m_body, centre)

    # optical flow ---------------------------------------------------------------------------
    def _flow(
        self,
        frame: Frame,
        fix: PoseFix,
        r_m_body: np.ndarray | None,
        centre: np.ndarray | None,
    ) -> None:
        """Velocity of the camera from tracked ground points (needs the previous frame)."""
        if not self.config.flow or r_m_body is None:
            return
        cam = frame.camera
        img = frame.image
        prev = self._prev
        height = -centre[2] if centre is not None else (-prev[4][2] if prev is not None else None)
        if prev is not None and height is not None and height > 0.05:
            flow = self._flow_velocity(cam, img, prev, r_m_body, height, frame.capture_s)
            if flow is not None:
                fix.flow_vel_mps, fix.flow_points = flow
        pts = cv2.goodFeaturesToTrack(img, self.config.flow_max_corners, 0.01, 8)
        c_now = centre
        if c_now is None and prev is not None and fix.flow_vel_mps is not None:
            c_now = prev[4] + fix.flow_vel_mps * (frame.capture_s - prev[3])
        if pts is not None and c_now is not None:
            self._prev = (img, pts.astype(np.float32), r_m_body, frame.capture_s, c_now)
        else:
            self._prev = None

    def _flow_velocity(
        self,
        cam: CameraModel,
        img: np.ndarray,
        prev: tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray],
        r_m_body: np.ndarray,
        height: float,
        capture_s: float,
    ) -> tuple[np.ndarray, int] | None:
        """(velocity [m/s], points used) from the ground points tracked since ``prev``, or None
        with fewer than 8 usable points."""
        p_img, p_pts, p_r, p_t, p_c = prev
        dt = capture_s - p_t
        if len(p_pts) < 8 or dt <= 0:
            return None
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(p_img, img, p_pts, None, winSize=(15, 15), maxLevel=2)
        good = st.reshape(-1) == 1
        if good.sum() < 8:
            return None
        a = self._normalised(cam, p_pts.reshape(-1, 2)[good])
        b = self._normalised(cam, nxt.reshape(-1, 2)[good])
        r1 = np.column_stack([a, np.ones(len(a))]) @ (p_r @ cam.r_body_cam).T
        r2 = np.column_stack([b, np.ones(len(b))]) @ (r_m_body @ cam.r_body_cam).T
        ok = (r1[:, 2] > 0.05) & (r2[:, 2] > 0.05)
        if ok.sum() < 8:
            return None
        c1d, c2d = p_c[2], -height
        g1 = p_c[None, :2] - (c1d / r1[ok, 2])[:, None] * r1[ok, :2]
        c2 = g1 + (c2d / r2[ok, 2])[:, None] * r2[ok, :2]
        disp = np.median(c2 - p_c[None, :2], axis=0)
        return np.array([*(disp / dt), (c2d - c1d) / dt]), int(ok.sum())
