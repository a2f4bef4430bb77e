"""The Gymnasium env ``smp_sitl/Hover-v0`` (harness/envs/, docs/gymnasium.md).

Real parts: every env here flies the JSBSim quadrotor with fly's session over the in-memory
MAVLink link (no stand-ins); Gymnasium's own checker, ``make`` and ``make_vec`` drive it.
Short scenarios (the default one with a shorter ``duration_s``) keep the suite fast.
"""

from __future__ import annotations

import itertools
import math
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from sitl_cli import run_args

import harness.envs
from harness.envs.hover import DEFAULT_SCENARIO, HoverEnv
from harness.envs.spaces import ACTION_FIELDS, OBSERVATION_FIELDS
from harness.runner.cli import run_command
from harness.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
OBS = {name: i for i, (name, _) in enumerate(OBSERVATION_FIELDS)}
# Gymnasium's advice on unbounded observations / non-normalised actions: documented choices
QUIET = pytest.mark.filterwarnings("ignore:.*(Box|space).*:UserWarning")


def _scenario(tmp_path: Path, duration_s: float, name: str = "short.toml", extra: str = "") -> Path:
    text = DEFAULT_SCENARIO.read_text().replace("duration_s = 30.0", f"duration_s = {duration_s}")
    path = tmp_path / name
    path.write_text(text + extra)
    return path


def _pd(obs: np.ndarray, target_boost: float = 0.0) -> np.ndarray:
    thrust = 0.63 + 0.15 * (obs[OBS["err_up_m"]] + target_boost) + 0.3 * obs[OBS["vel_d_mps"]]
    return np.array([0.0, 0.0, 0.0, thrust], dtype=np.float32)


@QUIET
def test_gymnasium_env_checker_passes(tmp_path):
    env = gym.make(harness.envs.HOVER_ID, scenario=_scenario(tmp_path, 4.0))
    try:
        check_env(env.unwrapped)
    finally:
        env.close()


def test_both_make_spellings_register_the_env(tmp_path):
    env = gym.make("smp_sitl/Hover-v0", scenario=_scenario(tmp_path, 2.0))
    assert isinstance(env.unwrapped, HoverEnv)
    env.close()
    # a fresh interpreter: the module-qualified id imports harness.envs, which registers it
    code = (
        "import sys, gymnasium\n"
        "assert 'harness.envs' not in sys.modules\n"
        "env = gymnasium.make('harness.envs:smp_sitl/Hover-v0', scenario=sys.argv[1])\n"
        "obs, info = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape, info['sim_time_s'] > 0)\n"
        "env.close()\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(_scenario(tmp_path, 2.0))],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["HoverEnv", "(16,)", "True"]


def _rollout(env, seed: int, n: int) -> list[tuple[bytes, float, bool, bool, float]]:
    """``n`` steps of a PD hold with seeded noise on its actions (same seed, same actions)."""
    rng = np.random.default_rng(1234)
    obs, info = env.reset(seed=seed)
    out = [(obs.tobytes(), 0.0, False, False, info["sim_time_s"])]
    for _ in range(n):
        action = _pd(obs) + rng.normal(0.0, 0.05, 4).astype(np.float32)
        obs, reward, term, trunc, info = env.step(action)
        out.append((obs.tobytes(), reward, term, trunc, info["sim_time_s"]))
        if term or trunc:
            break
    return out


def test_seeded_reset_and_same_actions_repeat_bit_for_bit(tmp_path):
    sc = _scenario(tmp_path, 6.0)
    a = HoverEnv(sc, out_dir=tmp_path / "a", record=True)
    b = HoverEnv(sc, out_dir=tmp_path / "b", record=True)
    try:
        first = _rollout(a, seed=7, n=150)
        again = _rollout(b, seed=7, n=150)
        assert len(first) == 151 and first == again
        truth_a = (tmp_path / "a" / "truth.csv").read_bytes()
        assert truth_a == (tmp_path / "b" / "truth.csv").read_bytes()
        # the same env, reset again with the same seed: the same run
        assert _rollout(a, seed=7, n=150) == first
        # another seed draws other sensor noise
        other = _rollout(a, seed=8, n=150)
        assert [o[0] for o in other] != [f[0] for f in first]
        # one step is one controller step: one vehicle tick
        dts = np.diff([f[4] for f in first])
        assert np.allclose(dts, a.control_period_s) and a.control_period_s == 1 / 36
        # the PD hold took off toward the 2 m target (rewards climb from ~0 toward 1)
        final = np.frombuffer(first[-1][0], dtype=np.float32)
        assert final[OBS["agl_m"]] > 1.0 and first[-1][1] > 0.5
    finally:
        a.close()
        b.close()


@QUIET
def test_make_vec_async_two_envs(tmp_path):
    envs = gym.make_vec(
        harness.envs.HOVER_ID, num_envs=2, vectorization_mode="async",
        scenario=str(_scenario(tmp_path, 3.0)),
    )  # fmt: skip
    try:
        obs, info = envs.reset(seed=[11, 12])
        assert obs.shape == (2, len(OBSERVATION_FIELDS)) and obs.dtype == np.float32
        assert info["seed"].tolist() == [11, 12]
        for _ in range(20):
            actions = np.stack([_pd(o) for o in obs])
            obs, rewards, term, trunc, info = envs.step(actions)
        assert rewards.shape == (2,) and not term.any() and not trunc.any()
        assert np.allclose(info["sim_time_s"], info["sim_time_s"][0])
        assert not np.array_equal(obs[0], obs[1])  # two seeds, two noise draws
    finally:
        envs.close()


def test_two_envs_in_one_process_keep_their_logs(tmp_path, capfd):
    """A SyncVectorEnv steps two envs in this process; their episodes end at different times
    (2 s and 3 s): each end's lines go to its own log, none to the terminal, and the streams
    are put back once both are closed."""
    saved = sys.stdout, sys.stderr
    paths = [_scenario(tmp_path, d, f"s{d}.toml") for d in (2.0, 3.0)]
    envs = gym.vector.SyncVectorEnv(
        [lambda p=p: gym.make(harness.envs.HOVER_ID, scenario=p) for p in paths]
    )
    obs, _ = envs.reset(seed=[1, 2])
    for _ in range(150):  # across two resets of the first env and one of the second
        obs, *_ = envs.step(np.stack([_pd(o) for o in obs]))
    for env in envs.envs:  # the logs of each env's current episode; by default no CSVs
        out_dir = env.unwrapped.out_dir
        assert "progress t_s=0.000" in (out_dir / "vehicle.log").read_text()
        assert "policy in control" in (out_dir / "controller.log").read_text()
        assert not (out_dir / "truth.csv").exists() and not (out_dir / "controller.csv").exists()
    envs.close()
    assert (sys.stdout, sys.stderr) == saved
    out, err = capfd.readouterr()
    assert "sitl vehicle" not in out + err and "fly:" not in out + err, (out + err)[-500:]


def test_bad_scenario_gives_sitl_runs_message(tmp_path, capsys):
    bad = _scenario(tmp_path, 4.0, "bad.toml")
    bad.write_text(bad.read_text().replace("physics_hz = 360", 'physics_hz = "fast"'))
    with pytest.raises(ScenarioError) as exc:
        gym.make(harness.envs.HOVER_ID, scenario=bad)
    message = str(exc.value)
    line = next(i for i, t in enumerate(bad.read_text().splitlines(), 1) if "physics_hz" in t)
    assert message.startswith(f"{bad}:{line}:") and "vehicle.physics_hz" in message
    assert run_command(run_args(bad, tmp_path / "run", in_process=True)) == 2
    assert f"sitl run: error: {message}" in capsys.readouterr().err
    with pytest.raises(ScenarioError, match="cannot read the scenario file"):
        HoverEnv(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="dialect must be one of px4, ardupilot"):
        HoverEnv(_scenario(tmp_path, 4.0), dialect="betaflight")


def test_out_of_range_actions_are_clipped_and_nan_rejected(tmp_path):
    sc = _scenario(tmp_path, 4.0)
    wild, tame = HoverEnv(sc, record=True), HoverEnv(sc)
    try:
        wild.reset(seed=3)
        tame.reset(seed=3)
        low, high = wild.action_space.low, wild.action_space.high
        for k in range(60):
            raw = np.array([2.0, -2.0, 9.0, 3.0]) if k % 2 else np.array([-1e6, 1e6, -9, -1])
            w = wild.step(raw)
            t = tame.step(np.clip(raw, low, high))
            # clipped to the space: exactly the run of the in-range action
            assert w[0].tobytes() == t[0].tobytes() and w[1] == t[1]
            assert w[4]["action_clipped"] and not t[4]["action_clipped"]
            if w[2] or w[3]:
                break
        before = wild.run.sim_time_s
        for bad in ([math.nan, 0, 0, 0.6], [0, 0, 0, math.inf]):
            with pytest.raises(ValueError, match=r"non-finite (roll_rad|thrust_norm)"):
                wild.step(bad)
        with pytest.raises(ValueError, match=r"shape \(4,\)"):
            wild.step([0.0, 0.6])
        assert wild.run.sim_time_s == before  # rejected: nothing reached the sim
        truth = (wild.out_dir / "truth.csv").read_text()
        assert "nan" not in truth.lower()
    finally:
        wild.close()
        tame.close()


def test_truncated_at_the_scenarios_time_limit(tmp_path):
    env = HoverEnv(_scenario(tmp_path, 3.0))
    try:
        obs, info = env.reset(seed=0)
        first_tick = round(info["sim_time_s"] * 36)
        steps = 0
        while True:
            obs, _reward, term, trunc, info = env.step(_pd(obs))
            steps += 1
            if term or trunc:
                break
        assert trunc and not term and "termination" not in info
        last_tick = round(3.0 * 36) - 1  # the last tick fly answers before the vehicle stops
        assert info["sim_time_s"] == pytest.approx(last_tick / 36.0)
        assert steps == last_tick - first_tick  # one step per tick, none left out
    finally:
        env.close()


def test_terminated_on_a_crash_thrust_zero_in_flight(tmp_path):
    env = HoverEnv(_scenario(tmp_path, 20.0))
    try:
        obs, info = env.reset(seed=0)
        while obs[OBS["agl_m"]] < 3.0:  # climb toward a 4 m target ...
            obs, _r, term, trunc, info = env.step(_pd(obs, target_boost=2.0))
            assert not (term or trunc)
        t_cut = info["sim_time_s"]
        while True:  # ... then cut the thrust
            obs, reward, term, trunc, info = env.step([0.0, 0.0, 0.0, 0.0])
            if term or trunc:
                break
        assert term and not trunc and reward == -10.0
        assert info["termination"].startswith("crash: hard touch-down")
        assert 0.5 < info["sim_time_s"] - t_cut < 2.0
        with pytest.raises(RuntimeError, match="call reset"):
            env.step([0.0, 0.0, 0.0, 0.6])
    finally:
        env.close()


def test_terminated_when_fly_safety_takes_over(tmp_path):
    """Full thrust: past fly's 10 m ceiling its envelope commands LAND; the policy has lost
    control, so the episode ends there, with fly's reason."""
    env = HoverEnv(_scenario(tmp_path, 20.0))
    try:
        env.reset(seed=0)
        for _ in range(36 * 10):
            obs, reward, term, trunc, info = env.step([0.0, 0.0, 0.0, 1.0])
            if term or trunc:
                break
        assert term and reward == -10.0
        assert re.search(r"fly took the policy off: SAFETY: height .* above ceiling 10 m -> LAND",
                         info["termination"]), info["termination"]  # fmt: skip
        assert obs[OBS["agl_m"]] > 10.0
    finally:
        env.close()


def test_a_link_outage_is_one_longer_step_not_the_end(tmp_path):
    """0.5 s without telemetry (shorter than PX4's COM_OF_LOSS_T, 1 s): fly has nothing to
    answer, so the step that spans it lasts until its next estimate; the episode goes on."""
    outage = '\n[[events]]\nt_s = 3.0\nuntil_s = 3.5\ntype = "link_outage"\n'
    env = HoverEnv(_scenario(tmp_path, 6.0, "outage.toml", outage))
    try:
        obs, info = env.reset(seed=0)
        times = [info["sim_time_s"]]
        while True:
            obs, _r, term, trunc, info = env.step(_pd(obs))
            times.append(info["sim_time_s"])
            if term or trunc:
                break
        assert trunc and not term
        gaps = [b - a for a, b in itertools.pairwise(times) if b - a > 1.5 / 36]
        assert len(gaps) == 1 and 0.45 < gaps[0] < 0.6, gaps
    finally:
        env.close()


def test_ardupilot_dialect(tmp_path):
    env = gym.make(harness.envs.HOVER_ID, scenario=_scenario(tmp_path, 5.0), dialect="ardupilot")
    try:
        assert env.unwrapped.scenario.vehicle.flavor == "ardupilot"
        obs, info = env.reset(seed=0)
        # ArduCopter refuses to arm for SIM_PREARM_S = 2 s; then the policy gets control
        assert 2.0 < info["sim_time_s"] < 4.0
        times = [info["sim_time_s"]]
        for _ in range(36):
            obs, _r, term, trunc, info = env.step(_pd(obs))
            times.append(info["sim_time_s"])
        assert not (term or trunc) and np.allclose(np.diff(times), 1 / 36)
        assert obs[OBS["agl_m"]] > 0.2  # the raw thrust lifted it (GUID_OPTIONS = 8)
    finally:
        env.close()


def test_readme_shows_the_gym_example_and_it_runs():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    code = (ROOT / "examples/gym_rollout.py").read_text().split('"""', 2)[2].lstrip("\n")
    assert code in blocks, "README's Gymnasium block is not examples/gym_rollout.py"
    r = subprocess.run(
        [sys.executable, "examples/gym_rollout.py"], cwd=ROOT, capture_output=True, text=True,
        timeout=180,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    returns = dict(re.findall(r"^(random|PD): return (-?[\d.]+)", r.stdout, flags=re.M))
    assert set(returns) == {"random", "PD"}, r.stdout
    assert float(returns["PD"]) > 900 > float(returns["random"])  # 30 s = 1071 steps, <= 1 each


def test_docs_tables_are_the_spaces():
    """docs/gymnasium.md's action and observation tables list spaces.py's fields in order."""
    text = (ROOT / "docs" / "gymnasium.md").read_text()
    action = text[text.index("## Action") : text.index("## Observation")]
    observation = text[text.index("## Observation") : text.index("## Reward")]
    row = re.compile(r"^\| (\d+) \| `(\w+)` \|", flags=re.M)
    assert row.findall(action) == [(str(i), f[0]) for i, f in enumerate(ACTION_FIELDS)]
    assert row.findall(observation) == [(str(i), f[0]) for i, f in enumerate(OBSERVATION_FIELDS)]
    for name, low, high, _ in ACTION_FIELDS[:2]:
        assert f"| `{name}` | {low:.4f} | {high:.4f} |" in action
