"""``fly smp --relearn`` (learning re-enabled after the bootstrap) and ``--online-delay`` (T found
in flight) on the real JSBSim vehicle over the in-memory MAVLink link, plus their bad input."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest
from sitl_cli import run_args
from toml_text import tiny_smp_scenario

from controllers.policies.smp import SmpConfig, SmpPolicy
from controllers.policies.smp_cli import add_arguments, build
from controllers.policies.smp_relearn import check_windows, parse_window
from harness.runner.cli import run_command
from harness.scenario.metrics import read_csv_columns


def _fly(tmp_path: Path, name: str, duration_s: float, learn_s: float, flags: str,
         events: str = "") -> tuple[dict, dict]:  # fmt: skip
    text = tiny_smp_scenario(name, duration_s, learn_s, tail=events)
    text = text.replace(f'--learn-s {learn_s:g}"', f'--learn-s {learn_s:g} {flags}"')
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    out = tmp_path / name
    run_command(run_args(path, out, no_plots=True, mcap=False, no_replay=True, in_process=True))
    return json.loads((out / "summary.json").read_text()), read_csv_columns(out / "controller.csv")


def _between(log: dict, t0: float, t1: float) -> np.ndarray:
    return (log["t_s"] >= t0) & (log["t_s"] < t1)


@pytest.mark.timeout(240)
def test_relearn_window_learns_again_after_the_test_and_eta_0_does_not(tmp_path):
    # washout 1 s, learning to ~5 s, clamped, learning again 8-11 s, clamped again (fly's clock:
    # since it took control, ~0.22 s after the vehicle's start, which the log's t_s counts from)
    flags = "--explore-ramp-s 0 --relearn 8:3"
    summary, log = _fly(tmp_path, "relearn", 14.0, 4.0, flags)
    assert summary["passed"], summary["criteria"]
    phase, w = log["smp_phase"], log["w_out_norm"]
    assert set(phase[_between(log, 6.0, 8.0)]) == {2.0}
    assert set(phase[_between(log, 8.3, 11.2)]) == {1.0}
    assert set(phase[_between(log, 11.3, 14.0)]) == {2.0}
    clamped, relearn = w[_between(log, 6.0, 8.0)], w[_between(log, 8.35, 11.2)]
    assert np.ptp(clamped) == 0.0 and np.ptp(w[_between(log, 11.35, 14.0)]) == 0.0
    assert np.ptp(relearn) > 0.0 and relearn[-1] != clamped[-1]
    ctl = (tmp_path / "relearn" / "controller.log").read_text()
    assert "relearning (eta 0.001)" in ctl and "relearning ends" in ctl

    # the broken learner: eta 0 in the window explores (thrust != offset + readout) but the
    # readout stays what the test had
    _, frozen = _fly(tmp_path, "relearn_eta0", 14.0, 4.0, flags + " --relearn-eta 0")
    w0 = frozen["w_out_norm"]
    assert set(frozen["smp_phase"][_between(frozen, 8.3, 11.2)]) == {1.0}
    assert np.ptp(w0[_between(frozen, 6.0, 14.0)]) == 0.0
    m = _between(frozen, 8.3, 11.2)
    explored = frozen["smp_thrust"][m] - 0.6 - frozen["smp_y"][m]
    assert np.std(explored) > 0.01  # sigma 0.03 of exploration on


@pytest.mark.timeout(240)
def test_online_delay_finds_the_latency_the_bump_would(tmp_path):
    """90 ms on every setpoint (two ticks more than 30 ms, four more than none): the bump
    measures T = 5-6 there; started at the wrong T = 1 the online estimate gets there while the
    learner explores on the ground, and with no latency it stays at 1-2."""
    latency = """
[[events]]
t_s = 0.0
until_s = 40.0
type = "link_fault"
params = { latency_s = 0.09, direction = "to_vehicle" }
"""
    flags = "--online-delay --thrust-offset 0.62"  # floats on the ground-effect cushion
    _, log = _fly(tmp_path, "online90", 40.0, 60.0, flags, events=latency)
    delay = log["delay_steps"][np.isfinite(log["delay_steps"])]
    assert delay[0] == 1.0 and 5.0 <= delay[-1] <= 6.0
    assert np.nanmax(log["delay_online_corr"]) > 0.1
    ctl = (tmp_path / "online90" / "controller.log").read_text()
    assert "online delay estimate T = " in ctl
    _, still = _fly(tmp_path, "online0", 40.0, 60.0, flags)
    assert set(still["delay_steps"][still["t_s"] > 1.0]) <= {1.0, 2.0}
    assert np.any(still["delay_online_corr"] > 0.1)  # it did read a significant peak
    # without the option the log keeps its columns (the default job's bytes)
    _, plain = _fly(tmp_path, "plain", 3.0, 60.0, "")
    assert "delay_online_corr" not in plain and "delay_online_corr" in still


def test_relearn_windows_parse_and_bad_ones_are_refused():
    assert parse_window("680") == (680.0, math.inf)
    assert parse_window("700:120") == (700.0, 120.0)
    for bad in ("x", "10:y", "-1", "5:0"):
        with pytest.raises(ValueError, match="--relearn"):
            parse_window(bad)
    assert [w.start_s for w in check_windows(((900.0, 10.0), (680.0, 100.0)))] == [680.0, 900.0]
    with pytest.raises(ValueError, match="overlap"):
        check_windows(((680.0, math.inf), (900.0, 10.0)))
    with pytest.raises(ValueError, match="relearn_eta"):
        SmpConfig(relearn_eta=-1.0)
    with pytest.raises(ValueError, match="online delay window"):
        SmpConfig(online_delay_window_s=0.0)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--relearn", "soon"], "--relearn 'soon': expected T_S or T_S:DUR_S"),
        (["--relearn", "600", "--relearn", "700:10"], "relearn windows overlap"),
        (["--online-delay-window-s", "-5"], "online delay window must be > 0 s"),
        (["--lateral", "smp", "--relearn", "600"], "act on the hover"),
        (["--lateral", "smp", "--online-delay"], "act on the hover"),
    ],
)
def test_fly_smp_bad_relearn_or_online_options_name_the_problem(argv, message):
    p = argparse.ArgumentParser()
    add_arguments(p)
    with pytest.raises(SystemExit, match=message):
        build(p.parse_args(argv))


def test_default_policy_keeps_its_log_columns():
    assert "delay_online_corr" not in SmpPolicy(SmpConfig(n_units=20)).signal_names
    on = SmpPolicy(SmpConfig(n_units=20, online_delay=True))
    assert on.signal_names[-1] == "delay_online_corr" and on.online_delay is not None
