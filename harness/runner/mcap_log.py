"""``run.mcap``: a finished run as typed channels for Foxglove (and any MCAP reader).

Written once at the end of the run from what the run already recorded (truth.csv,
controller.csv, vehicle.tlog, the scenario), not in the vehicle's lockstep loop: it costs the
loop nothing and cannot change the CSVs' bytes. A run stopped early is written the same way
from the rows it has. Log time of every message = simulation time [ns since start].

Frames: Foxglove's 3-D panel is z-up, so poses go out in ``world`` = ENU (x east, y north,
z up) and ``base_link`` = FLU; the CSVs stay NED/FRD. Typed Foxglove schemas are protobuf
(``foxglove-schemas-protobuf``, registered with ``mcap-protobuf-support``); our own channels
(truth, estimate, command, learner signals, MAVLink sensors) are JSON with a JSON schema, so
the Plot panel offers every field by name.
"""

from __future__ import annotations

import heapq
import json
import math
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Any

import numpy as np

from harness.dynamics.fdm import FdmConfig
from harness.dynamics.frames import EARTH_RADIUS_M
from harness.scenario.metrics import RunData

#: the packages that write the file; a missing one is named with the extra in one line
REQUIRED = ("mcap", "mcap_protobuf", "foxglove_schemas_protobuf")
INSTALL_HINT = (
    "they are dependencies of smp-sitl: pip install -e . "
    "(or pip install mcap mcap-protobuf-support foxglove-schemas-protobuf)"
)

#: controller.csv columns that are the controller's estimate / its command; the rest of its
#: numeric columns are the policy's own signals (PID terms, the learner's reward, noise, |W_out|)
ESTIMATE_COLS = (
    "pos_n_m", "pos_e_m", "pos_d_m", "vel_n_mps", "vel_e_mps", "vel_d_mps",
    "acc_n_mps2", "acc_e_mps2", "acc_d_mps2", "roll_rad", "pitch_rad", "yaw_rad",
    "p_radps", "q_radps", "r_radps", "agl_m",
)  # fmt: skip
COMMAND_COLS = ("cmd_roll_rad", "cmd_pitch_rad", "cmd_yaw_rad", "cmd_thrust_norm")
NOT_SIGNALS = {"t_s", "time_boot_ms", "armed", "landed_state", "agl_from_range"}

#: MAVLink messages of the tlog written as /mavlink/NAME (what the controller was sent or sent)
#: (the estimate and the commands are in controller.csv: /estimate, /controller/command)
TLOG_TYPES = ("HIGHRES_IMU", "DISTANCE_SENSOR", "ALTITUDE", "GPS_RAW_INT", "SCALED_PRESSURE")


class McapUnavailableError(RuntimeError):
    """A package the writer needs is not installed (the message names what to install)."""


@dataclass(frozen=True)
class CameraSource:
    """Frames of a vision scenario's camera, re-rendered from the truth pose after the run
    (clean: the noise, blur and drops the controller saw are not repeated) at ``rate_hz``."""

    config_path: Path | None
    rate_hz: float = 10.0


@dataclass
class McapStats:
    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    write_s: float = 0.0

    @property
    def messages(self) -> int:
        return sum(self.counts.values())


def check_available() -> None:
    """Raise :class:`McapUnavailableError` naming the missing package and how to install it."""
    import importlib.util

    for name in REQUIRED:
        if importlib.util.find_spec(name) is None:
            raise McapUnavailableError(f"no Python package {name!r}; {INSTALL_HINT}")


# -- frames and numbers ----------------------------------------------------------------------

_Q_NED_TO_ENU = np.array([0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0])  # 180 deg about (1, 1, 0)
_Q_FLU_TO_FRD = np.array([0.0, 1.0, 0.0, 0.0])  # 180 deg about x


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) wxyz quaternions."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_enu_flu(roll_rad: np.ndarray, pitch_rad: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """ZYX Euler angles of FRD in NED -> (N, 4) wxyz quaternions of FLU in ENU."""
    cr, sr = np.cos(0.5 * roll_rad), np.sin(0.5 * roll_rad)
    cp, sp = np.cos(0.5 * pitch_rad), np.sin(0.5 * pitch_rad)
    cy, sy = np.cos(0.5 * yaw_rad), np.sin(0.5 * yaw_rad)
    q_ned_frd = np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )
    return _qmul(_qmul(_Q_NED_TO_ENU, q_ned_frd), _Q_FLU_TO_FRD)


def sim_ns(t_s: float) -> int:
    """Simulation time [s] -> MCAP log time [ns] (never negative)."""
    return max(0, round(t_s * 1e9))


def _floats(col: np.ndarray) -> list[float | None]:
    """A numeric column as JSON-safe Python values (nan/inf -> null)."""
    a = np.asarray(col, dtype=float)
    out: list[Any] = a.tolist()
    bad = np.flatnonzero(~np.isfinite(a))
    for i in bad.tolist():
        out[i] = None
    return out


def _numeric(table: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
    if not table:
        return {}
    return {k: table[k] for k in table if table[k].dtype.kind == "f"}


def _json_schema(title: str, fields: Iterable[str], strings: Iterable[str] = ()) -> bytes:
    props: dict[str, Any] = {f: {"type": ["number", "null"]} for f in fields}
    props.update({s: {"type": "string"} for s in strings})
    return json.dumps({"title": title, "type": "object", "properties": props}).encode()


# -- the writer --------------------------------------------------------------------------------

#: one message: (log time [ns], topic, channel id, encoded bytes)
Item = tuple[int, str, int, bytes]


class _Channels:
    """Schemas and channels of the file, registered on first use."""

    def __init__(self, writer: Any) -> None:
        self.w = writer
        self.ids: dict[str, int] = {}

    def proto(self, topic: str, msg_type: type) -> int:
        if topic not in self.ids:
            from mcap_protobuf.schema import register_schema

            schema_id = register_schema(self.w, msg_type)
            self.ids[topic] = self.w.register_channel(topic, "protobuf", schema_id)
        return self.ids[topic]

    def json(self, topic: str, schema: bytes) -> int:
        if topic not in self.ids:
            sid = self.w.register_schema(topic.strip("/").replace("/", "."), "jsonschema", schema)
            self.ids[topic] = self.w.register_channel(topic, "json", sid)
        return self.ids[topic]


def _json_rows(
    ch: _Channels,
    topic: str,
    t_s: np.ndarray,
    columns: Mapping[str, np.ndarray],
    strings: Mapping[str, np.ndarray] | None = None,
) -> Iterator[Item]:
    """One JSON message per row: ``{"t_s": .., <column>: ..}``."""
    strings = strings or {}
    if not columns and not strings:
        return
    cid = ch.json(topic, _json_schema(topic, ["t_s", *columns], strings))
    names = ["t_s", *columns, *strings]
    cols = [_floats(t_s), *(_floats(c) for c in columns.values())]
    cols += [np.asarray(s, dtype=str).tolist() for s in strings.values()]
    dumps = json.JSONEncoder(allow_nan=False).encode
    for t, row in zip(t_s.tolist(), zip(*cols, strict=True), strict=True):
        if math.isfinite(t):
            yield sim_ns(t), topic, cid, dumps(dict(zip(names, row, strict=True))).encode()


def _stamp(t_s: float) -> Any:
    from google.protobuf.timestamp_pb2 import Timestamp

    ns = sim_ns(t_s)
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _poses(
    ch: _Channels, topic: str, t: np.ndarray, ned: np.ndarray, euler: np.ndarray, tf: bool
) -> Iterator[Item]:
    """PoseInFrame (world) on ``topic`` and, with ``tf``, FrameTransform world -> base_link."""
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
    from foxglove_schemas_protobuf.Pose_pb2 import Pose
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

    pid = ch.proto(topic, PoseInFrame)
    tid = ch.proto("/tf", FrameTransform) if tf else -1
    q = quat_enu_flu(*euler)
    enu = np.stack([ned[1], ned[0], -ned[2]], axis=-1)
    ok = np.isfinite(enu).all(axis=1) & np.isfinite(q).all(axis=1) & np.isfinite(t)
    for i in np.flatnonzero(ok).tolist():
        ti, (x, y, z), (qw, qx, qy, qz) = float(t[i]), enu[i].tolist(), q[i].tolist()
        ns, stamp = sim_ns(ti), _stamp(ti)
        rot = Quaternion(x=qx, y=qy, z=qz, w=qw)
        pose = Pose(position=Vector3(x=x, y=y, z=z), orientation=rot)
        msg = PoseInFrame(timestamp=stamp, frame_id="world", pose=pose)
        yield ns, topic, pid, msg.SerializeToString()
        if tf:
            tr = FrameTransform(
                timestamp=stamp, parent_frame_id="world", child_frame_id="base_link",
                translation=Vector3(x=x, y=y, z=z), rotation=rot,
            )  # fmt: skip
            yield ns, "/tf", tid, tr.SerializeToString()


def _locations(ch: _Channels, t: np.ndarray, ned: np.ndarray, fdm: FdmConfig) -> Iterator[Item]:
    """foxglove.LocationFix from the truth position and the start point (Map panel)."""
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix

    cid = ch.proto("/vehicle/location", LocationFix)
    lat = fdm.origin_lat_deg + np.degrees(ned[0] / EARTH_RADIUS_M)
    coslat = math.cos(math.radians(fdm.origin_lat_deg))
    lon = fdm.origin_lon_deg + np.degrees(ned[1] / (EARTH_RADIUS_M * coslat))
    alt = fdm.origin_alt_msl_m - ned[2]
    ok = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt) & np.isfinite(t)
    for i in np.flatnonzero(ok).tolist():
        ti = float(t[i])
        fix = LocationFix(
            timestamp=_stamp(ti), frame_id="world", latitude=float(lat[i]),
            longitude=float(lon[i]), altitude=float(alt[i]),
        )  # fmt: skip
        yield sim_ns(ti), "/vehicle/location", cid, fix.SerializeToString()


def event_entries(
    data: RunData, scenario_events: Sequence[Mapping[str, Any]] = ()
) -> list[tuple[float, str, str]]:
    """(t_s, source, text) of every event of the run, in time order: the scenario timeline, the
    vehicle's ``event`` column of truth.csv, the controller's (``;``-separated) of its log."""
    out: list[tuple[float, str, str]] = []
    for ev in scenario_events:
        label = ev.get("label") or ev.get("type", "event")
        span = "end_s" in ev and ev["end_s"] > ev["t_s"]
        out.append((float(ev["t_s"]), "scenario", f"{label} starts" if span else label))
        if span:
            out.append((float(ev["end_s"]), "scenario", f"{label} ends"))
    tables = (("vehicle", data.truth, "time_s"), ("controller", data.controller, "t_s"))
    for source, table, tcol in tables:
        if not table or "event" not in table or tcol not in table:
            continue
        ev, t = table["event"], table[tcol]
        if ev.dtype.kind != "U" or t.dtype.kind != "f":
            continue
        for i in np.flatnonzero(np.char.str_len(ev) > 0).tolist():
            out.extend((float(t[i]), source, part) for part in str(ev[i]).split(";") if part)
    out.sort(key=lambda e: e[0])
    return out


def _events(ch: _Channels, entries: Sequence[tuple[float, str, str]]) -> Iterator[Item]:
    from foxglove_schemas_protobuf.Log_pb2 import Log

    if not entries:
        return
    cid = ch.proto("/events", Log)
    for t_s, source, text in entries:
        level = Log.Level.WARNING if source == "scenario" else Log.Level.INFO
        if any(w in text.lower() for w in ("crash", "fail", "error", "lost")):
            level = Log.Level.ERROR
        msg = Log(timestamp=_stamp(t_s), level=level, message=text, name=source)
        yield sim_ns(t_s), "/events", cid, msg.SerializeToString()


def _setpoints(ch: _Channels, data: RunData, t_end_s: float) -> Iterator[Item]:
    sp = data.setpoints
    keep = np.asarray(sp.t_s) <= t_end_s
    t = np.maximum(np.asarray(sp.t_s, float)[keep], 0.0)
    cols = {
        "alt_m": np.asarray(sp.alt_m, float)[keep],
        "north_m": np.asarray(sp.north_m, float)[keep],
        "east_m": np.asarray(sp.east_m, float)[keep],
    }
    if t.size:
        yield from _json_rows(ch, "/setpoint", t, cols)


def tlog_frames(path: Path, wanted_ids: set[int]) -> Iterator[tuple[int, bytes]]:
    """(stamp [us of sim time], MAVLink frame) of the tlog's frames whose id is wanted.

    The vehicle writes one frame per stamp (harness/recording.py, TlogWriter), so the frame
    length comes from its header and the frames not wanted are skipped without decoding (5x
    faster than pymavlink's reader). Ends at a cut-off or unreadable record."""
    buf = path.read_bytes()
    i, n = 0, len(buf)
    while i + 10 <= n:
        stamp_us = int.from_bytes(buf[i : i + 8], "big")
        stx, plen = buf[i + 8], buf[i + 9]
        if stx == 0xFD:  # MAVLink 2: 10-byte header, 2-byte CRC, 13-byte signature if flagged
            size = 12 + plen + (13 if buf[i + 10] & 1 else 0)
            msgid = int.from_bytes(buf[i + 15 : i + 18], "little") if i + 18 <= n else -1
        elif stx == 0xFE:  # MAVLink 1
            size, msgid = 8 + plen, buf[i + 13] if i + 14 <= n else -1
        else:
            return
        end = i + 8 + size
        if end > n:
            return
        if msgid in wanted_ids:
            yield stamp_us, buf[i + 8 : end]
        i = end


def _tlog(ch: _Channels, path: Path) -> Iterator[Item]:
    """The tlog's sensor messages as /mavlink/NAME, stamped with their sim time."""
    from pymavlink.dialects.v20 import common as mavlink

    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    ids = {getattr(mavlink, f"MAVLINK_MSG_ID_{name}"): name for name in TLOG_TYPES}
    dumps = json.JSONEncoder(allow_nan=False).encode
    for stamp_us, frame in tlog_frames(path, set(ids)):
        try:
            msg = mav.decode(bytearray(frame))
        except mavlink.MAVError:
            continue
        row = {}
        for k in msg.get_fieldnames():
            v = getattr(msg, k)
            if isinstance(v, float):
                row[k] = v if math.isfinite(v) else None
            elif isinstance(v, int):
                row[k] = v
        topic = f"/mavlink/{msg.get_type()}"
        cid = ch.json(topic, _json_schema(topic, row))
        yield stamp_us * 1_000, topic, cid, dumps(row).encode()


def _camera(ch: _Channels, data: RunData, src: CameraSource) -> Iterator[Item]:
    """foxglove.CompressedImage (JPEG) of the downward camera, plus its calibration once."""
    import cv2
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    from harness.dynamics.frames import euler_to_quat
    from harness.sensors.camera import CameraConfig, CameraRenderer, camera_pose, load_camera_file

    t = data.truth["time_s"]
    cols = [data.truth.get(c) for c in ("north_m", "east_m", "down_m", "agl_m")]
    eul = [data.truth.get(c) for c in ("roll_rad", "pitch_rad", "yaw_rad")]
    if any(c is None or c.dtype.kind != "f" for c in (*cols, *eul)):
        return
    cfg = load_camera_file(src.config_path)[0] if src.config_path else CameraConfig()
    renderer = CameraRenderer(cfg)
    ned = np.stack(cols[:3], axis=-1)
    period = 1.0 / min(src.rate_hz, cfg.rate_hz)
    k = cfg.camera_matrix()
    cal_id = ch.proto("/camera/calibration", CameraCalibration)
    img_id = ch.proto("/camera/image", CompressedImage)
    next_t, first = 0.0, True
    for i in range(t.size):
        if t[i] + 1e-9 < next_t or not (np.isfinite(ned[i]).all() and np.isfinite(t[i])):
            continue
        next_t = max(next_t + period, float(t[i]))  # on the 10 Hz grid, not drifting
        quat = euler_to_quat(float(eul[0][i]), float(eul[1][i]), float(eul[2][i]))
        pose = camera_pose(cfg, _Pose(ned[i], quat, float(cols[3][i])))  # type: ignore[arg-type]
        ok, jpg = cv2.imencode(".jpg", renderer.render_clean(pose), [cv2.IMWRITE_JPEG_QUALITY, 80])
        if not ok:
            continue
        ti = float(t[i])
        if first:
            first = False
            cal = CameraCalibration(
                timestamp=_stamp(ti), frame_id="camera", width=cfg.width, height=cfg.height,
                distortion_model="plumb_bob", D=[0.0] * 5, K=k.ravel().tolist(),
                P=[k[0, 0], 0.0, k[0, 2], 0.0, 0.0, k[1, 1], k[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0],
            )  # fmt: skip
            yield sim_ns(ti), "/camera/calibration", cal_id, cal.SerializeToString()
        image = CompressedImage(timestamp=_stamp(ti), frame_id="camera", data=jpg.tobytes(),
                                format="jpeg")  # fmt: skip
        yield sim_ns(ti), "/camera/image", img_id, image.SerializeToString()


@dataclass(frozen=True)
class _Pose:
    """The part of a VehicleState the camera pose needs."""

    pos_ned_m: np.ndarray
    quat_wxyz: np.ndarray
    agl_m: float


def _sources(
    ch: _Channels,
    data: RunData,
    scenario_events: Sequence[Mapping[str, Any]],
    tlog: Path | None,
    camera: CameraSource | None,
    fdm: FdmConfig,
) -> list[Iterator[Item]]:
    """Every channel's messages, each source in time order."""
    truth, t = data.truth, data.truth["time_s"]
    num = _numeric(truth)
    out: list[Iterator[Item]] = []
    cols = [num.get(c) for c in ("north_m", "east_m", "down_m")]
    eul = [num.get(c) for c in ("roll_rad", "pitch_rad", "yaw_rad")]
    if all(c is not None for c in (*cols, *eul)):
        ned = np.stack(cols, axis=0)
        out.append(_poses(ch, "/vehicle/pose", t, ned, np.stack(eul, axis=0), tf=True))
        out.append(_locations(ch, t, ned, fdm))
    strs = {k: truth[k] for k in ("mode",) if k in truth and truth[k].dtype.kind == "U"}
    out.append(_json_rows(ch, "/truth", t, {k: v for k, v in num.items() if k != "time_s"}, strs))
    out.append(_setpoints(ch, data, float(np.nanmax(t))))
    ctl = data.controller or {}
    ct = ctl.get("t_s")
    if ct is not None and ct.dtype.kind == "f" and ct.size:
        cnum = _numeric(ctl)
        est = {k: cnum[k] for k in ESTIMATE_COLS if k in cnum}
        if all(k in est for k in ("pos_n_m", "pos_e_m", "pos_d_m", "roll_rad", "yaw_rad")):
            ned = np.stack([est["pos_n_m"], est["pos_e_m"], est["pos_d_m"]], axis=0)
            e3 = np.stack([est["roll_rad"], est["pitch_rad"], est["yaw_rad"]], axis=0)
            out.append(_poses(ch, "/estimate/pose", ct, ned, e3, tf=False))
        out.append(_json_rows(ch, "/estimate", ct, est))
        cmd = {k: cnum[k] for k in COMMAND_COLS if k in cnum}
        out.append(_json_rows(ch, "/controller/command", ct, cmd))
        skip = NOT_SIGNALS | set(ESTIMATE_COLS) | set(COMMAND_COLS)
        signals = {k: v for k, v in cnum.items() if k not in skip}
        phase = {k: ctl[k] for k in ("phase",) if k in ctl and ctl[k].dtype.kind == "U"}
        out.append(_json_rows(ch, "/controller/signals", ct, signals, phase))
    out.append(_events(ch, event_entries(data, scenario_events)))
    if tlog is not None and tlog.is_file():
        out.append(_tlog(ch, tlog))
    if camera is not None:
        out.append(_camera(ch, data, camera))
    return out


def write_mcap(
    data: RunData,
    path: Path,
    *,
    scenario_events: Sequence[Mapping[str, Any]] = (),
    tlog: Path | None = None,
    camera: CameraSource | None = None,
    metadata: Mapping[str, str] | None = None,
    fdm: FdmConfig | None = None,
) -> McapStats:
    """Write ``path`` from a run's recorded data; returns the message counts per topic.

    The sources are merged into one time-ordered stream (chunks then cover short time ranges,
    as Foxglove reads them best). The file is finished (summary and index) even if a source
    fails half-way, then the error is raised. ``tlog`` / ``camera``: optional parts.
    """
    check_available()
    from mcap.writer import CompressionType, Writer

    started = time.perf_counter()
    t = data.truth.get("time_s")
    if t is None or t.dtype.kind != "f" or t.size == 0:
        raise ValueError("truth.csv has no rows: nothing to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    counts: Counter[str] = Counter()
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=512 * 1024, compression=CompressionType.ZSTD)
        w.start(profile="", library="smp-sitl harness.runner.mcap_log")
        try:
            if metadata:
                w.add_metadata("run", {k: str(v) for k, v in metadata.items()})
            ch = _Channels(w)
            sources = _sources(ch, data, scenario_events, tlog, camera, fdm or FdmConfig())
            for ns, topic, cid, payload in heapq.merge(*sources, key=itemgetter(0)):
                w.add_message(cid, ns, payload, ns)
                counts[topic] += 1
        finally:
            w.finish()
    return McapStats(path, dict(counts), time.perf_counter() - started)
