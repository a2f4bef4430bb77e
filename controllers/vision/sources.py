"""Frame sources: the simulator's camera stream, or a real camera through ``cv2.VideoCapture``.

``open_source(spec)``:

- ``udpin://HOST:PORT`` -> :class:`SimStreamSource`: binds the port and receives the frames the
  simulated vehicle sends (``sitl vehicle --camera-out udpout://HOST:PORT``; wire format in
  ``harness/camera_stream.py``, re-implemented here because ``controllers`` must not import
  ``harness``). Lockstep-safe: each packet announces when the next one is delivered, and
  :meth:`SimStreamSource.frames_for_step` blocks (wall-clock bounded) exactly when a frame is due
  at the current step, so the frame of a tick is always used at that tick.
- anything else -> :class:`VideoCaptureSource`: a device index (``0``), a video file, or a stream
  URL (``rtsp://``, ``http://`` ...). Files play back on vehicle time (a frame at video time
  ``tv`` is used at the first step with ``t - t0 >= tv``); devices and streams are read by a
  background thread and the newest frame is stamped with the vehicle time of the step that takes
  it (minus ``latency_s``).

A :class:`Frame` carries the grey image, its capture time (vehicle seconds), the camera model
(from the stream metadata, or the ``--camera-intrinsics`` file) and, from the simulator, the
ground truth at capture.
"""

from __future__ import annotations

import contextlib
import json
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from link_protocol.camera_wire import HEADER, KIND_DROP, MAGIC, VERSION, unpack_body

from ..link.urls import UrlError, parse_url

#: Body FRD columns of the camera axes of a downward camera, image top = nose.
R_BODY_CAM_DOWN = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics (OpenCV pinhole + distortion) and mounting of the camera on the vehicle."""

    k: np.ndarray  # (3, 3)
    dist: np.ndarray  # (5,)
    r_body_cam: np.ndarray  # (3, 3) columns = camera axes in body FRD
    mount_offset_frd_m: np.ndarray  # (3,) camera centre from the CG, body FRD
    width: int = 0
    height: int = 0

    @classmethod
    def from_meta(cls, cam: dict, width: int = 0, height: int = 0) -> CameraModel:
        fx, fy, cx, cy = (float(v) for v in cam["K"])
        return cls(
            k=np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]),
            dist=np.asarray(cam.get("dist", [0.0] * 5), float),
            r_body_cam=np.asarray(cam.get("R_body_cam", R_BODY_CAM_DOWN.ravel()), float).reshape(
                3, 3
            ),
            mount_offset_frd_m=np.asarray(cam.get("mount_offset_frd_m", [0.0, 0.0, 0.0]), float),
            width=int(cam.get("width", width)),
            height=int(cam.get("height", height)),
        )

    @classmethod
    def from_file(cls, path: str | Path) -> CameraModel:
        """JSON: ``{"K": [fx, fy, cx, cy], "dist": [...], "R_body_cam": [9], "mount_offset_frd_m":
        [3], "width": W, "height": H}`` (the same keys as the simulator's metadata)."""
        return cls.from_meta(json.loads(Path(path).read_text(encoding="utf-8")))


@dataclass
class Frame:
    image: np.ndarray  # grey uint8 (H, W)
    capture_s: float  # vehicle time of the exposure [s]
    seq: int
    camera: CameraModel | None = None
    truth: dict | None = None
    meta: dict = field(default_factory=dict)


@dataclass
class SourceStats:
    frames: int = 0
    drops: int = 0  # drop notices (frames the camera lost)
    waits: int = 0  # blocking waits for a due frame
    wait_timeouts: int = 0
    bad_datagrams: int = 0
    incomplete: int = 0


class SimStreamSource:
    """Receives the simulator's frames on ``udpin://HOST:PORT``."""

    def __init__(self, url: str | None, wait_wall_s: float = 0.5) -> None:
        """``url=None``: no socket; datagrams come through :meth:`feed` (tests, replays)."""
        self.url = url
        self.wait_wall_s = wait_wall_s
        self.sock: socket.socket | None = None
        if url is not None:
            host, port = parse_udpin(url)
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
            self.sock.bind((host, port))
            self.sock.setblocking(False)
        self.stats = SourceStats()
        self.camera: CameraModel | None = None
        self._cam_key: str | None = None
        self._next_ms: int | None = None  # delivery time of the next packet, if announced
        self._partial: dict[int, list] = {}
        self._ready: list[Frame] = []

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()

    def feed(self, datagram: bytes) -> list[Frame]:
        """Process one datagram; returns (and consumes) the frames completed so far."""
        self._on_datagram(datagram)
        out, self._ready = self._ready, []
        return out

    @property
    def next_deliver_ms(self) -> int | None:
        """Delivery time of the next packet as announced by the last one (None: unknown)."""
        return self._next_ms

    def _drain(self) -> None:
        if self.sock is None:
            return
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self._on_datagram(data)

    def _on_datagram(self, data: bytes) -> None:
        if len(data) < HEADER.size:
            self.stats.bad_datagrams += 1
            return
        magic, version, kind, _, seq, idx, count = HEADER.unpack_from(data)
        if magic != MAGIC or version != VERSION or count == 0 or idx >= count:
            self.stats.bad_datagrams += 1
            return
        parts = self._partial.get(seq)
        if parts is None:
            parts = self._partial[seq] = [None] * count
        parts[idx] = data[HEADER.size :]
        if any(p is None for p in parts):
            return
        del self._partial[seq]
        for old in [s for s in self._partial if s < seq]:  # a lost chunk: give the frame up
            del self._partial[old]
            self.stats.incomplete += 1
        body = b"".join(parts)
        meta, payload = unpack_body(body)
        self._next_ms = int(meta["next_deliver_ms"])
        if kind == KIND_DROP:
            self.stats.drops += 1
            return
        enc, w, h = meta["encoding"], int(meta["width"]), int(meta["height"])
        if enc == "raw":
            img = np.frombuffer(payload, np.uint8).reshape(h, w)
        else:
            img = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_GRAYSCALE)
        cam_key = json.dumps(meta["camera"], sort_keys=True)
        if cam_key != self._cam_key:
            self.camera = CameraModel.from_meta(meta["camera"], w, h)
            self._cam_key = cam_key
        self.stats.frames += 1
        self._ready.append(
            Frame(img, float(meta["capture_s"]), int(meta["seq"]), self.camera,
                  meta.get("truth"), meta)
        )  # fmt: skip

    def frames_for_step(self, t_s: float, t_ms: int | None = None) -> list[Frame]:
        """Frames delivered up to the step at vehicle time ``t_s`` (blocks while one is due)."""
        t_ms = int(t_s * 1000.0 + 0.5) if t_ms is None else t_ms
        self._drain()
        while self.sock is not None and self._next_ms is not None and self._next_ms <= t_ms:
            self.stats.waits += 1
            ready, _, _ = select.select([self.sock], [], [], self.wait_wall_s)
            if not ready:
                self.stats.wait_timeouts += 1
                self._next_ms = None  # resynchronise on the next packet
                break
            self._drain()
        out, self._ready = self._ready, []
        return out


class VideoCaptureSource:
    """A real camera, video file or stream through ``cv2.VideoCapture``."""

    def __init__(
        self,
        spec: str | int,
        camera: CameraModel | None = None,
        latency_s: float = 0.0,
        threaded: bool | None = None,
    ) -> None:
        self.spec = spec
        target = int(spec) if isinstance(spec, str) and spec.isdigit() else spec
        if isinstance(target, str) and target.startswith("file://"):
            target = target[len("file://") :]
        self.is_file = isinstance(target, str) and Path(target).is_file()
        self.cap = cv2.VideoCapture(target)
        if not self.cap.isOpened():
            raise OSError(f"cannot open camera/video {spec!r} with cv2.VideoCapture")
        self.camera = camera
        self.latency_s = latency_s
        self.stats = SourceStats()
        self._t0: float | None = None
        self._tv0 = 0.0
        self._seq = 0
        self._pending: tuple[float, np.ndarray] | None = None
        self._eof = False
        self._lock = threading.Lock()
        self._latest: np.ndarray | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if threaded if threaded is not None else not self.is_file:
            self._thread = threading.Thread(target=self._grab_loop, daemon=True)
            self._thread.start()

    @staticmethod
    def _grey(img: np.ndarray) -> np.ndarray:
        return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)

    def read(self) -> tuple[float, np.ndarray] | None:
        """Next frame of a file: (video time [s], grey image), None at the end."""
        ok, img = self.cap.read()
        if not ok:
            return None
        t = self.cap.get(cv2.CAP_PROP_POS_MSEC) * 1e-3
        if self._seq == 0 and self._pending is None:
            self._tv0 = t
        return t, self._grey(img)

    def _grab_loop(self) -> None:
        while not self._stop.is_set():
            ok, img = self.cap.read()
            if not ok:
                time.sleep(0.01)
                continue
            with self._lock:
                self._latest = self._grey(img)

    def _frame(self, img: np.ndarray, t_s: float) -> Frame:
        f = Frame(img, t_s, self._seq, self.camera)
        self._seq += 1
        self.stats.frames += 1
        return f

    def frames_for_step(self, t_s: float, t_ms: int | None = None) -> list[Frame]:
        if self._thread is not None:
            with self._lock:
                img, self._latest = self._latest, None
            return [] if img is None else [self._frame(img, t_s - self.latency_s)]
        if self._t0 is None:
            self._t0 = t_s
        out = []
        while not self._eof:
            if self._pending is None:
                nxt = self.read()
                if nxt is None:
                    self._eof = True
                    break
                self._pending = nxt
            tv, img = self._pending
            if tv - self._tv0 > t_s - self._t0 + 1e-6:
                break
            out.append(self._frame(img, self._t0 + tv - self._tv0))
            self._pending = None
        return out

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        with contextlib.suppress(Exception):
            self.cap.release()


def parse_udpin(url: str) -> tuple[str, int]:
    """(HOST, PORT) of ``udpin://HOST:PORT``, by the rules of the ``--connect`` URLs."""
    try:
        link = parse_url(url)
    except UrlError:
        link = None
    if link is None or link.scheme != "udpin" or not url.startswith("udpin://"):
        raise ValueError(f"expected udpin://HOST:PORT, got {url!r}")
    return link.host, link.port


def open_source(spec: str, camera: CameraModel | None = None, latency_s: float = 0.0):
    if spec.startswith("udpin://"):
        src = SimStreamSource(spec)
        if camera is not None:
            src.camera = camera
        return src
    return VideoCaptureSource(spec, camera=camera, latency_s=latency_s)
