"""The camera as a vehicle plugin: render at the camera rate, send each frame over UDP.

``CameraPlugin`` renders in :meth:`~harness.vehicle.VehiclePlugin.before_publish`, so in lockstep
the frame of a control tick leaves *before* that tick's telemetry burst (LOCAL_POSITION_NED last):
a controller that reads the camera socket when it sees LOCAL_POSITION_NED finds the frame there.

Frame timing (simulation time): frames are captured on the first control tick at or after each
``k / rate_hz``; a frame is delivered on the first tick at or after ``capture + latency_s``; a
dropped frame (probability ``drop_prob``) is replaced by a small *drop notice* so that the receiver
knows not to wait for it (a SITL convenience: a real camera just skips). Every packet says when
the next one will be delivered (``next_deliver_ms``), which makes the receiver lockstep-safe: it
blocks for a packet exactly when one is due, and never otherwise.

The wire format (header, chunks, ``meta``) is :mod:`link_protocol.camera_wire`.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from harness.dynamics.state import VehicleState
from harness.sensors.camera import CameraConfig, CameraRenderer
from harness.vehicle import SimulatedVehicle, VehiclePlugin
from link_protocol.camera_wire import KIND_DROP, KIND_FRAME, pack_message, to_ms

#: Spawn key of the camera's Generator under the run's seed (independent of the vehicle's own).
CAMERA_SPAWN_KEY = (0xCA3E,)


def encode_image(img: np.ndarray, encoding: str, jpeg_quality: int = 90) -> bytes:
    if encoding == "raw":
        return np.ascontiguousarray(img).tobytes()
    ext = ".jpg" if encoding == "jpeg" else ".png"
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if encoding == "jpeg" else []
    ok, buf = cv2.imencode(ext, img, params)
    if not ok:
        raise RuntimeError(f"cannot encode a frame as {encoding}")
    return buf.tobytes()


def parse_udpout(url: str) -> tuple[str, int]:
    prefix = "udpout://"
    if not url.startswith(prefix):
        raise ValueError(f"camera output must be udpout://HOST:PORT, got {url!r}")
    host, sep, port = url[len(prefix) :].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"camera output must be udpout://HOST:PORT, got {url!r}")
    return host, int(port)


@dataclass(slots=True)
class _Pending:
    seq: int
    capture_s: float
    deliver_s: float
    meta: dict
    image: bytes | None  # None: dropped


@dataclass(slots=True)
class CameraStats:
    captured: int = 0
    dropped: int = 0
    sent_datagrams: int = 0
    send_errors: int = 0
    render_s: float = 0.0  # wall time spent rendering + encoding + sending
    render_max_s: float = 0.0


class CameraPlugin(VehiclePlugin):
    """Synthetic downward camera streamed to ``out_url`` (``udpout://HOST:PORT``)."""

    def __init__(
        self,
        config: CameraConfig | None = None,
        out_url: str | None = None,
        seed: int = 0,
        sink=None,
        schedule: list[tuple[float, dict]] | None = None,
    ) -> None:
        self.config = config or CameraConfig()
        self.schedule = list(schedule or [])  # (t_s, {setting: value}) in time order
        self.rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=CAMERA_SPAWN_KEY))
        self.renderer = CameraRenderer(self.config, self.rng)
        self.stats = CameraStats()
        self._sink = sink  # tests: a callable(datagram) instead of a socket
        self._addr = parse_udpout(out_url) if out_url else None
        self._sock: socket.socket | None = None
        if self._addr is not None:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 21)
        self._queue: deque[_Pending] = deque()
        self._seq = 0
        self._next_capture_s = 0.0
        self._tick_s = 1.0 / 36.0
        self.layout_name = Path(self.config.layout).name

    def attach(self, vehicle: SimulatedVehicle) -> None:
        super().attach(vehicle)
        self._tick_s = vehicle.config.clock.tick_s

    def set(self, name: str, value) -> None:
        """Change one camera setting at run time (e.g. from a scenario event)."""
        self.config = dataclasses.replace(self.config, **{name: value})
        self.renderer.config = self.config

    # timing ---------------------------------------------------------------------------------
    def _ceil_tick(self, t_s: float) -> float:
        return math.ceil(t_s / self._tick_s - 1e-6) * self._tick_s

    def _predicted_next_deliver_s(self) -> float:
        cap = self._ceil_tick(self._next_capture_s)
        return self._ceil_tick(cap + self.config.latency_s)

    # the hooks ------------------------------------------------------------------------------
    def on_tick_start(self, now_s: float, truth: VehicleState) -> None:
        while self.schedule and self.schedule[0][0] <= now_s + 1e-9:
            for name, value in self.schedule.pop(0)[1].items():
                self.set(name, value)

    def before_publish(self, now_s: float, truth: VehicleState, estimate: VehicleState) -> None:
        if now_s + 1e-9 >= self._next_capture_s:
            self._capture(now_s, truth)
        while self._queue and self._queue[0].deliver_s <= now_s + 1e-9:
            self._deliver(self._queue.popleft())

    def _capture(self, now_s: float, truth: VehicleState) -> None:
        w0 = time.perf_counter()
        cfg = self.config
        period = 1.0 / cfg.rate_hz
        while self._next_capture_s <= now_s + 1e-9:
            self._next_capture_s += period
        seq = self._seq
        self._seq += 1
        self.stats.captured += 1
        dropped = cfg.drop_prob > 0 and self.rng.random() < cfg.drop_prob
        deliver_s = self._ceil_tick(now_s + cfg.latency_s)
        meta: dict = {
            "seq": seq,
            "capture_s": now_s,
            "capture_ms": to_ms(now_s),
            "deliver_s": deliver_s,
            "deliver_ms": to_ms(deliver_s),
            "layout": self.layout_name,
        }
        image = None
        if dropped:
            self.stats.dropped += 1
        else:
            img = self.renderer.render(truth)
            image = encode_image(img, cfg.encoding, cfg.jpeg_quality)
            meta.update(
                encoding=cfg.encoding, width=cfg.width, height=cfg.height,
                camera=cfg.metadata(), mip_level=self.renderer.last_level,
                blur_px=round(self.renderer.last_blur_px, 3),
            )  # fmt: skip
            if cfg.truth_in_stream:
                pose = self.renderer.pose(truth)
                ground_d = float(truth.pos_ned_m[2]) + float(truth.agl_m)
                cg_m = np.asarray(truth.pos_ned_m, float) - np.array([0.0, 0.0, ground_d])
                meta["truth"] = {
                    "pos_m": [round(float(v), 6) for v in cg_m],
                    "agl_m": round(float(truth.agl_m), 6),
                    "quat_wxyz": [round(float(v), 8) for v in truth.quat_wxyz],
                    "vel_ned_mps": [round(float(v), 5) for v in truth.vel_ned_mps],
                    "camera_m": [round(float(v), 6) for v in pose.center_m],
                }
        self._queue.append(_Pending(seq, now_s, deliver_s, meta, image))
        dt = time.perf_counter() - w0
        self.stats.render_s += dt
        self.stats.render_max_s = max(self.stats.render_max_s, dt)

    def _deliver(self, p: _Pending) -> None:
        nxt = self._queue[0].deliver_s if self._queue else self._predicted_next_deliver_s()
        p.meta["next_deliver_ms"] = to_ms(nxt)
        kind = KIND_DROP if p.image is None else KIND_FRAME
        for dgram in pack_message(kind, p.seq, p.meta, p.image or b""):
            self._send(dgram)

    def _send(self, dgram: bytes) -> None:
        self.stats.sent_datagrams += 1
        if self._sink is not None:
            self._sink(dgram)
            return
        if self._sock is None:
            return
        try:
            self._sock.sendto(dgram, self._addr)
        except OSError:  # nobody listening yet, buffer full: a lost frame, like a real link
            self.stats.send_errors += 1

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
