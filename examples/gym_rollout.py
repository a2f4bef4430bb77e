"""Roll out a random policy and a PD hover controller in the Gymnasium environment
``smp_sitl/Hover-v0`` and print their returns (README "Gymnasium environment";
docs/gymnasium.md has the observation and action tables). Run: python examples/gym_rollout.py
"""

import gymnasium as gym
import numpy as np

import harness.envs  # noqa: F401  (registers smp_sitl/Hover-v0)


def pd(obs: np.ndarray) -> np.ndarray:
    """Thrust from the height error and sink rate; tilt toward the target (yaw held at 0)."""
    vel_n, vel_e, vel_d, agl, err_up, err_n, err_e = obs[[3, 4, 5, 12, 13, 14, 15]]
    thrust = 0.63 + 0.15 * err_up + 0.3 * vel_d  # hovers near 0.63 (dead band 0.40)
    a_n, a_e = 0.5 * err_n - vel_n, 0.5 * err_e - vel_e  # wanted acceleration [m/s^2]
    roll, pitch = (a_e / 9.81, -a_n / 9.81) if agl > 0.15 else (0.0, 0.0)
    return np.array([roll, pitch, 0.0, thrust], dtype=np.float32)


env = gym.make("smp_sitl/Hover-v0")  # kwargs: scenario=PATH, dialect="px4"|"ardupilot"
env.action_space.seed(1)
for name, policy in (("random", lambda obs: env.action_space.sample()), ("PD", pd)):
    obs, info = env.reset(seed=1)
    episode_return, terminated, truncated = 0.0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        episode_return += reward
    end = info.get("termination", "time limit")
    print(
        f"{name}: return {episode_return:.1f} in {info['sim_time_s']:.2f} s sim ({end}), "
        f"final hover error {info['hover_error_m']:.3f} m"
    )
env.close()
