"""``sitl run`` with stand-in processes: launcher, exit codes, artefacts, summary, plots.

The stand-ins are tiny scripts written by the tests: a controller that binds its udpin port and
logs, and a vehicle that writes truth.csv, prints progress lines and falls back to LAND when the
controller's port stops answering (ICMP port unreachable). The real two-process runs are in
``test_sitl_run_e2e.py``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
from sitl_cli import run_args

from harness.runner.cli import run_command
from harness.runner.launcher import (
    RunPaths,
    VehicleOptions,
    controller_argv,
    free_udp_port,
    last_line,
    vehicle_argv,
)
from harness.scenario import load_scenario, loads_scenario
from harness.scenario.metrics import read_csv_columns

ROOT = Path(__file__).resolve().parents[1]

FAKE_CONTROLLER = textwrap.dedent(
    """
    import argparse, os, signal, socket, sys, time
    p = argparse.ArgumentParser()
    p.add_argument("--connect"); p.add_argument("--log"); p.add_argument("--duration")
    p.add_argument("--setpoint-schedule")
    a, _ = p.parse_known_args()
    host, port = a.connect.split("://")[1].rsplit(":", 1)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind((host, int(port)))
    s.settimeout(0.02)
    stop = False
    def on_int(*_):
        global stop
        stop = True
    signal.signal(signal.SIGINT, on_int)
    crash_after = float(os.environ.get("FAKE_CTRL_CRASH_AFTER_PACKETS", "inf"))
    with open(a.log, "w") as log:
        log.write("time_s,step_latency_ms\\n")
        n = 0
        while not stop:
            try:
                data = s.recv(100)
            except socket.timeout:
                continue
            n += 1
            log.write(f"{float(data.decode() or 0):.3f},0.25\\n"); log.flush()
            if n >= crash_after:
                print("fake: giving up after", n, "packets", flush=True)
                os._exit(3)
    sys.exit(0)
    """
)

FAKE_VEHICLE = textwrap.dedent(
    """
    import argparse, os, socket, sys, time
    p = argparse.ArgumentParser()
    for f in ("--duration", "--truth-csv", "--tlog", "--mavlink", "--control-hz", "--seed"):
        p.add_argument(f)
    p.add_argument("--progress", action="store_true")
    a, _ = p.parse_known_args()
    mode_env = os.environ.get("FAKE_VEHICLE_MODE", "")
    host, port = a.mavlink.split("://")[1].rsplit(":", 1)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.connect((host, int(port)))
    hz, dur = float(a.control_hz), float(a.duration)
    open(a.tlog, "wb").close()
    alt, mode, lost = 0.0, "POSCTL", False
    with open(a.truth_csv, "w") as f:
        f.write("time_s,north_m,east_m,down_m,alt_m,roll_rad,pitch_rad,thrust_cmd_norm,"
                "motor1_norm,agl_m,on_ground,armed,mode,crashed,event\\n")
        for k in range(int(round(dur * hz)) + 1):
            t = k / hz
            event = ""
            if k % int(hz) == 0:
                if a.progress:
                    print(f"progress t_s={t:.3f} rtf=100.0", flush=True)
                try:
                    s.send(f"{t}".encode())
                    s.send(f"{t}".encode())
                except ConnectionRefusedError:
                    if mode_env == "stall_on_loss":
                        time.sleep(3600)
                    if not lost:
                        lost, event = True, "failsafe:land"
                time.sleep(0.01)
                if mode_env == "hang" and t >= 2:
                    time.sleep(3600)
                if mode_env == "fail" and t >= 3:
                    print("fake vehicle: giving up", file=sys.stderr, flush=True)
                    sys.exit(4)
            if lost:
                mode = "LAND"; alt = max(0.0, alt - 0.5 / hz)
            else:
                mode = "OFFBOARD" if t > 1 else "POSCTL"; alt = min(2.0, t * 0.5)
            f.write(f"{t},0.0,0.0,{-alt},{alt},0.0,0.0,0.6,0.6,{alt},{int(alt <= 0)},1,"
                    f"{mode},0,{event}\\n")
            if k % int(hz) == 0:
                f.flush()
    """
)


@pytest.fixture()
def fakes(tmp_path):
    ctl = tmp_path / "fake_ctl.py"
    ctl.write_text(FAKE_CONTROLLER)
    veh = tmp_path / "fake_vehicle.py"
    veh.write_text(FAKE_VEHICLE)
    return ctl, [sys.executable, str(veh)]


def write_scenario(tmp_path, ctl: Path, extra: str = "", duration: float = 20.0) -> Path:
    p = tmp_path / "fake.toml"
    p.write_text(
        textwrap.dedent(
            f"""
            [scenario]
            name = "fake"
            duration_s = {duration}
            [vehicle]
            control_hz = 36
            [controller]
            command = [{json.dumps(sys.executable)}, {json.dumps(str(ctl))}, "--setpoint-alt", "2"]
            [[criteria]]
            expr = "rmse_alt_m < 0.05 over [10, end]"
            [[criteria]]
            expr = "not crashed"
            """
        )
        + extra
    )
    return p


def run(scenario, out, vehicle_prefix, on_progress=None, **kw) -> int:
    return run_command(
        run_args(scenario, out, **kw), on_progress=on_progress, vehicle_prefix=vehicle_prefix
    )


def summary_of(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_passing_run_writes_all_artefacts(tmp_path, fakes):
    ctl, veh = fakes
    out = tmp_path / "out"
    assert run(write_scenario(tmp_path, ctl), out, veh) == 0
    s = summary_of(out)
    assert s["passed"] is True
    assert s["scenario"]["name"] == "fake" and len(s["scenario"]["sha256"]) == 64
    assert s["seed"] == 0
    assert set(s["versions"]) >= {"smp-sitl", "python", "jsbsim", "pymavlink", "numpy"}
    assert s["sim_time_s"] == pytest.approx(20.0)
    assert s["wall_time_s"] > 0 and s["realtime_factor"] > 0
    assert [c["verdict"] for c in s["criteria"]] == ["pass", "pass"]
    c0 = s["criteria"][0]
    assert c0["value"] == pytest.approx(0.0) and c0["threshold"] == 0.05 and c0["op"] == "<"
    assert c0["window_s"] == [10.0, 20.0]
    assert s["metrics"]["crashed"]["value"] is False
    assert s["metrics"]["time_to_takeoff_s"]["value"] == pytest.approx(0.2, abs=0.05)
    assert s["metrics"]["controller_step_latency_ms"]["value"] == pytest.approx(0.25)
    assert s["exit_codes"]["vehicle"] == 0
    assert s["processes"]["controller"]["stopped_by"] == "runner"
    assert s["failures"] == []
    for name in ("truth.csv", "controller.csv", "vehicle.tlog", "vehicle.log", "controller.log"):
        assert (out / name).is_file(), name
    for name in ("altitude", "thrust", "attitude", "lateral"):
        png = out / "plots" / f"{name}.png"
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "--connect" in s["processes"]["controller"]["argv"]
    assert s["processes"]["vehicle"]["argv"][-2:] == ["--speed", "0"]


def test_seed_override_and_no_plots(tmp_path, fakes):
    ctl, veh = fakes
    out = tmp_path / "out"
    assert run(write_scenario(tmp_path, ctl), out, veh, seed=42, no_plots=True) == 0
    s = summary_of(out)
    assert s["seed"] == 42
    argv = s["processes"]["vehicle"]["argv"]
    assert argv[argv.index("--seed") + 1] == "42"
    assert not (out / "plots").exists()


def test_failing_criterion_exits_1(tmp_path, fakes):
    ctl, veh = fakes
    extra = '[[criteria]]\nexpr = "max_abs_alt_err_m < 0.01"\n'
    out = tmp_path / "out"
    assert run(write_scenario(tmp_path, ctl, extra), out, veh) == 1
    s = summary_of(out)
    assert s["passed"] is False
    assert s["criteria"][2]["verdict"] == "fail" and s["criteria"][2]["value"] == pytest.approx(2)
    assert any("max_abs_alt_err_m" in f for f in s["failures"])


def test_controller_crash_mid_run_exits_1_with_complete_logs(tmp_path, fakes, monkeypatch):
    ctl, veh = fakes
    monkeypatch.setenv("FAKE_CTRL_CRASH_AFTER_PACKETS", "16")  # two packets per sim second
    out = tmp_path / "out"
    scen = write_scenario(tmp_path, ctl, '[[criteria]]\nexpr = "failsafe_triggered"\n')
    assert run(scen, out, veh) == 1
    s = summary_of(out)
    assert s["passed"] is False
    ctl_out = s["processes"]["controller"]
    assert ctl_out["failed"] and ctl_out["exit_code"] == 3
    assert any("controller exited with code 3" in f for f in s["failures"])
    # its own last word is in the summary: why it gave up, without opening controller.log
    assert ctl_out["last_line"] == "fake: giving up after 16 packets"
    assert any('last line: "fake: giving up after 16 packets"' in f for f in s["failures"])
    truth = read_csv_columns(out / "truth.csv")
    assert truth["time_s"][-1] == pytest.approx(20.0)  # vehicle ran to the end
    assert "LAND" in set(truth["mode"])  # failsafe visible
    assert s["criteria"][2]["verdict"] == "pass"  # failsafe_triggered
    assert (out / "controller.csv").read_text().count("\n") > 5


def test_last_line_of_a_log(tmp_path):
    log = tmp_path / "c.log"
    assert last_line(log) == ""  # missing
    log.write_text("")
    assert last_line(log) == ""
    log.write_text("start\n" + "x" * 10000 + "\nTraceback ...\nValueError: bad gain\n\n  \n")
    assert last_line(log) == "ValueError: bad gain"
    log.write_text("a\n" + "y" * 500)
    assert last_line(log, max_chars=50) == "y" * 47 + "..."


def test_controller_killed_by_hook_exits_1(tmp_path, fakes):
    ctl, veh = fakes
    out = tmp_path / "out"
    killed = []

    def hook(t_s, handles):
        if t_s >= 5 and not killed:
            handles.controller.send_signal(signal.SIGKILL)
            killed.append(t_s)

    assert run(write_scenario(tmp_path, ctl), out, veh, on_progress=hook) == 1
    s = summary_of(out)
    assert killed and s["processes"]["controller"]["exit_code"] == -9
    assert any("killed by SIGKILL" in f for f in s["failures"])


def test_controller_kill_event_is_expected(tmp_path, fakes):
    ctl, veh = fakes
    extra = (
        '[[events]]\nt_s = 5\ntype = "controller_kill"\n'
        '[[criteria]]\nexpr = "failsafe_triggered over [events[0].start, end]"\n'
    )
    scen = write_scenario(tmp_path, ctl, extra).read_text()
    scen = scen.replace(
        'expr = "rmse_alt_m < 0.05 over [10, end]"',
        'expr = "rmse_alt_m < 0.05 over [4, events[0].start]"',
    )
    p = tmp_path / "kill.toml"
    p.write_text(scen)
    out = tmp_path / "out"
    assert run(p, out, veh) == 0, summary_of(out)["failures"]
    s = summary_of(out)
    assert s["processes"]["controller"]["stopped_by"] == "event"
    assert s["fired_events"][0]["type"] == "controller_kill"
    assert 5.0 <= s["fired_events"][0]["fired_at_s"] < 7.0


def test_controller_stop_event_stops_and_resumes(tmp_path, fakes):
    ctl, veh = fakes
    extra = '[[events]]\nt_s = 4\nduration_s = 3\ntype = "controller_stop"\n'
    out = tmp_path / "out"
    run(write_scenario(tmp_path, ctl, extra), out, veh)
    s = summary_of(out)
    phases = [(e["type"], e["phase"]) for e in s["fired_events"]]
    assert phases == [("controller_stop", "start"), ("controller_stop", "end")]
    assert s["processes"]["controller"]["failed"] is False


def test_vehicle_failure_exits_1(tmp_path, fakes, monkeypatch):
    ctl, veh = fakes
    monkeypatch.setenv("FAKE_VEHICLE_MODE", "fail")
    out = tmp_path / "out"
    assert run(write_scenario(tmp_path, ctl), out, veh) == 1
    s = summary_of(out)
    assert s["exit_codes"]["vehicle"] == 4
    assert any("vehicle exited with code 4" in f for f in s["failures"])
    assert s["processes"]["vehicle"]["last_line"] == "fake vehicle: giving up"


def test_wall_clock_timeout(tmp_path, fakes, monkeypatch):
    ctl, veh = fakes
    monkeypatch.setenv("FAKE_VEHICLE_MODE", "hang")
    out = tmp_path / "out"
    assert run(write_scenario(tmp_path, ctl), out, veh, timeout=2.0) == 1
    s = summary_of(out)
    assert s["timed_out"] is True
    assert any("wall-clock timeout" in f and "2 s" in f for f in s["failures"])
    assert s["processes"]["vehicle"]["stopped_by"] == "timeout"
    assert s["wall_time_s"] < 15


def test_vehicle_stalled_after_controller_loss(tmp_path, fakes, monkeypatch):
    ctl, veh = fakes
    monkeypatch.setenv("FAKE_VEHICLE_MODE", "stall_on_loss")
    monkeypatch.setenv("FAKE_CTRL_CRASH_AFTER_PACKETS", "8")
    out = tmp_path / "out"
    code = run_command(
        run_args(write_scenario(tmp_path, ctl), out), vehicle_prefix=veh, stall_wall_s=1.5
    )
    assert code == 1
    s = summary_of(out)
    assert any("vehicle stalled" in f for f in s["failures"])
    assert s["processes"]["vehicle"]["failed"] and s["wall_time_s"] < 20


def test_runs_side_by_side(tmp_path, fakes):
    ctl, veh = fakes
    scen = write_scenario(tmp_path, ctl)
    codes: dict[int, int] = {}

    def one(i: int) -> None:
        codes[i] = run(scen, tmp_path / f"out{i}", veh)

    threads = [threading.Thread(target=one, args=(i,)) for i in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(120)
    assert codes == {0: 0, 1: 0, 2: 0}
    ports = {summary_of(tmp_path / f"out{i}")["mavlink_port"] for i in range(3)}
    assert len(ports) == 3


def test_bad_scenario_exit_2_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nname = "x"\nduration_s = 10\n[controller]\ncommand = 3\n')
    assert run_command(run_args(bad, tmp_path / "o")) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "bad.toml:5" in err and "controller.command" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (
            '[scenario]\nname = "x"\n[controller]\ncommand = "fly pid --setpoint-alt 1"\n',
            ["bad.toml", "scenario", "duration_s"],
        ),
        ('[scenario]\nname = "x"\nduration_s = "10"\n', ["bad.toml:3", "scenario.duration_s"]),
        ('[scenario]\nname = "x"\nduration_s = 10\nfoo = 1\n', ["bad.toml:4", "scenario.foo"]),
        ('[scenario\nname = "x"\n', ["bad.toml:1", "invalid TOML"]),
    ],
)
def test_sitl_run_cli_exit_2(tmp_path, content, words):
    """Through the real `sitl` entry point (harness.cli wires add_run_parser/run_command)."""
    bad = tmp_path / "bad.toml"
    bad.write_text(content)
    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", "run", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    for w in words:
        assert w in lines[0]


def test_usage_errors_exit_2(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "harness.runner.cli",
            str(ROOT / "scenarios/pid_hover.toml"),
            "--seed",
            "minus",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert proc.returncode == 2 and "--seed" in proc.stderr


def test_command_lines(tmp_path):
    s = load_scenario(ROOT / "scenarios" / "pid_hover.toml")
    paths = RunPaths(tmp_path)
    ctl = controller_argv(s, 14999, paths, python="PY")
    assert ctl[:4] == ["PY", "-m", "controllers.cli", "pid"]
    assert ctl[ctl.index("--connect") + 1] == "udpin://127.0.0.1:14999"
    assert ctl[ctl.index("--log") + 1] == str(tmp_path / "controller.csv")
    veh = vehicle_argv(s, 14999, paths, seed=7, python="PY")
    assert veh[:4] == ["PY", "-m", "harness.cli", "vehicle"]
    for flag, value in [
        ("--clock", "lockstep"),
        ("--seed", "7"),
        ("--control-hz", "36"),
        ("--physics-hz", "360"),
        ("--mavlink", "udpout://127.0.0.1:14999"),
        ("--duration", "90"),
        ("--truth-csv", str(tmp_path / "truth.csv")),
        ("--tlog", str(tmp_path / "vehicle.tlog")),
        ("--lockstep-start", "wait"),
    ]:
        assert veh[veh.index(flag) + 1] == value, flag
    assert "--progress" in veh and "--noise-free" in veh
    rt = loads_scenario(
        '[scenario]\nname = "r"\nduration_s = 5\n[vehicle]\nclock = "realtime"\nspeed = 4\n'
        "[vehicle.params]\nCOM_OBL_RC_ACT = 4\n"
        '[controller]\ncommand = "fly pid --setpoint-alt 1"\n'
        'schedule_flag = "--setpoint-schedule"\n'
    )
    veh = vehicle_argv(rt, 1, paths, seed=0)
    assert veh[veh.index("--speed") + 1] == "4" and "--lockstep-start" not in veh
    assert veh[veh.index("--param") + 1] == "COM_OBL_RC_ACT=4"
    ctl = controller_argv(rt, 1, paths)
    assert ctl[-2:] == ["--setpoint-schedule", str(tmp_path / "setpoints.json")]
    assert free_udp_port() > 0


def test_vehicle_options_reach_the_command_line(tmp_path):
    s = load_scenario(ROOT / "scenarios" / "pid_hover.toml")
    paths = RunPaths(tmp_path)
    default = vehicle_argv(s, 14999, paths, seed=7)
    assert "--lockstep-spin" not in default and "--tlog" in default
    veh = vehicle_argv(
        s, 14999, paths, seed=7, options=VehicleOptions(lockstep_spin_wall_s=0.0, tlog=False)
    )
    assert "--tlog" not in veh and veh[veh.index("--lockstep-spin") + 1] == "0"
    # everything else is the same command
    i = veh.index("--lockstep-spin")
    assert [a for a in default if a not in ("--tlog", str(paths.tlog))] == veh[:i] + veh[i + 2 :]


@pytest.mark.parametrize("spin", [-0.001, float("nan"), float("inf"), "2ms"])
def test_vehicle_options_reject_a_bad_spin(spin):
    with pytest.raises(ValueError, match="lockstep_spin_wall_s must be a finite number >= 0"):
        VehicleOptions(lockstep_spin_wall_s=spin)
