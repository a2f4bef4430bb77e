"""The synthetic camera: geometry of the rendering, effects, determinism, the frame stream."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from harness.camera_stream import KIND_DROP, CameraPlugin, pack_message  # noqa: E402
from harness.dynamics.frames import euler_to_quat  # noqa: E402
from harness.dynamics.state import VehicleState  # noqa: E402
from harness.sensors.camera import (  # noqa: E402
    CameraConfig,
    CameraRenderer,
    MarkerField,
    aruco_dictionary,
    load_camera_file,
    project,
)

REST_AGL_M = 0.0633


def state(n=0.0, e=0.0, agl=2.0, roll=0.0, pitch=0.0, yaw=0.0, t=0.0, rates=(0, 0, 0)):
    z = np.zeros(3)
    return VehicleState(
        time_s=t, pos_ned_m=np.array([n, e, -(agl - REST_AGL_M)]), vel_ned_mps=z,
        accel_ned_mps2=z, quat_wxyz=euler_to_quat(roll, pitch, yaw),
        euler_rad=np.array([roll, pitch, yaw]), rates_frd_radps=np.array(rates, float),
        specific_force_frd_mps2=z, agl_m=agl, lat_deg=0.0, lon_deg=0.0, alt_msl_m=0.0,
        motor_cmd_norm=np.zeros(4), thrust_n=0.0, ground_effect_gain=1.0, on_ground=False,
    )  # fmt: skip


@pytest.fixture(scope="module")
def clean():
    cfg = CameraConfig(noise_std=0.0, motion_blur=False)
    return cfg, CameraRenderer(cfg, np.random.default_rng(0))


def detect(img, layout):
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(aruco_dictionary(layout.dictionary), params)
    corners, ids, _ = det.detectMarkers(img)
    by_id = layout.by_id()
    if ids is None:
        return []
    return [(by_id[int(i)], c.reshape(4, 2)) for c, i in zip(corners, ids.ravel(), strict=True)
            if int(i) in by_id]  # fmt: skip


def test_nadir_projection_axes(clean):
    """Level, heading north: the ground below is at the principal point, north is up, east right."""
    cfg, r = clean
    pose = r.pose(state(n=1.0, e=-0.5, agl=2.0))
    cx, cy = cfg.principal_point
    below = pose.center_m * np.array([1, 1, 0])
    offsets = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]])
    uv = project(cfg, pose, below + offsets)
    assert uv[0] == pytest.approx([cx, cy], abs=1e-9)
    height = -pose.center_m[2]
    assert uv[1] == pytest.approx([cx, cy - cfg.fy * 0.5 / height], abs=1e-9)  # north = up
    assert uv[2] == pytest.approx([cx + cfg.fx * 0.5 / height, cy], abs=1e-9)  # east = right
    assert height == pytest.approx(2.0 - cfg.mount_offset_frd_m[2])


@pytest.mark.parametrize(
    "pose",
    [
        dict(n=0.3, e=-0.2, agl=2.0),
        dict(n=-0.7, e=0.4, agl=1.2, roll=0.12, pitch=-0.08, yaw=0.9),
        dict(n=1.1, e=1.3, agl=4.0, roll=-0.05, pitch=0.1, yaw=-2.5),
        dict(n=0.0, e=0.0, agl=0.3, yaw=0.4),
    ],
)
def test_markers_land_at_predicted_pixels(clean, pose):
    """Rendered marker corners (found by ArUco) are where the pinhole model projects them."""
    cfg, r = clean
    s = state(**pose)
    img = r.render(s)
    found = detect(img, r.layout)
    assert len(found) >= 1
    errs = np.concatenate([c - project(cfg, r.pose(s), m.corners_m()) for m, c in found])
    assert np.abs(errs).mean() < 0.5  # sub-pixel: no half-pixel shift, no flipped axis
    assert np.abs(errs).max() < 1.5
    assert np.abs(errs.mean(axis=0)).max() < 0.25  # no systematic offset


def test_mip_level_follows_height(clean):
    _, r = clean
    levels = []
    for agl in (0.3, 1.0, 2.0, 5.0):
        r.render(state(agl=agl))
        levels.append(r.last_level)
    assert levels == sorted(levels) and levels[0] == 0 and levels[-1] >= 2


def test_extreme_tilt_shows_sky_not_mirrored_ground(clean):
    cfg, r = clean
    img = r.render(state(agl=2.0, pitch=1.2))  # optical axis 21 deg below the horizon
    assert (img == cfg.sky_value).mean() > 0.05


def test_effects_exposure_blur_noise():
    base = CameraConfig(noise_std=0.0, motion_blur=False)
    s = state(agl=1.5, rates=(0.0, 2.0, 0.0))
    ref = CameraRenderer(base).render(s).astype(float)
    dark = CameraRenderer(CameraConfig(noise_std=0.0, motion_blur=False, exposure_gain=0.5))
    assert dark.render(s).mean() == pytest.approx(0.5 * ref.mean(), rel=0.02)
    blur = CameraRenderer(CameraConfig(noise_std=0.0, exposure_time_s=0.01))
    img = blur.render(s).astype(float)
    assert blur.last_blur_px == pytest.approx(200 * 2.0 * 0.01, rel=1e-6)  # f * q * t_exp
    assert np.abs(np.diff(img, axis=0)).mean() < np.abs(np.diff(ref, axis=0)).mean()
    k = CameraRenderer.blur_kernel(3.0, -4.0)
    assert k.sum() == pytest.approx(1.0) and (k > 0).sum() >= 5
    noisy = CameraRenderer(CameraConfig(noise_std=3.0, motion_blur=False), np.random.default_rng(1))
    diff = noisy.render(s).astype(float) - ref
    assert diff.std() == pytest.approx(3.0, rel=0.2)


def sink_plugin(cfg: CameraConfig, seed: int):
    sent: list[bytes] = []
    plugin = CameraPlugin(cfg, None, seed=seed, sink=sent.append)
    plugin._tick_s = 1.0 / 36.0
    return plugin, sent


def run_plugin(plugin, ticks: int):
    for k in range(ticks):
        t = k / 36.0
        s = state(agl=1.0 + 0.01 * k, t=t, rates=(0.3, 0.0, 0.0))
        plugin.on_tick_start(t, s)
        plugin.before_publish(t, s, s)


def test_same_seed_same_frames_other_seed_differs():
    cfg = CameraConfig(noise_std=2.0, drop_prob=0.2)
    streams = []
    for seed in (5, 5, 6):
        p, sent = sink_plugin(cfg, seed)
        run_plugin(p, 40)
        streams.append(b"".join(sent))
    assert streams[0] == streams[1]
    assert streams[0] != streams[2]


def decode_all(datagrams):
    from controllers.vision.sources import SimStreamSource

    src = SimStreamSource(None)  # no socket: feed the datagrams directly
    frames = [f for d in datagrams for f in src.feed(d)]
    return src, frames


@pytest.mark.parametrize("encoding", ["raw", "png", "jpeg"])
def test_stream_roundtrip_harness_to_controller(encoding):
    cfg = CameraConfig(encoding=encoding, noise_std=0.0)
    p, sent = sink_plugin(cfg, 0)
    run_plugin(p, 4)  # captures at ticks 0, 2, 3 (30 Hz on a 36 Hz tick)
    src, frames = decode_all(sent)
    assert [round(f.capture_s * 36) for f in frames] == [0, 2, 3]
    assert src.next_deliver_ms == int(4 / 36 * 1000 + 0.5)  # the tick of the next capture
    img = p.renderer.render(state(agl=1.0 + 0.03, t=3 / 36, rates=(0.3, 0, 0)))
    tol = {"raw": 0, "png": 0, "jpeg": 12}[encoding]
    assert np.abs(frames[-1].image.astype(int) - img.astype(int)).mean() <= tol
    assert frames[0].camera.k[0, 0] == cfg.fx
    assert frames[0].truth["agl_m"] == pytest.approx(1.0)
    if encoding == "raw":
        assert len(sent) == 3 * 2  # 76.8 kB: two datagrams per frame


def test_drop_and_latency_timing():
    cfg = CameraConfig(drop_prob=1.0, latency_s=0.05)
    p, sent = sink_plugin(cfg, 0)
    run_plugin(p, 6)
    src, frames = decode_all(sent)
    assert frames == [] and src.stats.drops >= 3
    import struct

    kinds = [struct.unpack_from("<4sBB", d)[2] for d in sent]
    assert set(kinds) == {KIND_DROP}
    # a frame captured at tick 0 with 50 ms latency is delivered at tick 2 (55.6 ms)
    cfg = CameraConfig(latency_s=0.05, noise_std=0.0)
    p, sent = sink_plugin(cfg, 0)
    run_plugin(p, 1)
    assert sent == []
    for k in (1, 2):
        s = state(t=k / 36.0)
        t = s.time_s
        p.before_publish(t, s, s)
    _, frames = decode_all(sent)
    assert frames[0].capture_s == 0.0
    assert frames[0].meta["deliver_ms"] == 56


def test_pack_message_chunks_and_limits():
    dgrams = pack_message(0, 7, {"a": 1}, b"x" * 130000)
    assert len(dgrams) == 3 and all(len(d) <= 60000 + 16 for d in dgrams)


def test_camera_file_and_schedule(tmp_path):
    f = tmp_path / "cam.toml"
    f.write_text(
        "[camera]\nnoise_std = 1.0\nrate_hz = 15\n"
        "[[camera.schedule]]\nt_s = 0.1\nexposure_gain = 0.4\ndrop_prob = 0.5\n"
    )
    cfg, schedule = load_camera_file(f)
    assert cfg.noise_std == 1.0 and cfg.rate_hz == 15
    assert schedule == [(0.1, {"exposure_gain": 0.4, "drop_prob": 0.5})]
    p = CameraPlugin(cfg, None, schedule=schedule, sink=lambda d: None)
    p.on_tick_start(0.2, state())
    assert p.config.exposure_gain == 0.4 and p.renderer.config.drop_prob == 0.5
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera]\nfocal = 3\n")
    with pytest.raises(ValueError, match="unknown camera setting"):
        load_camera_file(bad)


def test_layout_on_texture_grid_and_shared_with_controllers():
    from controllers.vision.layout import MarkerLayout as CtlLayout

    h = MarkerField.load()
    c = CtlLayout.load()
    assert len(h.markers) == len(c.ids) > 100
    for m, corners in zip(h.markers, c.corners_m, strict=True):
        assert np.allclose(m.corners_m(), corners)


def test_runner_wires_the_camera_for_vision_scenarios(tmp_path):
    from harness.runner.launcher import add_camera_stream
    from harness.scenario import load_scenario

    text = (
        '[scenario]\nname = "v"\nduration_s = 5\n[controller]\ncommand = "fly pid {extra}"\n'
        "[[setpoints]]\nt_s = 0\nalt_m = 1\n"
    )
    plain = tmp_path / "plain.toml"
    plain.write_text(text.format(extra=""))
    ctl, veh = ["fly"], ["sitl"]
    assert add_camera_stream(load_scenario(plain), ctl, veh, avoid_port=1) is None
    assert ctl == ["fly"] and veh == ["sitl"]
    vis = tmp_path / "vis.toml"
    vis.write_text(text.format(extra="--state-source vision"))
    (tmp_path / "vis.camera.toml").write_text("[camera]\nnoise_std = 1.0\n")
    port = add_camera_stream(load_scenario(vis), ctl, veh, avoid_port=1)
    assert ctl[-2:] == ["--camera", f"udpin://127.0.0.1:{port}"]
    assert veh[1:] == ["--camera-out", f"udpout://127.0.0.1:{port}",
                       "--camera-config", str(tmp_path / "vis.camera.toml")]  # fmt: skip
