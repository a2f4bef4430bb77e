"""fly smp: halts (controller halted, last command held), reservoir-state logging, CLI wiring."""

from __future__ import annotations

import argparse
import re
from types import SimpleNamespace

import numpy as np
import pytest

from controllers.policies.smp import SmpConfig, SmpPolicy, add_arguments, build


def _est(p: float, v: float = 0.0, a: float = 0.0) -> SimpleNamespace:
    return SimpleNamespace(
        agl_m=p, pos_ned_m=np.array([0.0, 0.0, -p]), vel_ned_mps=np.array([0.0, 0.0, -v]),
        accel_ned_mps2=np.array([0.0, 0.0, -a]), euler_rad=np.zeros(3), agl_from_range=True,
    )  # fmt: skip


def _fly(policy: SmpPolicy, n: int, t0: float = 0.0):
    out = []
    for k in range(n):
        t = t0 + k / 36.0
        cmd, sig = policy.step(_est(1.0 + 0.1 * np.sin(k / 10), 0.1, 0.2), t)
        out.append((t, cmd.thrust_norm, sig))
    return out


def test_halt_holds_last_command_and_freezes_the_primitive():
    cfg = SmpConfig(delay_steps=1, washout_steps=10, learning_s=5.0, testing_s=None,
                    halts=((2.0, 1.0),))  # fmt: skip
    pol = SmpPolicy(cfg)
    rows = _fly(pol, 4 * 36)
    halted = [r for r in rows if 2.0 <= r[0] < 3.0]
    assert halted and all(r[2]["halted"] == 1.0 for r in halted)
    before = [r for r in rows if r[0] < 2.0][-1]
    assert all(r[1] == before[1] for r in halted)  # the last command, held
    assert pol.primitive.step_count == len(rows) - len(halted)  # no reservoir steps
    assert rows[-1][2]["halted"] == 0.0


def test_states_npz_has_learning_decimated_and_every_test_step(tmp_path):
    path = tmp_path / "s.npz"
    cfg = SmpConfig(delay_steps=1, washout_steps=36, learning_s=2.0, testing_s=None, n_units=20,
                    states_path=str(path), states_every=9)  # fmt: skip
    pol = SmpPolicy(cfg)
    _fly(pol, 36 + 72 + 50)
    pol.close()
    d = np.load(path)
    assert d["r"].shape[1] == 20 and d["r"].dtype == np.float32
    assert (d["phase"] == 2.0).sum() == 50
    assert 0 < (d["phase"] == 1.0).sum() <= 72 // 9 + 1
    assert len(d["t_s"]) == len(d["r"]) == len(d["agl_m"]) == len(d["thrust"])


def test_cli_defaults_next_to_the_log_and_halts(tmp_path):
    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(["--delay", "auto", "--halt", "590:3", "--halt", "620:2.5",
                         "--input-scales", "3,1,5", "--units", "20"])  # fmt: skip
    args.log = str(tmp_path / "controller.csv")
    pol = build(args)
    assert pol.cfg.halts == ((590.0, 3.0), (620.0, 2.5))
    assert pol.cfg.states_path == str(tmp_path / "controller.states.npz")
    assert pol.cfg.save_path == str(tmp_path / "primitive.npz")
    assert pol.cfg.delay_steps is None and pol.cfg.input_scales == (3.0, 1.0, 5.0)
    args.halt = ["nonsense"]
    with pytest.raises(SystemExit):
        build(args)


def test_lateral_mode_learns_roll_pitch_with_pid_thrust():
    cfg = SmpConfig(lateral="smp", delay_steps=2, washout_steps=10, learning_s=5.0, n_units=20)
    pol = SmpPolicy(cfg)
    assert pol.lateral_primitive is not None and pol.primitive is not None
    w0 = pol.lateral_primitive.W_out.copy()
    for k in range(10 + 5 * 36):
        est = _est(2.0)
        est.pos_ned_m = np.array([0.3 * np.sin(k / 7), -0.2, -2.0])
        est.accel_ned_mps2 = np.array([0.1 * np.cos(k / 5), 0.05, 0.0])
        cmd, sig = pol.step(est, k / 36.0)
        assert set(sig) == set(pol.signal_names)
        assert abs(cmd.roll_rad) <= cfg.tilt_max_rad and abs(cmd.pitch_rad) <= cfg.tilt_max_rad
        assert 0.0 <= cmd.thrust_norm <= 1.0
    assert pol.lateral_primitive.W_out.shape == (2, 20)
    assert np.any(pol.lateral_primitive.W_out != w0)  # learned something


def test_seed_defaults_to_the_runs_seed(monkeypatch):
    p = argparse.ArgumentParser()
    add_arguments(p)
    monkeypatch.setenv("SITL_SEED", "17")
    assert build(p.parse_args([])).cfg.seed == 17
    assert build(p.parse_args(["--seed", "3"])).cfg.seed == 3
    monkeypatch.delenv("SITL_SEED")
    assert build(p.parse_args([])).cfg.seed == 0


def test_a_status_line_each_minute_with_the_mean_reward(capsys):
    """A person watching a run sees it learn (issue 22, item 6): once per 60 s of vehicle time
    fly smp says its phase, the mean reward over that minute, |W_out| and the height."""
    cfg = SmpConfig(delay_steps=1, washout_steps=36, learning_s=200.0, testing_s=None, n_units=20)
    pol = SmpPolicy(cfg)
    rows = _fly(pol, 130 * 36)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "mean reward" in ln]
    assert len(lines) == 2  # at 60 s and 120 s
    first_minute = [r[2]["reward"] for r in rows if r[0] <= 60.0]
    mean = sum(first_minute[:-1]) / len(first_minute[:-1])
    assert lines[0].startswith("fly smp: [t=60 s] learning (EH): mean reward ")
    assert f"mean reward {mean:+.2f} over the last 60 s" in lines[0]
    assert re.search(r"\|W_out\| = \d\.\d{4}, height \d\.\d\d m$", lines[1]), lines[1]
