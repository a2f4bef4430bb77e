"""The two scenarios of issue 23, items 1 and 3, flown whole (slow: ~1000 s of sim each, in
process): each passes on a held-out seed, and a broken learner fails its criteria.

- hover_adapt_payload: with the relearning eta 0 (exploration on, nothing learnt) the vehicle
  does not recover from the +30 % mass; the frozen control fails too.
- hover_delay_online: with a window too long to follow the latency change (2000 s) the estimate
  does not reach the 90 ms delay in time; the bump's T alone (the control) does not learn to
  hover at 90 ms.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sitl_cli import run_args

from harness.runner.cli import run_command

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def _run(tmp_path: Path, scenario: Path, seed: int, name: str, command: str | None = None) -> dict:
    if command is not None:  # the same flight with another fly command line
        text = scenario.read_text()
        start = text.index('command = "') + len('command = "')
        end = text.index('"', start)
        scenario = tmp_path / f"{name}.toml"
        scenario.write_text(text[:start] + command + text[end:])
    out = tmp_path / name
    args = run_args(scenario, out, seed=seed, no_plots=True, mcap=False, no_replay=True,
                    in_process=True)  # fmt: skip
    run_command(args)
    return json.loads((out / "summary.json").read_text())


def _verdicts(summary: dict) -> dict[str, tuple[str, object]]:
    return {
        c["metric"] + str(c["window_s"]): (c["verdict"], c["value"]) for c in summary["criteria"]
    }


def _by_metric(summary: dict, metric: str) -> list[dict]:
    return [c for c in summary["criteria"] if c["metric"] == metric]


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_adapt_payload_recovers_and_a_learner_that_does_not_learn_fails(tmp_path):
    sc = SCENARIOS / "hover_adapt_payload.toml"
    good = _run(tmp_path, sc, 1003, "relearn")
    assert good["passed"], _verdicts(good)
    (rec,) = _by_metric(good, "rmse_recovery_time_s")
    assert 0.0 < rec["value"] < 180.0
    base = "fly smp --setpoint-alt 2.0 --units 100 --delay auto --relearn 680"
    broken = _run(tmp_path, sc, 1003, "eta0", base + " --relearn-eta 0")
    assert not broken["passed"]
    (rec0,) = _by_metric(broken, "rmse_recovery_time_s")
    (ratio0,) = _by_metric(broken, "rmse_ratio")
    assert rec0["verdict"] == "fail" and ratio0["verdict"] == "fail", _verdicts(broken)
    # the bootstrap before the change is the same flight: those criteria still pass
    assert [c["verdict"] for c in broken["criteria"][:3]] == ["pass"] * 3
    frozen = _run(tmp_path, SCENARIOS / "controls" / "hover_adapt_payload_frozen.toml", 1003,
                  "frozen")  # fmt: skip
    assert not frozen["passed"] and _by_metric(frozen, "rmse_ratio")[0]["verdict"] == "fail"


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_delay_online_follows_the_latency_and_a_slow_or_stale_delay_fails(tmp_path):
    sc = SCENARIOS / "hover_delay_online.toml"
    good = _run(tmp_path, sc, 3003, "online")
    assert good["passed"], _verdicts(good)
    before, after = _by_metric(good, "delay_settling_time_s")
    assert before["value"] < 60.0 and 0.0 < after["value"] < 60.0
    base = "fly smp --setpoint-alt 2.0 --units 100 --delay auto --learn-s 847"
    slow = _run(
        tmp_path, sc, 3003, "slow_window", base + " --online-delay --online-delay-window-s 2000"
    )
    assert _by_metric(slow, "delay_settling_time_s")[1]["verdict"] == "fail", _verdicts(slow)
    stale = _run(tmp_path, SCENARIOS / "controls" / "hover_delay_online_bump.toml", 3003, "bump")
    assert not stale["passed"]
    assert _by_metric(stale, "delay_settling_time_s")[1]["verdict"] == "fail"
    assert _by_metric(stale, "rmse_alt_m")[0]["verdict"] == "fail", _verdicts(stale)
