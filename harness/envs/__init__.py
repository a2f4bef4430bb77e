"""Gymnasium environments on the simulated vehicle; importing this module registers them.

``import harness.envs`` registers ``smp_sitl/Hover-v0`` (:class:`harness.envs.hover.HoverEnv`),
so both ``gymnasium.make("smp_sitl/Hover-v0")`` after the import and
``gymnasium.make("harness.envs:smp_sitl/Hover-v0")`` work. Keyword arguments of ``make`` go to
the env: ``scenario`` (a scenario file), ``dialect`` ("px4"/"ardupilot"), ``out_dir``,
``hover_scale_m``, ``termination_penalty``. The env is documented in docs/gymnasium.md.

The env's module (JSBSim, the vehicle, fly) is imported when an env is made, not here.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

HOVER_ID = "smp_sitl/Hover-v0"

__all__ = ["HOVER_ID", "HoverEnv"]

if HOVER_ID not in registry:
    # no max_episode_steps: the scenario's duration_s truncates (it varies with the scenario)
    register(id=HOVER_ID, entry_point="harness.envs.hover:HoverEnv", nondeterministic=False)


def __getattr__(name: str):
    if name == "HoverEnv":
        from harness.envs.hover import HoverEnv

        return HoverEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
