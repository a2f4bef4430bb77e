"""``fly`` options of the state source (shared by every policy) and the builder of the source."""

from __future__ import annotations

import argparse
from pathlib import Path

from .layout import DEFAULT_LAYOUT


def add_state_source_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("state source")
    g.add_argument(
        "--state-source",
        choices=["autopilot", "vision"],
        default="autopilot",
        help="where position, velocity and height come from: the autopilot's estimate "
        "(LOCAL_POSITION_NED, DISTANCE_SENSOR) or the camera (markers + the autopilot's "
        "attitude and IMU) (default autopilot)",
    )
    g.add_argument(
        "--camera",
        metavar="URL",
        default=None,
        help="frame source for --state-source vision: udpin://HOST:PORT (the simulator's "
        "stream, `sitl vehicle --camera-out udpout://HOST:PORT`), a device index (0), a video "
        "file or a stream URL (cv2.VideoCapture)",
    )
    g.add_argument(
        "--camera-intrinsics",
        metavar="FILE.json",
        default=None,
        help="camera model for a cv2.VideoCapture source: K [fx, fy, cx, cy], dist, R_body_cam, "
        "mount_offset_frd_m (the simulator sends its own in the stream)",
    )
    g.add_argument(
        "--camera-latency",
        type=float,
        default=0.0,
        metavar="S",
        help="capture-to-read latency of a live cv2.VideoCapture camera [s] (default 0)",
    )
    g.add_argument(
        "--marker-layout",
        metavar="FILE.json",
        default=str(DEFAULT_LAYOUT),
        help="marker field on the ground (default scenarios/marker_field.json)",
    )
    g.add_argument(
        "--vision-attitude",
        choices=["fused", "mavlink", "pnp"],
        default="fused",
        help="rotation used for the position solve: roll/pitch from the autopilot and yaw from "
        "the markers (fused), all from the autopilot (mavlink), or all from PnP (default fused)",
    )
    g.add_argument(
        "--vision-flow",
        action="store_true",
        help="also estimate velocity by optical flow (Lucas-Kanade) and fuse it",
    )
    g.add_argument(
        "--vision-log",
        metavar="FILE.csv",
        default=None,
        help="per-frame vision log (estimate vs truth, cost); default: next to --log as "
        "NAME.vision.csv",
    )


def vision_log_path(args: argparse.Namespace) -> str | None:
    if args.vision_log:
        return args.vision_log
    if getattr(args, "log", None):
        p = Path(args.log)
        return str(p.with_name(p.stem + ".vision.csv"))
    return None


def build_state_source(args: argparse.Namespace):
    """The state source for the session (None = the autopilot's estimate). Opens the camera."""
    if args.state_source == "autopilot":
        if args.camera is not None:
            raise ValueError("--camera needs --state-source vision")
        return None
    if args.camera is None:
        raise ValueError("--state-source vision needs --camera URL")
    import cv2

    from .estimator import MarkerPoseEstimator, VisionConfig
    from .layout import MarkerLayout
    from .sources import CameraModel, open_source
    from .state_source import VisionStateSource

    cv2.setNumThreads(1)  # one frame at a time: threads only add contention
    camera = CameraModel.from_file(args.camera_intrinsics) if args.camera_intrinsics else None
    if camera is None and not args.camera.startswith("udpin://"):
        raise ValueError("a cv2.VideoCapture camera needs --camera-intrinsics FILE.json")
    layout = MarkerLayout.load(args.marker_layout)
    estimator = MarkerPoseEstimator(
        layout, VisionConfig(attitude=args.vision_attitude, flow=args.vision_flow)
    )
    source = open_source(args.camera, camera=camera, latency_s=args.camera_latency)
    return VisionStateSource(source, estimator, log_path=vision_log_path(args))
