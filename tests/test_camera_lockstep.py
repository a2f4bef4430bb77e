"""Frame / telemetry alignment in lockstep: the frame of a tick is there when its telemetry is.

A real ``sitl vehicle --camera-out`` process in lockstep against a pymavlink peer that reads the
camera with the controller's own :class:`~controllers.vision.sources.SimStreamSource` at every
LOCAL_POSITION_NED, exactly as ``fly --state-source vision`` does.
"""

from __future__ import annotations

import pytest

pytest.importorskip("cv2")

from mavpeer import Peer, free_udp_port, start_vehicle

from controllers.vision.sources import SimStreamSource


def fly_with_camera(tmp_path, camera_toml: str = "", duration_s: float = 3.0):
    peer = Peer()
    cam_port = free_udp_port()
    while cam_port == peer.port:
        cam_port = free_udp_port()
    src = SimStreamSource(f"udpin://127.0.0.1:{cam_port}", wait_wall_s=2.0)
    extra = ["--clock", "lockstep", "--lockstep-start", "wait", "--duration", str(duration_s),
             "--camera-out", f"udpout://127.0.0.1:{cam_port}", "--noise-free"]  # fmt: skip
    if camera_toml:
        f = tmp_path / "cam.toml"
        f.write_text(camera_toml)
        extra += ["--camera-config", str(f)]
    proc = start_vehicle(peer.port, *extra)
    steps = []  # (time_boot_ms, [frames])
    try:
        for msg in peer.messages(timeout_s=20.0):
            if msg.get_type() != "LOCAL_POSITION_NED":
                continue
            frames = src.frames_for_step(msg.time_boot_ms / 1000.0, msg.time_boot_ms)
            steps.append((msg.time_boot_ms, frames, msg))
            if msg.time_boot_ms >= duration_s * 1000:
                break
            peer.answer_climb(msg, len(steps), target_alt_m=1.0)
    finally:
        proc.wait(timeout=30)
        peer.close()
    assert proc.returncode == 0, proc.stderr.read().decode()
    stats = src.stats
    src.close()
    return steps, stats


def capture_ticks(duration_s: float, rate_hz: float = 30.0, hz: float = 36.0) -> list[int]:
    ticks, nxt = [], 0.0
    for k in range(round(duration_s * hz) + 1):
        t = k / hz
        if t + 1e-9 >= nxt:
            ticks.append(k)
            while nxt <= t + 1e-9:
                nxt += 1.0 / rate_hz
    return ticks


def test_frame_of_each_tick_arrives_before_its_telemetry(tmp_path):
    steps, stats = fly_with_camera(tmp_path)
    expected = set(capture_ticks(3.0))
    assert len(steps) == 3 * 36 + 1
    for k, (t_ms, frames, msg) in enumerate(steps):
        assert t_ms == int(k / 36.0 * 1000 + 0.5)
        if k in expected:
            assert len(frames) == 1, f"tick {k}: {len(frames)} frames"
            f = frames[0]
            assert f.meta["capture_ms"] == t_ms == f.meta["deliver_ms"]
            # the frame shows the state of this very tick (truth in the metadata vs telemetry)
            # (noise-free: LOCAL_POSITION_NED = truth; the frame's D is from the ground, not start)
            assert f.truth["pos_m"][0] == pytest.approx(msg.x, abs=1e-4)
            assert f.truth["agl_m"] == pytest.approx(0.0633 - msg.z, abs=1e-3)
            assert f.truth["vel_ned_mps"][2] == pytest.approx(msg.vz, abs=1e-4)
        else:
            assert frames == []
    assert stats.frames == len(expected) and stats.wait_timeouts == 0


def test_latency_and_drops_stay_aligned(tmp_path):
    steps, stats = fly_with_camera(
        tmp_path, '[camera]\nlatency_s = 0.05\ndrop_prob = 0.3\nencoding = "jpeg"\n'
    )
    captured = capture_ticks(3.0)
    got = {f.meta["capture_ms"]: (t_ms, f) for t_ms, frames, _ in steps for f in frames}
    assert stats.wait_timeouts == 0
    assert stats.frames + stats.drops >= len(captured) - 3  # the last ones are still in flight
    assert 0.15 < stats.drops / (stats.frames + stats.drops) < 0.45
    for capture_ms, (t_ms, f) in got.items():
        assert f.meta["deliver_ms"] == t_ms  # used at the tick it was delivered
        assert 50 <= t_ms - capture_ms <= 50 + 28  # latency rounded up to a control tick
