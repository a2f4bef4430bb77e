"""Vision estimation: accuracy on rendered frames, the cv2.VideoCapture source, the state source."""

from __future__ import annotations

import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from test_camera import state  # noqa: E402

from controllers.vision.estimator import (  # noqa: E402
    MarkerPoseEstimator,
    VisionConfig,
    euler_from_r,
    r_from_euler,
    r_from_quat,
)
from controllers.vision.layout import MarkerLayout  # noqa: E402
from controllers.vision.sources import CameraModel, Frame, VideoCaptureSource  # noqa: E402
from harness.sensors.camera import CameraConfig, CameraRenderer  # noqa: E402


@pytest.fixture(scope="module")
def rig():
    cfg = CameraConfig()  # default effects: noise 2 DN, motion blur
    renderer = CameraRenderer(cfg, np.random.default_rng(3))
    return cfg, renderer, CameraModel.from_meta(cfg.metadata()), MarkerLayout.load()


def errors(rig, agl, attitude="fused", n=12, seed=0, lateral_m=1.5):
    _cfg, renderer, cam, layout = rig
    est = MarkerPoseEstimator(layout, VisionConfig(attitude=attitude))
    rng = np.random.default_rng(seed)
    alt, lat, misses = [], [], 0
    for k in range(n):
        pn, pe = rng.uniform(-lateral_m, lateral_m, 2)
        roll, pitch = rng.normal(0.0, 0.08, 2)
        s = state(n=pn, e=pe, agl=agl, roll=roll, pitch=pitch, yaw=rng.uniform(-3, 3),
                  rates=rng.normal(0, 0.2, 3))  # fmt: skip
        fix = est.estimate(Frame(renderer.render(s), 0.0, k, cam), r_from_quat(s.quat_wxyz))
        if not fix.ok:
            misses += 1
            continue
        alt.append(-fix.cg_m[2] - agl)
        lat.append(math.hypot(fix.cg_m[0] - pn, fix.cg_m[1] - pe))
    return np.array(alt), np.array(lat), misses


def test_euler_matrix_roundtrip():
    for r, p, y in ((0.1, -0.2, 2.5), (-0.4, 0.3, -1.0)):
        assert euler_from_r(r_from_euler(r, p, y)) == pytest.approx((r, p, y))


@pytest.mark.parametrize("agl", [2.0])
def test_accuracy_target_at_2m(rig, agl):
    """The issue's aim: altitude error <= 2 cm at 2 m, lateral <= 3 cm (every frame)."""
    alt, lat, misses = errors(rig, agl, n=20)
    assert misses == 0
    assert np.abs(alt).max() <= 0.02
    assert lat.max() <= 0.03


@pytest.mark.parametrize(("agl", "alt_tol", "lat_tol"), [(0.5, 0.02, 0.02), (1.0, 0.03, 0.03),
                                                         (5.0, 0.03, 0.03)])  # fmt: skip
def test_accuracy_over_heights(rig, agl, alt_tol, lat_tol):
    alt, lat, misses = errors(rig, agl, n=8, lateral_m=0.2 if agl < 1 else 1.5)
    assert misses <= 1
    assert np.sqrt(np.mean(alt**2)) <= alt_tol
    assert np.sqrt(np.mean(lat**2)) <= lat_tol


def test_pnp_only_without_attitude(rig):
    """Without the autopilot's attitude PnP alone still meets the target at 2 m."""
    alt, lat, misses = errors(rig, 2.0, attitude="pnp", n=10)
    assert misses == 0 and np.abs(alt).max() <= 0.02 and lat.max() <= 0.03


def test_fused_yaw_from_markers_and_attitude_bias(rig):
    """A 2 deg yaw error of the AHRS does not matter (yaw comes from the markers)."""
    _cfg, renderer, cam, layout = rig
    est = MarkerPoseEstimator(layout)
    s = state(n=0.4, e=-0.6, agl=2.0, roll=0.05, pitch=-0.03, yaw=1.0)
    prior = r_from_euler(0.05, -0.03, 1.0 + math.radians(2.0))
    fix = est.estimate(Frame(renderer.render(s), 0.0, 0, cam), prior)
    assert fix.ok and fix.yaw_vision_rad == pytest.approx(1.0, abs=math.radians(0.3))
    assert math.hypot(fix.cg_m[0] - 0.4, fix.cg_m[1] + 0.6) < 0.01


def test_optical_flow_velocity(rig):
    _cfg, renderer, cam, layout = rig
    est = MarkerPoseEstimator(layout, VisionConfig(flow=True))
    vel = np.array([0.6, -0.3])
    got = []
    for k in range(4):
        t = k / 30.0
        s = state(n=0.2 + vel[0] * t, e=0.1 + vel[1] * t, agl=1.5, yaw=0.3)
        fix = est.estimate(Frame(renderer.render(s), t, k, cam), r_from_quat(s.quat_wxyz))
        if fix.flow_vel_mps is not None:
            got.append(fix.flow_vel_mps[:2])
    assert len(got) == 3
    assert np.abs(np.mean(got, axis=0) - vel).max() < 0.05


def test_video_capture_source_on_a_written_file(rig, tmp_path):
    """Frames written with cv2.VideoWriter come back through VideoCaptureSource on vehicle time
    and give the pose they were rendered at."""
    cfg, renderer, cam, layout = rig
    path = tmp_path / "flight.avi"
    fps = 10.0
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps,
                             (cfg.width, cfg.height), isColor=True)  # fmt: skip
    assert writer.isOpened()
    truths = []
    for k in range(6):
        s = state(n=0.1 * k, e=-0.05 * k, agl=1.0 + 0.2 * k, yaw=0.2)
        truths.append(s)
        writer.write(cv2.cvtColor(renderer.render(s), cv2.COLOR_GRAY2BGR))
    writer.release()
    src = VideoCaptureSource(str(path), camera=cam)
    assert src.is_file
    est = MarkerPoseEstimator(layout)
    got = []
    t0 = 100.0  # vehicle time when the first step asks
    for step in range(40):  # 36 Hz steps over ~1.1 s of vehicle time
        t = t0 + step / 36.0
        for f in src.frames_for_step(t):
            got.append(f)
            assert f.capture_s <= t + 1e-9
    src.close()
    assert len(got) == 6
    assert [round((f.capture_s - t0) * fps) for f in got] == list(range(6))
    for f, s in zip(got, truths, strict=True):
        assert f.image.ndim == 2 and f.image.shape == (cfg.height, cfg.width)
        fix = est.estimate(f, r_from_quat(s.quat_wxyz))
        assert fix.ok
        assert -fix.cg_m[2] == pytest.approx(s.agl_m, abs=0.03)
        assert fix.cg_m[0] == pytest.approx(s.pos_ned_m[0], abs=0.03)
        assert fix.cg_m[1] == pytest.approx(s.pos_ned_m[1], abs=0.03)


def test_video_capture_source_rejects_missing_file(tmp_path):
    with pytest.raises(OSError):
        VideoCaptureSource(str(tmp_path / "none.avi"))


def test_state_source_replaces_position_and_logs_truth(rig, tmp_path):
    """The state source hands the policy vision position/height; the log has per-frame errors."""
    from controllers.link.estimate import Estimate
    from controllers.vision.state_source import VisionStateSource

    _cfg, renderer, cam, layout = rig

    class Frames:
        def __init__(self):
            self.k = 0

        def frames_for_step(self, t_s, t_ms=None):
            s = state(n=0.3, e=0.2, agl=1.5, t=t_s)
            truth = {"pos_m": [0.3, 0.2, -1.5], "agl_m": 1.5, "vel_ned_mps": [0, 0, 0]}
            self.k += 1
            return [Frame(renderer.render(s), t_s, self.k, cam, truth)]

        def close(self):
            pass

    log = tmp_path / "v.csv"
    src = VisionStateSource(Frames(), MarkerPoseEstimator(layout), log_path=str(log))
    q = np.array([1.0, 0, 0, 0])
    for k in range(10):
        t = k / 36.0
        est = Estimate(
            time_s=t, time_boot_ms=int(t * 1000 + 0.5), pos_ned_m=np.array([9.0, 9.0, -9.0]),
            vel_ned_mps=np.array([5.0, 5.0, 5.0]), accel_ned_mps2=np.zeros(3), quat_wxyz=q,
            euler_rad=np.zeros(3), rates_frd_radps=np.zeros(3), agl_m=9.0, agl_from_range=True,
            accel_from_imu=True, landed_state=2,
        )  # fmt: skip
        out = src.update(est)
    src.close()
    assert out.pos_ned_m == pytest.approx([0.3, 0.2, -1.5], abs=0.01)
    assert out.agl_m == pytest.approx(1.5, abs=0.01) and not out.agl_from_range
    assert np.abs(out.vel_ned_mps).max() < 0.05  # not the autopilot's 5 m/s
    rows = log.read_text().splitlines()
    assert len(rows) == 11
    header = rows[0].split(",")
    last = dict(zip(header, rows[-1].split(","), strict=True))
    assert abs(float(last["err_agl_m"])) < 0.01 and float(last["err_lateral_m"]) < 0.01


def test_state_source_gates_arming_and_reports_lost_fix(rig):
    from controllers.link.estimate import Estimate
    from controllers.vision.state_source import VisionStateSource

    _, renderer, cam, layout = rig

    class Frames:
        blind = False

        def frames_for_step(self, t_s, t_ms=None):
            s = state(agl=1.0 if not self.blind else 20.0, t=t_s)
            return [Frame(renderer.render(s), t_s, 0, cam)]

        def close(self):
            pass

    frames = Frames()
    src = VisionStateSource(frames, MarkerPoseEstimator(layout), lost_land_s=1.0)
    assert not src.ready and src.problem(0.0) is None
    q = np.array([1.0, 0, 0, 0])
    for k in range(120):
        t = k / 36.0
        frames.blind = k >= 36  # 20 m up: the markers are too small to read
        est = Estimate(
            time_s=t, time_boot_ms=int(t * 1000 + 0.5), pos_ned_m=np.zeros(3),
            vel_ned_mps=np.zeros(3), accel_ned_mps2=np.zeros(3), quat_wxyz=q,
            euler_rad=np.zeros(3), rates_frd_radps=np.zeros(3), agl_m=0.0, agl_from_range=False,
            accel_from_imu=True, landed_state=2,
        )  # fmt: skip
        src.update(est)
        if k == 0:
            assert src.ready
        if k == 60:
            assert src.problem(t) is None
    assert "no marker fix" in src.problem(t)


def test_fly_cli_state_source_usage_errors(capsys, tmp_path):
    from controllers.cli import main

    assert main(["pid", "--state-source", "vision"]) == 2
    assert "--camera" in capsys.readouterr().err
    assert main(["pid", "--camera", "udpin://127.0.0.1:0"]) == 2
    assert "--state-source vision" in capsys.readouterr().err
    video = tmp_path / "v.avi"
    assert main(["pid", "--state-source", "vision", "--camera", str(video)]) == 2
    assert "--camera-intrinsics" in capsys.readouterr().err


def test_vision_package_never_imports_harness():
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import sys, controllers.vision.options, controllers.vision.state_source, "
        "controllers.vision.sources, controllers.vision.estimator, controllers.vision.layout;"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('harness', 'aircraft')];"
        "assert not bad, bad"
    )
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
