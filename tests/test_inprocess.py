"""``sitl run --in-process``: the same run as the two-process lockstep run, in one process.

Real parts: each scenario runs twice through ``sitl run``'s own code (``run_command``), once as
two processes over UDP and once in-process over the in-memory link (JSBSim, fly's real session
and policy, real MAVLink bytes both ways); truth.csv and controller.csv must be the same bytes.
The stepping API (:class:`InProcessRun`, :class:`ActionPolicy`) flies the real vehicle too.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
from pathlib import Path

import pytest
from sitl_cli import run_args
from toml_text import tiny_smp_scenario

from controllers.policies import AttitudeThrust
from harness.runner.cli import run_command
from harness.runner.inprocess import ActionPolicy, InProcessRun, in_process_refusal
from harness.runner.run_paths import RunPaths
from harness.scenario import load_scenario, loads_scenario
from harness.scenario.metrics import read_csv_columns

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def _run(scenario: Path, out: Path, seed: int | None, in_process: bool) -> dict:
    args = run_args(scenario, out, seed=seed, no_plots=True, mcap=False, no_replay=True,
                    in_process=in_process)  # fmt: skip
    run_command(args)
    return json.loads((out / "summary.json").read_text())


def _same_run(tmp_path: Path, scenario: Path, seed: int | None) -> tuple[dict, dict]:
    two = _run(scenario, tmp_path / "two", seed, in_process=False)
    one = _run(scenario, tmp_path / "one", seed, in_process=True)
    assert two["execution"] == "two-process" and one["execution"] == "in-process"
    for name in ("truth.csv", "controller.csv"):
        a, b = (tmp_path / "two" / name).read_bytes(), (tmp_path / "one" / name).read_bytes()
        assert len(a) > 10_000 and a == b, f"{name} differs ({len(a)} vs {len(b)} bytes)"
    assert one["verdict"] == two["verdict"] and one["exit_codes"] == two["exit_codes"]
    assert [c["verdict"] for c in one["criteria"]] == [c["verdict"] for c in two["criteria"]]
    return two, one


@pytest.mark.timeout(240)
def test_pid_hover_seed_5_same_bytes(tmp_path):
    _, one = _same_run(tmp_path, SCENARIOS / "pid_hover.toml", 5)
    assert one["passed"] and one["exit_codes"] == {"controller": 0, "vehicle": 0}
    assert one["mavlink_port"] is None and one["processes"]["controller"]["stopped_by"] is None
    # each end printed into its own log, as its process would
    ctl = (tmp_path / "one" / "controller.log").read_text()
    veh = (tmp_path / "one" / "vehicle.log").read_text()
    assert "fly: connecting to the in-process vehicle" in ctl and "fly: done (ok)" in ctl
    assert "progress t_s=90.000" in veh and "sitl vehicle: stopped at t=90.00 s sim" in veh
    assert "fly:" not in veh and "sitl vehicle" not in ctl


@pytest.mark.timeout(240)
def test_ardupilot_flavour_same_bytes(tmp_path):
    _, one = _same_run(tmp_path, SCENARIOS / "regression" / "reg_hover_ardupilot.toml", None)
    assert one["passed"]


@pytest.mark.timeout(240)
def test_lateral_push_same_bytes(tmp_path):
    _, one = _same_run(tmp_path, SCENARIOS / "lateral_push.toml", None)
    assert one["passed"]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_vision_hover_same_bytes(tmp_path):
    _, one = _same_run(tmp_path, SCENARIOS / "vision_hover.toml", None)
    assert one["passed"]


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_hover_bootstrap_seed_2_same_bytes(tmp_path):
    _same_run(tmp_path, SCENARIOS / "hover_bootstrap.toml", 2)


def test_what_keeps_two_processes_is_said_in_one_line(tmp_path):
    base = (SCENARIOS / "pid_hover.toml").read_text()
    assert in_process_refusal(loads_scenario(base)) is None
    plugin = loads_scenario(base.replace('"fly pid ', '"fly hover_pd '))
    assert "not a built-in fly policy" in in_process_refusal(plugin)
    other = loads_scenario(base.replace('"fly pid --setpoint-alt 2.0"', '"python ctl.py"'))
    assert "not fly" in in_process_refusal(other)
    kill = loads_scenario(base + '\n[[events]]\nt_s = 5.0\ntype = "controller_kill"\n')
    assert "controller_kill events act on the controller's process" in in_process_refusal(kill)


def test_a_controller_usage_error_is_reported_not_raised(tmp_path, capsys):
    text = (SCENARIOS / "pid_hover.toml").read_text().replace("--setpoint-alt 2.0", "--bogus 1")
    sc = tmp_path / "bad.toml"
    sc.write_text(text)
    out = tmp_path / "run"
    code = run_command(run_args(sc, out, no_plots=True, mcap=False, no_replay=True,
                                in_process=True))  # fmt: skip
    assert code == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_codes"]["controller"] == 2 and summary["verdict"] == "fail"
    assert any("controller exited with code 2 before the vehicle started" in f
               for f in summary["failures"]), summary["failures"]  # fmt: skip
    assert "unrecognized arguments: --bogus" in (out / "controller.log").read_text()


def _tiny(tmp_path: Path) -> RunPaths:
    return RunPaths(tmp_path / "steps")


def test_step_runs_one_vehicle_tick_and_shows_the_estimate(tmp_path):
    sc = loads_scenario(tiny_smp_scenario("steps", 3.0, 1.0, noise_free=True))
    run = InProcessRun(sc, _tiny(tmp_path), seed=0)
    try:
        run.reset()
        assert run.sim_time_s == 0.0 and not run.done
        times = []
        for _ in range(36):
            assert run.step()
            times.append(run.sim_time_s)
        assert times == pytest.approx([(k + 1) / 36.0 for k in range(36)])
        est = run.estimate
        assert est is not None and est.time_s == pytest.approx(35 / 36.0, abs=1e-3)
        run.run_to_end()
        assert run.done and run.controller_code == 0 and run.vehicle_code == 0
    finally:
        run.close()


HOVER_12S = """
[scenario]
name = "actions"
duration_s = 12.0

[vehicle]
clock = "lockstep"
noise_free = true

[controller]
command = "fly pid --setpoint-alt 2.0"

[[criteria]]
expr = "not crashed"
"""


def _fly_pd(tmp_path: Path, name: str) -> tuple[list, Path]:
    """A PD height hold given as actions through ActionPolicy, step by step."""
    policy = ActionPolicy()
    run = InProcessRun(loads_scenario(HOVER_12S), RunPaths(tmp_path / name), seed=3, policy=policy)
    seen = []
    try:
        run.reset()
        while not run.done and run.estimate is not None:
            est = run.estimate
            seen.append((est.time_s, est.agl_m))
            err = 2.0 - est.agl_m
            # hover ~0.63; vel_ned_mps[2] > 0 is sinking
            thrust = min(0.9, max(0.0, 0.63 + 0.15 * err + 0.3 * float(est.vel_ned_mps[2])))
            run.step(AttitudeThrust(0.0, 0.0, 0.0, thrust))
    finally:
        run.close()
    return seen, tmp_path / name


def test_actions_injected_instead_of_a_policy_fly_the_vehicle(tmp_path):
    seen, out = _fly_pd(tmp_path, "a")
    # one pause per controller step in flight: consecutive samples one tick apart
    dts = [b[0] - a[0] for a, b in itertools.pairwise(seen)]
    assert len(seen) > 300 and max(dts) == pytest.approx(1 / 36.0, abs=2e-3)
    truth = read_csv_columns(out / "truth.csv")
    assert float(truth["agl_m"].max()) > 1.0  # the injected thrust lifted it
    assert not math.isnan(float(truth["agl_m"][-1]))
    again, out2 = _fly_pd(tmp_path, "b")
    assert again == seen  # same seed + same actions: the same run, bit for bit
    assert (out / "truth.csv").read_bytes() == (out2 / "truth.csv").read_bytes()


def test_scenario_file_loads_for_refusal_check():
    assert in_process_refusal(load_scenario(SCENARIOS / "hover_bootstrap.toml")) is None


def test_time_held_paused_is_not_link_loss(tmp_path):
    """The controller's wall clock stops while the caller holds the run (an agent training
    between steps): a pause longer than fly's link timeout does not end its session."""
    sc = loads_scenario(
        HOVER_12S.replace("--setpoint-alt 2.0", "--setpoint-alt 2.0 --link-timeout 1.5")
    )
    run = InProcessRun(sc, RunPaths(tmp_path / "paused"), seed=0)
    try:
        run.reset()
        for _ in range(72):
            run.step()
        time.sleep(2.0)
        run.run_to_end()
        assert run.controller_code == 0
    finally:
        run.close()
    log = (tmp_path / "paused" / "controller.log").read_text()
    assert "LINK LOST" not in log and "vehicle powered off" in log


def test_an_action_run_ends_cleanly_and_can_be_closed_mid_flight(tmp_path):
    """The controller's step on the vehicle's last burst holds the last action (nobody is left
    to give one); close() in the middle of a flight ends it as a stop does."""
    _, out = _fly_pd(tmp_path, "end")
    log = (out / "controller.log").read_text()
    assert "fly: done (ok): vehicle powered off" in log and "controller error" not in log
    run = InProcessRun(loads_scenario(HOVER_12S), RunPaths(tmp_path / "mid"), seed=3,
                       policy=ActionPolicy())  # fmt: skip
    run.reset()
    for _ in range(50):
        run.step(AttitudeThrust(0.0, 0.0, 0.0, 0.7))
    t_stop = run.sim_time_s
    run.close()
    truth = read_csv_columns(tmp_path / "mid" / "truth.csv")
    assert t_stop < 3.0 and float(truth["time_s"][-1]) == pytest.approx(t_stop, abs=0.1)
    assert "vehicle powered off" in (tmp_path / "mid" / "controller.log").read_text()


def test_the_memory_link_ends_keep_udp_semantics_and_drop_bad_datagrams():
    """The vehicle's end decodes whole datagrams like UDP (junk dropped and counted, never
    raised); the controller's end sends nothing before it heard the vehicle (udpin)."""
    from controllers.link.connection import open_connection
    from controllers.link.memory import MemoryTransport
    from harness.dynamics.fdm import QuadrotorFdm
    from harness.mavlink.memory_link import MemoryLink
    from harness.mavlink.server import VehicleServer
    from link_protocol.memory_wire import MemoryWire

    wire = MemoryWire()
    conn = open_connection("udpin://127.0.0.1:14540", transport=MemoryTransport(wire))
    conn.mav.heartbeat_send(18, 8, 0, 0, 4)
    assert not wire.to_vehicle  # no peer heard yet: dropped, as a udpin socket would
    server = VehicleServer([MemoryLink(wire)])
    try:
        server.poll(0.0)
        assert server.stats["rx_packets"] == 0
        server.publish(0.0, QuadrotorFdm().state())
        assert wire.to_controller and conn.pending(0)
        while conn.recv():
            pass
        conn.mav.heartbeat_send(18, 8, 0, 0, 4)  # now answered
        wire.to_vehicle.append(b"\xfd\x09garbage that is no frame")
        server.poll(0.1)
        assert server.stats["rx_packets"] == 1  # the heartbeat
        dropped = sum(server.stats[k] for k in ("malformed", "garbage_chunks", "bad_crc"))
        assert dropped >= 1
    finally:
        server.close()
        conn.close()
    server_closed_send = len(wire.to_vehicle)
    conn.mav.heartbeat_send(18, 8, 0, 0, 4)
    assert len(wire.to_vehicle) == server_closed_send and wire.dropped >= 1


def test_the_runs_seed_reaches_fly_smp_and_the_environment_is_left_alone(tmp_path, monkeypatch):
    """fly smp draws its reservoir from SITL_SEED, set for the build only (then restored)."""
    monkeypatch.setenv("SITL_SEED", "keep")
    sc = loads_scenario(tiny_smp_scenario("seeded", 2.0, 1.0, noise_free=True))

    def fly(seed: int, name: str) -> bytes:
        run = InProcessRun(sc, RunPaths(tmp_path / name), seed=seed, pause_each_tick=False)
        try:
            run.reset()
            assert os.environ["SITL_SEED"] == "keep"
        finally:
            run.close()
        return (tmp_path / name / "controller.csv").read_bytes()

    five = fly(5, "a")
    assert fly(5, "b") == five and fly(6, "c") != five
