"""A synthetic downward camera: pinhole model + renderer of a textured ground with markers.

Geometry (all SI, right-handed):

- **Marker frame** ``m``: local NED axes, origin on the ground directly below the vehicle's start
  point, ground plane ``D = 0``. The marker layout (``scenarios/marker_field.json``) is given in it.
  The vehicle's truth ``pos_ned_m`` is relative to the start point (CG at rest), so the ground lies
  at ``D_ground = pos_d + agl_m`` (flat ground) and ``p_m = p_ned - (0, 0, D_ground)``.
- **Camera frame** ``c`` (OpenCV): x right, y down in the image, z along the optical axis. Mounted
  at ``mount_offset_frd_m`` from the CG; with ``mount_rpy_deg = 0`` the optical axis is body down,
  image right is body right and image up is the nose: ``R_BODY_CAM`` below.
- **Pinhole**: ``u = fx X/Z + cx``, ``v = fy Y/Z + cy``, pixel centres at integer coordinates
  (OpenCV convention); ``cx, cy`` default to the image centre ``((w-1)/2, (h-1)/2)``.

Rendering is one ``cv2.warpPerspective`` of a precomputed ground texture (a mip-map level chosen
from the ground sampling distance), so its cost depends on the image size only (~0.3 ms at
320x240). The ground texture maps pixel ``(c, r)`` (centre) to ``e = -half + (c + 0.5)/ppm``,
``n = half - (r + 0.5)/ppm``; markers are painted cell by cell on the texture grid, so their
corners lie exactly where the layout says.

Image effects (:class:`CameraConfig`, all run-time settable): exposure (gain, offset, gamma via a
look-up table), motion blur along the image flow from body rates and velocity over the exposure
time, additive Gaussian noise (from a bank drawn once from the camera's ``numpy`` Generator, each
frame a random shifted window of it: deterministic and ~0.1 ms), dropped frames, latency (the
last two are handled by :mod:`harness.camera_stream`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from harness.dynamics.frames import quat_to_dcm
from harness.dynamics.state import VehicleState

# the marker field file is read by both ends of the link (link_protocol); re-exported here
from link_protocol.marker_layout import DEFAULT_LAYOUT, Marker, MarkerField  # noqa: F401

#: Columns: the camera x, y, z axes in body FRD (image right = body right, image down = tail,
#: optical axis = body down).
R_BODY_CAM = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

MARKER_CELLS = 6  # 4x4 data bits + a one-cell black border (DICT_4X4_*)
NOISE_BANK = 8
NOISE_PAD = 16


@dataclass(slots=True)
class CameraConfig:
    """Intrinsics, mounting, rate and image effects. Units in the names; pixels are ``px``."""

    width: int = 320
    height: int = 240
    fx: float = 200.0  # focal length [px] (HFOV 77 deg at 320 px)
    fy: float = 200.0
    cx: float | None = None  # principal point [px]; None = image centre
    cy: float | None = None
    rate_hz: float = 30.0  # frame rate, simulation time
    mount_offset_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.02)
    mount_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # extra rotation of the mount
    exposure_gain: float = 1.0  # intensity multiplier (over/under exposure)
    exposure_offset: float = 0.0  # added after the gain [DN]
    gamma: float = 1.0
    exposure_time_s: float = 0.004  # shutter time: motion blur length
    motion_blur: bool = True
    noise_std: float = 2.0  # additive Gaussian noise [DN of 255]
    drop_prob: float = 0.0  # probability that a frame is lost
    latency_s: float = 0.0  # capture -> delivery delay (rounded up to control ticks)
    encoding: str = "raw"  # raw | jpeg | png
    jpeg_quality: int = 90
    truth_in_stream: bool = True  # ground truth pose in the frame metadata (accuracy logging)
    layout: str = str(DEFAULT_LAYOUT)
    sky_value: int = 230  # rays that miss the ground (extreme tilt)
    border_value: int = 128  # ground outside the textured field

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ValueError(f"camera image too small: {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0 and self.rate_hz > 0):
            raise ValueError("camera fx, fy and rate_hz must be > 0")
        if self.encoding not in ("raw", "jpeg", "png"):
            raise ValueError(f"camera encoding must be raw, jpeg or png, got {self.encoding!r}")
        if not 0.0 <= self.drop_prob <= 1.0:
            raise ValueError(f"camera drop_prob must be in [0, 1], got {self.drop_prob}")
        if self.latency_s < 0 or self.exposure_time_s < 0 or self.noise_std < 0:
            raise ValueError("camera latency_s, exposure_time_s and noise_std must be >= 0")
        self.mount_offset_frd_m = tuple(float(v) for v in self.mount_offset_frd_m)
        self.mount_rpy_deg = tuple(float(v) for v in self.mount_rpy_deg)

    @property
    def principal_point(self) -> tuple[float, float]:
        cx = (self.width - 1) / 2.0 if self.cx is None else self.cx
        cy = (self.height - 1) / 2.0 if self.cy is None else self.cy
        return cx, cy

    def camera_matrix(self) -> np.ndarray:
        cx, cy = self.principal_point
        return np.array([[self.fx, 0.0, cx], [0.0, self.fy, cy], [0.0, 0.0, 1.0]])

    def r_body_cam(self) -> np.ndarray:
        r, p, y = (math.radians(a) for a in self.mount_rpy_deg)
        if r == p == y == 0.0:
            return R_BODY_CAM.copy()
        from harness.dynamics.frames import euler_to_quat

        return quat_to_dcm(euler_to_quat(r, p, y)) @ R_BODY_CAM

    @classmethod
    def from_mapping(cls, data: dict) -> CameraConfig:
        """From a JSON/TOML table; unknown keys are errors."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown camera setting(s) {unknown}; known: {sorted(names)}")
        return cls(**data)

    @classmethod
    def from_file(cls, path: str | Path) -> CameraConfig:
        return load_camera_file(path)[0]

    def metadata(self) -> dict:
        """Intrinsics and mounting as sent in every frame's metadata."""
        cx, cy = self.principal_point
        return {
            "width": self.width,
            "height": self.height,
            "K": [self.fx, self.fy, cx, cy],
            "dist": [0.0, 0.0, 0.0, 0.0, 0.0],
            "R_body_cam": self.r_body_cam().reshape(-1).tolist(),
            "mount_offset_frd_m": list(self.mount_offset_frd_m),
        }


def load_camera_file(path: str | Path) -> tuple[CameraConfig, list[tuple[float, dict]]]:
    """A camera file (TOML or JSON): settings plus an optional timeline of setting changes.

    TOML::

        [camera]                 # any CameraConfig field
        noise_std = 3.0
        [[camera.schedule]]      # from t_s (sim time) on, these settings apply
        t_s = 20.0
        exposure_gain = 0.5
        drop_prob = 0.2
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".toml":
        import tomllib

        data = tomllib.loads(text)
    else:
        data = json.loads(text)
    data = dict(data.get("camera", data))
    schedule = []
    for i, entry in enumerate(data.pop("schedule", [])):
        entry = dict(entry)
        if "t_s" not in entry:
            raise ValueError(f"{path}: camera.schedule[{i}] needs t_s")
        t_s = float(entry.pop("t_s"))
        CameraConfig.from_mapping({**data, **entry})  # validate the keys and values now
        schedule.append((t_s, entry))
    schedule.sort(key=lambda e: e[0])
    return CameraConfig.from_mapping(data), schedule


# -- the marker field ---------------------------------------------------------------------------


def aruco_dictionary(name: str):
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


@functools.lru_cache(maxsize=4)
def ground_texture(layout_path: str) -> tuple[MarkerField, tuple[np.ndarray, ...]]:
    """The layout and its ground texture mip-map (level 0 first), built once per process."""
    layout = MarkerField.load(layout_path)
    ppm, half = layout.px_per_m, layout.half_extent_m
    size = round(2 * half * ppm)
    rng = np.random.default_rng(layout.texture_seed)
    # Background: smooth blotches (~10 cm) plus finer grain, low contrast: texture for optical
    # flow that does not look like a marker edge.
    coarse = rng.uniform(95.0, 165.0, size=(size // 48 + 1, size // 48 + 1)).astype(np.float32)
    tex = cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC)
    fine = rng.normal(0.0, 10.0, size=(size // 6 + 1, size // 6 + 1)).astype(np.float32)
    tex += cv2.resize(fine, (size, size), interpolation=cv2.INTER_LINEAR)
    tex = np.clip(tex, 60, 190).astype(np.uint8)
    dictionary = aruco_dictionary(layout.dictionary)
    for m in layout.markers:
        cell = m.size_m / MARKER_CELLS * ppm
        cell_px = round(cell)
        if abs(cell - cell_px) > 1e-6 or cell_px < 1:
            raise ValueError(
                f"marker {m.id}: size {m.size_m} m is not a whole number of texture pixels per "
                f"cell at {ppm:g} px/m"
            )
        c0 = (m.e_m - m.size_m / 2 + half) * ppm
        r0 = (half - (m.n_m + m.size_m / 2)) * ppm
        c0i, r0i = round(c0), round(r0)
        if abs(c0 - c0i) > 1e-6 or abs(r0 - r0i) > 1e-6:
            raise ValueError(f"marker {m.id} is not on the texture pixel grid")
        bits = cv2.aruco.generateImageMarker(dictionary, m.id, MARKER_CELLS, borderBits=1)
        img = np.kron(bits, np.ones((cell_px, cell_px), np.uint8))
        s = img.shape[0]
        q = cell_px  # white quiet zone of one cell
        if r0i - q < 0 or c0i - q < 0 or r0i + s + q > size or c0i + s + q > size:
            raise ValueError(f"marker {m.id} lies outside the ground texture")
        tex[r0i - q : r0i + s + q, c0i - q : c0i + s + q] = 255
        tex[r0i : r0i + s, c0i : c0i + s] = img
    levels = [tex]
    while levels[-1].shape[0] > 300:
        levels.append(cv2.pyrDown(levels[-1]))
    for lv in levels:
        lv.setflags(write=False)
    return layout, tuple(levels)


# -- pose and rendering -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CameraPose:
    """Camera centre in the marker frame and the rotation camera -> marker frame."""

    center_m: np.ndarray
    r_m_cam: np.ndarray


def camera_pose(config: CameraConfig, truth: VehicleState, r_body_cam=None) -> CameraPose:
    r_nb = quat_to_dcm(truth.quat_wxyz)
    r_bc = config.r_body_cam() if r_body_cam is None else r_body_cam
    ground_d = float(truth.pos_ned_m[2]) + float(truth.agl_m)
    c = np.asarray(truth.pos_ned_m, float) + r_nb @ np.asarray(config.mount_offset_frd_m)
    c = c - np.array([0.0, 0.0, ground_d])
    return CameraPose(center_m=c, r_m_cam=r_nb @ r_bc)


def project(config: CameraConfig, pose: CameraPose, points_m: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) of marker-frame points (N, 3) (no visibility check)."""
    k = config.camera_matrix()
    xc = (np.asarray(points_m, float) - pose.center_m) @ pose.r_m_cam  # = R_cam_m (p - c)
    uvw = xc @ k.T
    return uvw[:, :2] / uvw[:, 2:3]


@dataclass
class CameraRenderer:
    """Renders frames of one camera; ``rng`` drives the noise (seeded by the caller)."""

    config: CameraConfig
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def __post_init__(self) -> None:
        self.layout, self.levels = ground_texture(str(Path(self.config.layout).resolve()))
        self._r_bc = self.config.r_body_cam()
        self._k = self.config.camera_matrix()
        self._k_inv = np.linalg.inv(self._k)
        self._lut_key: tuple | None = None
        self._lut: np.ndarray | None = None
        self._noise_key: tuple | None = None
        self._noise: np.ndarray | None = None
        self.last_level = 0
        self.last_blur_px = 0.0

    # geometry -----------------------------------------------------------------------------
    def pose(self, truth: VehicleState) -> CameraPose:
        return camera_pose(self.config, truth, self._r_bc)

    def texture_to_image(self, pose: CameraPose, level: int) -> np.ndarray:
        """Homography H: texture pixel (c, r, 1) of mip level ``level`` -> image pixel."""
        ppm, half = self.layout.px_per_m, self.layout.half_extent_m
        s = (2**level) / ppm
        a = np.array([[0.0, -s, half - 0.5 / ppm], [s, 0.0, -half + 0.5 / ppm], [0.0, 0.0, 0.0]])
        a[:, 2] -= pose.center_m
        return self._k @ pose.r_m_cam.T @ a

    def _ray_down(self, pose: CameraPose) -> np.ndarray:
        """Coefficients (a, b, c): D component of the world ray of pixel (u, v) = a u + b v + c."""
        return (pose.r_m_cam @ self._k_inv)[2]

    def render_clean(self, pose: CameraPose) -> np.ndarray:
        cfg = self.config
        w, h = cfg.width, cfg.height
        height = -float(pose.center_m[2])
        if height <= 1e-4:
            return np.full((h, w), 0, np.uint8)  # lens on (or under) the ground: black
        cx, cy = cfg.principal_point
        a, b, c = self._ray_down(pose)
        rd_centre = a * cx + b * cy + c
        gsd_m = height / max(rd_centre, 0.05) / cfg.fx
        lvl = int(np.floor(np.log2(max(gsd_m * self.layout.px_per_m, 1.0))))
        lvl = min(max(lvl, 0), len(self.levels) - 1)
        self.last_level = lvl
        hmat = self.texture_to_image(pose, lvl)
        img = cv2.warpPerspective(
            self.levels[lvl], np.linalg.inv(hmat), (w, h),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT, borderValue=cfg.border_value,
        )  # fmt: skip
        corners = np.array([a * 0 + b * 0 + c, a * w + c, b * h + c, a * w + b * h + c])
        if corners.min() <= 1e-3:  # part of the view misses the ground (tilt beyond the FOV)
            uu, vv = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
            img[(a * uu + b * vv + c) <= 1e-3] = cfg.sky_value
        return img

    # effects ------------------------------------------------------------------------------
    def _exposure_lut(self) -> np.ndarray | None:
        cfg = self.config
        key = (cfg.exposure_gain, cfg.exposure_offset, cfg.gamma)
        if key == (1.0, 0.0, 1.0):
            return None
        if key != self._lut_key:
            x = np.arange(256, dtype=np.float64) / 255.0
            y = 255.0 * np.power(x, 1.0 / cfg.gamma) * cfg.exposure_gain + cfg.exposure_offset
            self._lut = np.clip(np.round(y), 0, 255).astype(np.uint8)
            self._lut_key = key
        return self._lut

    def blur_vector_px(self, truth: VehicleState, pose: CameraPose) -> tuple[float, float]:
        """Image motion at the centre during the exposure [px]: rotation + translation flow."""
        cfg = self.config
        r_cb = self._r_bc.T
        w_c = r_cb @ np.asarray(truth.rates_frd_radps, float)
        v_c = pose.r_m_cam.T @ np.asarray(truth.vel_ned_mps, float)
        rd = self._ray_down(pose)
        cx, cy = cfg.principal_point
        z = -float(pose.center_m[2]) / max(rd[0] * cx + rd[1] * cy + rd[2], 0.05)
        z = max(z, 0.05)
        du = cfg.fx * (-v_c[0] / z - w_c[1]) * cfg.exposure_time_s
        dv = cfg.fy * (-v_c[1] / z + w_c[0]) * cfg.exposure_time_s
        return float(du), float(dv)

    @staticmethod
    def blur_kernel(du: float, dv: float) -> np.ndarray:
        """Normalised line kernel along (du, dv), centred, bilinear splatting."""
        length = math.hypot(du, dv)
        half = math.ceil(length / 2.0) + 1
        k = np.zeros((2 * half + 1, 2 * half + 1), np.float32)
        n = max(math.ceil(length * 4), 2)
        for t in np.linspace(-0.5, 0.5, n):
            x, y = half + t * du, half + t * dv
            x0, y0 = math.floor(x), math.floor(y)
            fx, fy = x - x0, y - y0
            k[y0, x0] += (1 - fx) * (1 - fy)
            k[y0, x0 + 1] += fx * (1 - fy)
            k[y0 + 1, x0] += (1 - fx) * fy
            k[y0 + 1, x0 + 1] += fx * fy
        return k / k.sum()

    def _noise_bank(self) -> np.ndarray:
        cfg = self.config
        key = (cfg.noise_std, cfg.width, cfg.height)
        if key != self._noise_key:
            shape = (NOISE_BANK, cfg.height + NOISE_PAD, cfg.width + NOISE_PAD)
            bank = self.rng.standard_normal(shape, dtype=np.float32) * cfg.noise_std
            self._noise = np.round(bank).astype(np.int16)
            self._noise_key = key
        return self._noise

    def render(self, truth: VehicleState) -> np.ndarray:
        """One frame (uint8, height x width) of the camera at the truth pose, with effects."""
        cfg = self.config
        pose = self.pose(truth)
        img = self.render_clean(pose)
        lut = self._exposure_lut()
        if lut is not None:
            img = cv2.LUT(img, lut)
        self.last_blur_px = 0.0
        if cfg.motion_blur and cfg.exposure_time_s > 0:
            du, dv = self.blur_vector_px(truth, pose)
            self.last_blur_px = math.hypot(du, dv)
            if self.last_blur_px >= 0.5:
                img = cv2.filter2D(img, -1, self.blur_kernel(du, dv))
        if cfg.noise_std > 0:
            bank = self._noise_bank()
            i, dy, dx = self.rng.integers(0, (NOISE_BANK, NOISE_PAD, NOISE_PAD))
            noise = bank[i, dy : dy + cfg.height, dx : dx + cfg.width]
            img = np.clip(img.astype(np.int16) + noise, 0, 255).astype(np.uint8)
        return img
