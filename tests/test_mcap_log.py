"""run.mcap: read back with the mcap reader, channels / counts / time order against truth.csv."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from sitl_cli import run_args

from harness.runner import mcap_log
from harness.runner.cli import run_command
from harness.runner.mcap_log import quat_enu_flu, write_mcap
from harness.scenario.metrics import RunData, SetpointSchedule, read_csv_columns

ROOT = Path(__file__).resolve().parents[1]
PID_HOVER = ROOT / "scenarios" / "pid_hover.toml"


def _read(path: Path):
    """(summary, [(topic, schema name, log_time, decoded)]) in file order."""
    from mcap.decoder import DecoderFactory
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders

    class JsonDecoders(DecoderFactory):
        def decoder_for(self, message_encoding, schema):
            return json.loads if message_encoding == "json" else None

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[ProtobufDecoders(), JsonDecoders()])
        summary = reader.get_summary()
        rows = [
            (channel.topic, schema.name, message.log_time, decoded)
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=False
            )
        ]
    return summary, rows


def _synthetic(n: int = 200, cut: bool = False) -> RunData:
    t = np.arange(n) / 36.0
    truth = {
        "time_s": t, "north_m": 0.1 * t, "east_m": -0.2 * t, "down_m": -np.minimum(t, 2.0),
        "alt_m": np.minimum(t, 2.0), "agl_m": np.minimum(t, 2.0) + 0.06,
        "roll_rad": 0.01 * np.sin(t), "pitch_rad": np.zeros(n), "yaw_rad": 0.3 * np.ones(n),
        "thrust_cmd_norm": np.full(n, 0.6), "mode": np.array(["OFFBOARD"] * n),
        "event": np.array(["" if i != 50 else "push starts" for i in range(n)]),
    }  # fmt: skip
    ctl = {
        "t_s": t, "pos_n_m": 0.1 * t, "pos_e_m": -0.2 * t, "pos_d_m": -np.minimum(t, 2.0),
        "roll_rad": np.zeros(n), "pitch_rad": np.zeros(n), "yaw_rad": np.zeros(n),
        "cmd_thrust_norm": np.full(n, 0.6), "reward": np.where(t > 1, -0.1, np.nan),
        "w_out_norm": 0.01 * t, "phase": np.array(["learning"] * n),
        "event": np.array(["a;b" if i == 10 else "" for i in range(n)]),
    }  # fmt: skip
    return RunData(truth, SetpointSchedule.constant(2.0), n / 36.0, ctl)


def test_quaternion_is_flu_in_enu():
    # nose north, level: FLU x (forward) is ENU +y (north); rolled right: FLU y (left) goes up
    for roll, yaw, fwd, left in ((0.0, 0.0, (0, 1, 0), (-1, 0, 0)), (0.3, 0.0, (0, 1, 0), None)):
        w, x, y, z = quat_enu_flu(np.array([roll]), np.array([0.0]), np.array([yaw]))[0]
        r = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])  # fmt: skip
        assert r[:, 0] == pytest.approx(fwd, abs=1e-12)
        if left is not None:
            assert r[:, 1] == pytest.approx(left, abs=1e-12)
        else:  # right wing down: the left wing (FLU +y) rises
            assert r[2, 1] == pytest.approx(math.sin(roll), abs=1e-12)


def test_round_trip_channels_counts_order_and_values(tmp_path):
    data = _synthetic()
    events = [{"type": "push", "t_s": 1.0, "end_s": 1.5}]
    stats = write_mcap(data, tmp_path / "run.mcap", scenario_events=events)
    summary, rows = _read(tmp_path / "run.mcap")
    n = data.truth["time_s"].size
    counts = {
        summary.channels[k].topic: v for k, v in summary.statistics.channel_message_counts.items()
    }
    assert counts == stats.counts
    for topic in ("/vehicle/pose", "/tf", "/vehicle/location", "/truth", "/estimate",
                  "/estimate/pose", "/controller/command", "/controller/signals"):  # fmt: skip
        assert counts[topic] == n, topic
    # scenario start/end + the vehicle's event + the controller's two
    assert counts["/events"] == 5 and counts["/setpoint"] == 1
    times = [r[2] for r in rows]
    assert times == sorted(times)  # one time-ordered stream
    truth_ns = [round(t * 1e9) for t in data.truth["time_s"]]
    pose = [r for r in rows if r[0] == "/vehicle/pose"]
    assert [r[2] for r in pose] == truth_ns and pose[0][1] == "foxglove.PoseInFrame"
    p = pose[100][3].pose.position
    assert (p.x, p.y, p.z) == pytest.approx((-0.2 * 100 / 36, 0.1 * 100 / 36, 2.0))
    tf = next(r for r in rows if r[0] == "/tf")
    assert tf[1] == "foxglove.FrameTransform" and tf[3].child_frame_id == "base_link"
    sig = [r[3] for r in rows if r[0] == "/controller/signals"]
    assert sig[0]["reward"] is None and sig[-1]["reward"] == -0.1  # nan -> null, valid JSON
    assert sig[0]["phase"] == "learning" and "cmd_thrust_norm" not in sig[0]
    logs = [(r[2], r[3].name, r[3].message) for r in rows if r[0] == "/events"]
    assert ("controller", "a") in [(s, m) for _, s, m in logs]
    assert [m for _, _, m in logs if m.startswith("push")] == [
        "push starts",
        "push starts",
        "push ends",
    ]


def test_truncated_truth_and_an_unfinished_file_stay_readable(tmp_path):
    """A run stopped early: its rows are written; a file cut before its summary (writer killed)
    still gives its flushed chunks to a reader that does not seek."""
    from mcap.reader import NonSeekingReader

    text = "time_s,north_m,east_m,down_m,roll_rad,pitch_rad,yaw_rad\n"
    text += "".join(f"{k / 36},0,0,{-k / 360},0,0,0\n" for k in range(3000)) + "83.3,0,0"
    (tmp_path / "truth.csv").write_text(text)
    data = RunData(read_csv_columns(tmp_path / "truth.csv"), SetpointSchedule.constant(1.0), 90)
    stats = write_mcap(data, tmp_path / "run.mcap")
    assert stats.counts["/vehicle/pose"] == 3000
    raw = (tmp_path / "run.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(raw[: len(raw) * 2 // 3])
    with open(tmp_path / "cut.mcap", "rb") as fh:
        got = 0
        try:
            for _s, _c, _m in NonSeekingReader(fh).iter_messages(log_time_order=False):
                got += 1
        except Exception:  # the cut record at the end
            pass
    assert got > 1000


def test_missing_package_is_one_line_naming_the_install(tmp_path, monkeypatch, capsys):
    import importlib.util

    from harness.runner.views import write_views

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "mcap" else real(n, *a)
    )
    evaluation = type("E", (), {"data": _synthetic(20)})()
    ctl = type("C", (), {"command": ["fly", "pid"]})()
    scenario = type("S", (), {"events": (), "name": "x", "seed": 0, "path": None,
                              "controller": ctl})()  # fmt: skip
    paths = type("P", (), {"mcap": tmp_path / "run.mcap", "tlog": tmp_path / "none.tlog",
                           "replay_html": tmp_path / "replay.html"})()  # fmt: skip
    took = write_views(scenario, paths, evaluation, mcap=True, replay=False)
    err = capsys.readouterr().err.strip().splitlines()
    assert "mcap" not in took and not (tmp_path / "run.mcap").exists()
    assert len(err) == 1 and "'mcap'" in err[0] and "pip install" in err[0], err
    assert mcap_log.INSTALL_HINT.split(":")[0] in err[0]


def test_sitl_run_writes_run_mcap_matching_truth_csv(tmp_path):
    """A real (short) sitl run: the default writes run.mcap; every truth row is a pose, the
    tlog's sensors are there, and the CSVs are what they are without it (same bytes)."""
    text = PID_HOVER.read_text().replace("duration_s = 90.0", "duration_s = 12.0")
    text = text.replace("[30, 90]", "[8, 12]").replace("[10, 90]", "[8, 12]")
    sc = tmp_path / "short.toml"
    sc.write_text(text)
    assert run_command(run_args(sc, tmp_path / "a", no_plots=True, no_replay=True)) == 0
    assert run_command(run_args(sc, tmp_path / "b", no_plots=True, mcap=False)) == 0
    a, b = tmp_path / "a", tmp_path / "b"
    assert not (b / "run.mcap").exists()
    for name in ("truth.csv", "controller.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    summary, rows = _read(a / "run.mcap")
    truth = read_csv_columns(a / "truth.csv")
    counts = {
        summary.channels[k].topic: v for k, v in summary.statistics.channel_message_counts.items()
    }
    assert counts["/vehicle/pose"] == counts["/truth"] == truth["time_s"].size
    assert counts["/mavlink/HIGHRES_IMU"] > 10 * 30 and counts["/mavlink/DISTANCE_SENSOR"] > 0
    pose_t = [r[2] for r in rows if r[0] == "/vehicle/pose"]
    assert pose_t == [round(t * 1e9) for t in truth["time_s"]]
    assert [r[2] for r in rows] == sorted(r[2] for r in rows)
    alt = [r[3].pose.position.z for r in rows if r[0] == "/vehicle/pose"]
    assert np.allclose(alt, truth["alt_m"], atol=1e-6)
    s = json.loads((a / "summary.json").read_text())
    assert s["files"]["mcap"] == "run.mcap"


def test_vision_camera_frames_are_compressed_images(tmp_path):
    data = _synthetic(360)
    cam = mcap_log.CameraSource(ROOT / "scenarios" / "vision_hover.camera.toml", rate_hz=10.0)
    write_mcap(data, tmp_path / "run.mcap", camera=cam)
    _summary, rows = _read(tmp_path / "run.mcap")
    frames = [r for r in rows if r[0] == "/camera/image"]
    assert len(frames) == 100 and frames[0][1] == "foxglove.CompressedImage"
    assert frames[0][3].format == "jpeg" and frames[0][3].data[:2] == b"\xff\xd8"
    assert [r[0] for r in rows].count("/camera/calibration") == 1
