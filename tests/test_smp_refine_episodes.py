"""The tuning commands (``sitl refine``, ``sitl screen``, ``sitl demo-fit``; :mod:`tuning`) and
their episodes against the real JSBSim vehicle in process: with ``--handover`` the PID baseline
flies until the handover, the primitive after it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controllers.learning.primitive import SensorimotorPrimitive, hover_config
from controllers.policies.pid import PidConfig, PidPolicy
from controllers.policies.smp import SmpConfig, SmpPolicy
from harness.cli import main as sitl_main
from tuning.episodes import episode_cost
from tuning.simplified_loop import fly


@pytest.fixture
def blank_primitive(tmp_path) -> Path:
    """W_out = 0: the primitive's thrust is its offset, 0.6, below hover (0.627)."""
    prim = SensorimotorPrimitive(
        hover_config(n_units=20, thrust_offset=0.6), np.random.default_rng(0)
    )
    return prim.save(tmp_path / "blank.npz")


def test_pilot_hovers_until_the_handover_then_the_primitive_commands(blank_primitive):
    cfg = SmpConfig(load_path=str(blank_primitive), seed=3)
    run = fly(
        cfg, 3, 20.0, policy=SmpPolicy(cfg), pauses=(),
        pilot=PidPolicy(PidConfig(alt_sp_m=2.0)), handover_s=15.0,
    )  # fmt: skip
    t, agl, thrust = run["t"], run["agl"], run["thrust"]
    before = (t > 12.0) & (t < 15.0)
    assert np.all(np.abs(agl[before] - 2.0) < 0.3)  # the PID took off and holds 2 m
    assert not np.allclose(thrust[before], 0.6)  # its commands, not the primitive's
    after = t >= 15.0 + 1e-9
    assert np.allclose(thrust[after], 0.6)  # the blank primitive: its offset only
    assert agl[t > 0][-1] < agl[before][-1] - 0.3  # below hover thrust: it sinks


def test_episode_cost_of_an_airborne_start_is_lower_than_from_the_ground(blank_primitive):
    """From the ground the blank primitive never lifts off (cost ~2 m, the whole setpoint); handed
    over in a hover it has only begun to sink in the costed second."""
    theta = np.zeros(20)
    ground = episode_cost(blank_primitive, theta, 5, 16.0, (), 15.0)
    air = episode_cost(blank_primitive, theta, 5, 16.0, (), 15.0, handover_s=15.0)
    assert ground > 1.8
    assert air < 0.5


def test_demonstration_fit_reproduces_part_of_the_pid_thrust(tmp_path):
    """demo-fit: the PID flies, a fresh fly smp reservoir beside it; the ridge
    readout explains a real share of the PID's thrust (a shuffled target explains none), and the
    saved file carries it."""
    from tuning.demo_fit import _fresh_primitive, demonstration, fit_readout

    # state noise 0.02: at the default 0.1 the noise in r hides most of a 20-unit fit
    fresh = _fresh_primitive(20, 0, ["state_noise=0.02"], tmp_path / "fresh.npz")
    states, thrust = demonstration(fresh, 7, 120.0)
    assert states.shape == (len(thrust), 20) and len(thrust) > 3500
    w, r2 = fit_readout(states, thrust, 0.6, 1e-2)
    _, r2_shuffled = fit_readout(states, np.random.default_rng(0).permutation(thrust), 0.6, 1e-2)
    assert 0.2 < r2 <= 1.0
    assert r2_shuffled < 0.05
    policy = SmpPolicy(SmpConfig(load_path=str(fresh)))
    policy.primitive.set_params(w)
    saved = policy.primitive.save(tmp_path / "fitted.npz")
    loaded = SmpPolicy(SmpConfig(load_path=str(saved)))
    assert np.array_equal(loaded.primitive.get_params(), w)


def test_subspace_bias_direction_lifts_the_blank_primitive(blank_primitive):
    """--subspace: directions made from the primitive's states in a flight (here: beside the
    PID's hover, 10-15 s); its 'bias' coordinate is thrust at the mean state, so +0.027 thrust /
    0.0003 per unit = 90 units bring the blank primitive (offset 0.6) to about hover thrust
    (0.627): handed over in a hover it then sinks much less than with W_out = 0."""
    from tuning.subspace import SUBSPACE_SCALES, subspace_from_flight

    theta0 = np.zeros(20)
    sub = subspace_from_flight(blank_primitive, theta0, ["bias", "alt"], 7, 15.0, (), 10.0, 14.9)
    assert sub.names == ("bias", "alt") and SUBSPACE_SCALES["bias"] == 0.0003
    units = 0.027 / SUBSPACE_SCALES["bias"]
    sink = episode_cost(blank_primitive, theta0, 7, 20.0, (), 16.0, handover_s=15.0)
    held = episode_cost(blank_primitive, sub.theta([units, 0.0]), 7, 20.0, (), 16.0, 15.0)
    assert held < 0.5 * sink


def test_direct_subspace_directions_are_a_pd_law_on_the_inputs(blank_primitive, tmp_path):
    """in_alt / in_vel act through the direct readout (W_direct, 0 in the EH primitive): c = 1
    adds 0.02 thrust per metre below the setpoint and -0.01 per m/s of climb, whatever the
    states. Handed over in a hover, the blank primitive (thrust 0.6, below hover) with c =
    (5, 5) settles ~0.27 m low instead of sinking to the ground."""
    from tuning.subspace import SUBSPACE_SCALES, subspace_from_flight, with_direct_readout

    names = ["bias", "in_alt", "in_vel"]
    sub = subspace_from_flight(blank_primitive, np.zeros(20), names, 7, 15.0, (), 10.0, 14.9)
    assert sub.names == tuple(names) and sub.theta0.shape == (24,) and not sub.theta0.any()
    assert not sub.basis[0, 20:].any() and not sub.basis[1:, :20].any()
    direct = with_direct_readout(blank_primitive, tmp_path)
    policy = SmpPolicy(SmpConfig(load_path=str(direct)))
    policy.primitive.set_params(sub.theta([0.0, 1.0, 1.0]))
    scales = policy.primitive.config.input_scales
    prim = policy.primitive
    agl, climb = 1.5, 0.4  # 0.5 m low, climbing at 0.4 m/s
    y = prim.reservoir.W_direct @ np.array([agl / scales[0], climb / scales[1], 0.0, 1.0])
    expected = SUBSPACE_SCALES["in_alt"] * (2.0 - agl) - SUBSPACE_SCALES["in_vel"] * climb
    assert y[0] == pytest.approx(expected, abs=1e-12)
    sink = episode_cost(direct, sub.theta0, 7, 25.0, (), 20.0, handover_s=15.0)
    held = episode_cost(direct, sub.theta([0.0, 5.0, 5.0]), 7, 25.0, (), 20.0, 15.0)
    assert held < 0.5 * sink and 0.15 < held < 0.4


def test_sitl_refine_with_a_subspace_and_fixed_seeds_reports_and_saves(blank_primitive, capsys):
    """``sitl refine`` end to end (one update, in process): the report names the subspace
    coordinates, counts the baseline episode of --train-seeds fixed, and --out saves the
    refined readout: W_out = the blank one plus c_bias x its direction, and W_direct (the
    in_alt direction switched the direct readout on) = c_in_alt x its row."""
    out = blank_primitive.with_name("refined.npz")
    code = sitl_main([
        "refine", str(blank_primitive), "--episode-s", "18", "--handover", "12", "--halts", "14:2",
        "--cost-from", "12", "--updates", "1", "--population", "2", "--train-seeds", "fixed",
        "--subspace", "bias,in_alt", "--eval-seeds", "100-100", "--out", str(out),
    ])  # fmt: skip
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["subspace"]) == {"bias", "in_alt"} and report["episodes"] == 4
    assert report["train_seeds"] == "fixed" and report["airborne_ratio"] is not None
    saved = SmpPolicy(SmpConfig(load_path=str(out))).primitive
    assert saved.config.reservoir.direct_readout
    theta = saved.get_params()
    assert theta.shape == (24,)
    assert np.any(theta[:20] != 0.0) == (report["subspace"]["bias"] != 0.0)
    assert np.any(theta[20:] != 0.0) == (report["subspace"]["in_alt"] != 0.0)


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["MISSING"], "no such file; give a primitive saved by `fly smp --save"),
        (["NOT_A_PRIMITIVE"], "not a saved primitive"),
        (["BLANK", "--subspace", "bias,tilt"], "--subspace: unknown ['tilt']; choose from"),
        (["BLANK", "--halts", "14"], "--halts '14': expected T_S:DURATION_S"),
        (["BLANK", "--eval-seeds", "a-b"], "--eval-seeds: seeds 'a-b': expected A-B"),
    ],
)
def test_sitl_refine_bad_input_is_one_line_naming_it(args, says, blank_primitive, capsys):
    """Exit 2 and one error line that names the bad value and what to give, before any flight."""
    junk = blank_primitive.with_name("junk.npz")
    junk.write_text("not an npz")
    names = {
        "BLANK": str(blank_primitive),
        "NOT_A_PRIMITIVE": str(junk),
        "MISSING": str(blank_primitive.with_name("missing.npz")),
    }
    argv = [names.get(a, a) for a in args]
    assert sitl_main(["refine", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sitl refine: error: ") and says in err[0]


def test_sitl_refine_options_are_checked_by_the_parser(blank_primitive, capsys):
    with pytest.raises(SystemExit) as ei:
        sitl_main(["refine", str(blank_primitive), "--population", "1"])
    assert ei.value.code == 2
    assert "--population: must be >= 2, got 1" in capsys.readouterr().err


def test_sitl_screen_judges_each_seed_the_same_way_twice(capsys):
    """A short bootstrap (N = 20: bump, washout, 10 s of learning, test from 23.5 s) of one seed:
    one JSON line judged on the run (the bump found a delay; the learner had not lifted off in
    10 s, so no take-off and not passed), the summary on stderr, and the same numbers again."""
    argv = ["screen", "--seeds", "3-3", "--units", "20", "--duration", "30", "--learn-s", "10",
            "--workers", "1"]  # fmt: skip
    runs = []
    for _ in range(2):
        assert sitl_main(argv) == 0
        out, err = capsys.readouterr()
        (line,) = out.strip().splitlines()
        runs.append(json.loads(line))
        assert "sitl screen: passed 0/1; crashed 0 []" in err
    first, second = runs
    assert first["seed"] == 3 and first["delay"] >= 1 and first["crashed_at"] is None
    assert first["takeoff_s"] is None and first["passed"] is False
    assert first["rmse"] > 1.0  # on the ground, 2 m below the setpoint
    assert {k: v for k, v in first.items() if k != "wall_s"} == {
        k: v for k, v in second.items() if k != "wall_s"
    }


def test_sitl_screen_names_an_unknown_set_field(capsys):
    assert sitl_main(["screen", "--seeds", "0-0", "--set", "etta=3e-4"]) == 2
    err = capsys.readouterr().err
    assert "--set etta=3e-4: expected FIELD=VALUE with FIELD an SmpConfig field" in err
    assert "eta" in err


@pytest.mark.slow
def test_sitl_demo_fit_fits_reports_and_saves(tmp_path, capsys):
    """``sitl demo-fit`` end to end on a fresh 20-unit reservoir: the fit explains part of the
    PID's thrust, the held-out test is flown (ground and airborne, one seed) and --out saves a
    primitive with the fitted, non-zero readout that ``fly smp --load`` can read."""
    out = tmp_path / "fitted.npz"
    code = sitl_main([
        "demo-fit", "--units", "20", "--set", "state_noise=0.02", "--demo-s", "120",
        "--demo-seeds", "7", "--eval-seeds", "100-100", "--out", str(out),
    ])  # fmt: skip
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["source"] == "fresh" and report["rows"] > 3500 and 0.2 < report["fit_r2"] <= 1
    assert len(report["ground_test_rmse_fitted"]) == len(report["airborne_test_rmse_fitted"]) == 1
    saved = SmpPolicy(SmpConfig(load_path=str(out))).primitive
    assert np.linalg.norm(saved.get_params()) == pytest.approx(report["w_norm"])
