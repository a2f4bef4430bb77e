"""``smp_sitl/Hover-v0``: the simulated vehicle as a Gymnasium environment.

What runs is ``sitl run --in-process`` (:class:`~harness.runner.inprocess.InProcessRun`): the
vehicle (JSBSim, sensors, the autopilot's attitude loop, the scenario's events) and ``fly``'s
session over the in-memory MAVLink link, with the agent's actions in place of fly's policy
(:class:`~harness.runner.inprocess.ActionPolicy`). So an action goes the way any policy's
setpoint goes: fly's safety limits, SET_ATTITUDE_TARGET bytes, the autopilot, the inner loop;
and an observation is what fly's policies see, its :class:`~controllers.link.estimate.Estimate`.
One step is one controller step: one vehicle tick, ``1 / control_hz`` of sim time (1/36 s in
the default scenario). Layouts and units: :mod:`harness.envs.spaces`; reward:
:mod:`harness.envs.task`; the user's page: docs/gymnasium.md.

An episode starts as a run starts: the vehicle on the ground, fly arms it and switches to the
attitude-control mode (PX4 OFFBOARD, ArduPilot GUIDED_NOGPS); :meth:`HoverEnv.reset` returns
the first estimate the policy gets (about 0.2 s of sim time in on PX4). It ends:

- terminated: the vehicle crashed (the vehicle's crash detector), or fly took the policy off
  (its safety envelope commanded LAND, the autopilot disarmed or left the mode);
- truncated: at the last controller step of the scenario's ``duration_s``.

``reset(seed=s)`` runs the scenario with seed ``s``, as ``sitl run --seed s`` does (the same
sensor noise and events); ``reset()`` draws the next seed from the env's ``np_random``.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from controllers.policies import AttitudeThrust
from harness.autopilot.dialects import FLAVORS, conventions_for
from harness.envs.spaces import action_space, checked_action, observation, observation_space
from harness.envs.task import HoverTask
from harness.runner.command_lines import VehicleOptions
from harness.runner.inprocess import ActionPolicy, InProcessRun, in_process_refusal
from harness.runner.run_paths import RunPaths
from harness.scenario.schema import Scenario, load_scenario, override

#: the default scenario (packaged): take off, hover at 2 m above the start point for 30 s
DEFAULT_SCENARIO = Path(__file__).with_name("hover.toml")
#: ArduPilot reads SET_ATTITUDE_TARGET thrust as thrust only with GUID_OPTIONS bit 3
_ARDUPILOT_RAW_THRUST = {"GUID_OPTIONS": 8.0}


class _Actions(ActionPolicy):
    """:class:`ActionPolicy` that notes each request, so that the env tells a pause for an
    action from a pause at a vehicle tick (fly no longer asking = the policy lost control)."""

    def __init__(self) -> None:
        super().__init__()
        self.requested = False

    def step(self, estimate, t_s: float):
        self.requested = True
        return super().step(estimate, t_s)


def with_dialect(scenario: Scenario, dialect: str | None) -> Scenario:
    """The scenario with its vehicle speaking ``dialect`` ("px4" or "ardupilot"; None: as
    written). ArduPilot gets GUID_OPTIONS = 8 (raw thrust) unless the scenario sets it; going
    to PX4 drops the ArduPilot-only parameters."""
    if dialect is None or dialect == scenario.vehicle.flavor:
        return scenario
    if dialect not in FLAVORS:
        raise ValueError(f"dialect must be one of {', '.join(FLAVORS)}, got {dialect!r}")
    params = dict(scenario.vehicle.params)
    if dialect == "ardupilot":
        params = {**_ARDUPILOT_RAW_THRUST, **params}
    else:
        ardupilot_only = {spec.name for spec in conventions_for("ardupilot").extra_params()}
        params = {k: v for k, v in params.items() if k not in ardupilot_only}
    return override(scenario, vehicle=replace(scenario.vehicle, flavor=dialect, params=params))


class HoverEnv(gym.Env):
    """The vehicle hovering at the scenario's setpoints (see the module docstring).

    ``scenario``: a scenario file (default :data:`DEFAULT_SCENARIO`); a bad one raises
    :class:`~harness.scenario.ScenarioError` with ``sitl run``'s file:line:key message.
    ``dialect``: "px4" or "ardupilot" (default: the scenario's ``vehicle.flavor``).
    ``out_dir``: where each episode's run files go (vehicle.log, controller.log; overwritten
    by the next episode); default a temporary directory removed by :meth:`close`.
    ``record``: also write truth.csv and controller.csv (off by default: ~10 % faster).
    ``hover_scale_m``, ``termination_penalty``: the reward's (:mod:`harness.envs.task`).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        scenario: str | Path | None = None,
        dialect: str | None = None,
        *,
        out_dir: str | Path | None = None,
        record: bool = False,
        hover_scale_m: float = 2.0,
        termination_penalty: float = 10.0,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: this env renders nothing (None)")
        sc = with_dialect(load_scenario(DEFAULT_SCENARIO if scenario is None else scenario),
                          dialect)  # fmt: skip
        refusal = in_process_refusal(sc)
        if refusal is not None:
            raise ValueError(f"{sc.path}: the env runs scenarios in one process, this one "
                             f"cannot: {refusal}")  # fmt: skip
        self.scenario = sc
        self.task = HoverTask(sc, hover_scale_m, termination_penalty)
        #: sim time of one step [s]: one vehicle tick, the controller's step period
        self.control_period_s = 1.0 / sc.vehicle.control_hz
        self.render_mode = None
        self.action_space = action_space()
        self.observation_space = observation_space()
        self._own_dir = out_dir is None
        self.out_dir = Path(tempfile.mkdtemp(prefix="smp_sitl_env_") if out_dir is None
                            else out_dir)  # fmt: skip
        self._actions = _Actions()
        self._run = InProcessRun(
            sc, RunPaths(self.out_dir), seed=sc.seed, policy=self._actions,
            pause_each_tick=True, vehicle_options=VehicleOptions(tlog=False), record=record,
        )  # fmt: skip
        self._started = False  # a run is going (reset and not ended)
        self._episode_over = True
        self._end_tick = 0
        self._hold = AttitudeThrust(0.0, 0.0, 0.0, 0.0)
        self._closed = False

    # -- Gymnasium API --------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options {sorted(options)}: this env takes none")
        if self._closed:
            raise RuntimeError("the env is closed")
        run_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        self._end_run()
        run, acts = self._run, self._actions
        acts.requested = False
        self._hold = AttitudeThrust(0.0, 0.0, 0.0, 0.0)
        run.reset(seed=run_seed)
        self._started = True
        while not acts.requested:
            if not run.step():
                self._end_run()
                raise RuntimeError(
                    f"the episode never started: fly did not hand control to the policy "
                    f"({self._controller_reason()}); see {run.paths.controller_log}"
                )
        cfg = run.vehicle.config
        self._end_tick = round(cfg.duration_s * cfg.clock.control_hz)
        self._episode_over = False
        obs, info = self._observe()
        return obs, info

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._episode_over:
            raise RuntimeError("the episode has ended (terminated or truncated): call reset()")
        (roll, pitch, yaw, thrust), clipped = checked_action(action)
        cmd = AttitudeThrust(roll, pitch, yaw, thrust)
        self._hold = cmd
        run, acts = self._run, self._actions
        acts.requested = False
        alive = run.step(cmd)
        # tick by tick until fly asks again: the next tick, or later while it gets no telemetry
        # (a scenario's link outage); fly out of its flying phase asks no more
        in_control = True
        while alive and not acts.requested:
            in_control = self._policy_in_control()
            if not in_control:
                break
            alive = run.step()
        vehicle = run.vehicle
        termination = None
        if vehicle.crash.crashed:
            termination = f"crash: {vehicle.crash.reason}"
        elif not in_control:
            termination = f"fly took the policy off: {self._controller_reason()}"
        terminated = termination is not None
        truncated = not terminated and (not alive or vehicle.clock.tick >= self._end_tick - 1)
        obs, info = self._observe()
        info["action_clipped"] = clipped
        reward = self.task.reward(self._errors, terminated)
        if terminated:
            info["termination"] = termination
        if terminated or truncated:
            self._episode_over = True
            self._end_run()
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        if self._closed:
            return
        self._end_run()
        self._closed = True
        if self._own_dir:
            shutil.rmtree(self.out_dir, ignore_errors=True)

    # -- helpers ------------------------------------------------------------------------------

    @property
    def run(self) -> InProcessRun:
        """The in-process run of the current episode (its files: ``run.paths``)."""
        return self._run

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        run = self._run
        est = run.estimate
        t_s = run.sim_time_s
        self._errors = self.task.errors(est, t_s)
        hover_error_m = math.hypot(*self._errors)
        info = {"sim_time_s": t_s, "hover_error_m": hover_error_m, "seed": run.seed}
        return observation(est, *self._errors), info

    def _policy_in_control(self) -> bool:
        """Whether fly's session is still in its flying phase (the one that steps a policy)."""
        phase = getattr(self._run.session, "phase", None)
        return phase is not None and phase.name == "FLYING"

    def _controller_reason(self) -> str:
        session = self._run.session
        reason = getattr(session, "reason", "") if session is not None else ""
        phase = getattr(session, "phase", None)
        return reason or f"its session is in phase {getattr(phase, 'name', phase)}"

    def _end_run(self) -> None:
        """End the current run where it is: the vehicle stops (as on SIGINT) after answering
        the pending request with the last action, fly sees it power off, the files close."""
        run = self._run
        if not self._started:
            return
        self._started = False
        if not run.done and run.vehicle is not None:
            run.vehicle.stop()
            while run.step(self._hold):
                pass
        run.close()
