"""One scenario run in this process: the vehicle and ``fly`` over an in-memory MAVLink link.

``sitl run --in-process`` and ``sitl sweep`` run a scenario without starting processes. What
runs is what the two-process run runs:

- the vehicle: :class:`harness.vehicle.SimulatedVehicle` with its plugins (scenario events,
  camera), built from the parsed ``sitl vehicle`` command line the launcher would exec
  (:func:`harness.runner.command_lines.vehicle_argv`, :func:`harness.vehicle_cli.build_config`);
- the controller: ``fly``'s own :func:`controllers.cli.main` on the parsed ``fly`` command line
  (:func:`~harness.runner.command_lines.controller_argv`), its session talking over the
  in-memory link instead of ``--connect``;
- between them a :class:`~link_protocol.memory_wire.MemoryWire`: the same MAVLink 2 datagrams
  (same framer and decoder, same signing), the vehicle's end where ``udpout://`` was
  (:class:`~harness.mavlink.memory_link.MemoryLink`), the controller's where ``udpin://`` was
  (:class:`~controllers.link.memory.MemoryConnection`).

Scheduling, and why it is the lockstep run: each end runs in a greenlet. The vehicle's end of
the link, when the vehicle reads it, runs the controller until the controller would wait for
input again; the controller, where it would wait, hands back. So in every tick the vehicle
publishes its burst, then in its lockstep wait polls the link; the controller reads the burst,
steps and answers; the poll returns the answer. That is the order of the lockstep protocol
(docs/architecture.md, "Lockstep protocol") with nothing left to the operating system, so the
run writes the same truth.csv and controller.csv as the two-process run, byte for byte. Each
end prints into its own log (:mod:`harness.runner.routed_output`).

Stepping (what a Gymnasium environment builds on): :meth:`InProcessRun.reset` builds both ends
and runs to the first pause, :meth:`InProcessRun.step` to the next one: the start of the
vehicle's next tick, or, when the controller flies an :class:`ActionPolicy`, that policy's next
step (the estimate it got in :attr:`InProcessRun.estimate`; ``step(action)`` answers it).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable
from typing import IO, Any

from greenlet import GreenletExit, getcurrent, greenlet

from controllers import cli as fly_cli
from controllers.link.memory import MemoryTransport
from controllers.policies import AttitudeThrust, plugin_origin, registry
from harness.mavlink.memory_link import MemoryLink
from harness.runner.command_lines import (
    VehicleOptions,
    add_camera_stream,
    controller_argv,
    vehicle_argv,
)
from harness.runner.routed_output import route_to, routed_streams
from harness.runner.run_paths import RunPaths
from harness.scenario.schema import Scenario
from harness.vehicle import SimulatedVehicle, VehiclePlugin
from harness.vehicle_cli import VehicleSetupError, add_vehicle_parser, announce, build_config
from harness.vehicle_cli import report as report_vehicle
from link_protocol.memory_wire import MemoryWire

#: the port in the command lines' ``--connect udpin://127.0.0.1:PORT`` (parsed, never opened)
IN_PROCESS_PORT = 14540

_TICK, _ACTION = "tick", "action"


def in_process_refusal(scenario: Scenario) -> str | None:
    """Why ``scenario`` keeps the two-process run (one line), or ``None`` if it can run here."""
    cmd = scenario.controller.command
    if not cmd or cmd[0] != "fly":
        return f"its controller command is {cmd[0]!r}, not fly: it runs as its own process"
    name = cmd[1] if len(cmd) > 1 else ""
    if name not in registry() or plugin_origin(name) is not None:
        return f"`fly {name}` is not a built-in fly policy: plug-ins run as their own process"
    if scenario.vehicle.clock != "lockstep":
        return "its clock is realtime (paced on the wall clock), not lockstep"
    runner = sorted({e.type for e in scenario.events if e.handled_by == "runner"})
    if runner:
        return f"its {', '.join(runner)} events act on the controller's process"
    return None


class ActionPolicy:
    """A ``fly`` policy whose commands come from the caller of :meth:`InProcessRun.step` (a
    Gymnasium environment, say): at each policy step in flight the run pauses, the estimate in
    :attr:`InProcessRun.estimate`; the next ``step(action)`` answers it with ``action``, an
    :class:`~controllers.policies.AttitudeThrust` (the session's safety limits still apply)."""

    signal_names: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.run: InProcessRun | None = None

    def reset(self, estimate) -> None:
        pass

    def step(self, estimate, t_s: float) -> tuple[AttitudeThrust, dict]:
        assert self.run is not None, "ActionPolicy: give it to an InProcessRun"
        return self.run._pause_for_action(estimate), {}

    def close(self) -> None:
        pass


class _TickPause(VehiclePlugin):
    """Pauses the vehicle at the start of every tick (back to :meth:`InProcessRun.step`)."""

    def __init__(self, run: InProcessRun) -> None:
        self.run = run

    def on_tick_start(self, now_s: float, truth) -> None:
        self.run._main.switch(_TICK)


class _ProgressLines:
    """The vehicle's ``--progress`` stream: into vehicle.log, and each line to a callback."""

    def __init__(self, log: IO[str], on_line: Callable[[str], None] | None) -> None:
        self.log, self.on_line = log, on_line

    def write(self, text: str) -> int:
        self.log.write(text)
        if self.on_line is not None:
            self.on_line(text)
        return len(text)

    def flush(self) -> None:
        self.log.flush()


class _SeedEnv:
    """``SITL_SEED`` = the run's seed while ``fly`` builds its policy (``fly smp`` draws its
    reservoir from it, as from the launcher's environment), then what it was. The variable is
    the process's: runs in threads of one process (a Dask worker) build one at a time."""

    _lock = threading.Lock()

    def __init__(self, seed: int) -> None:
        self._lock.acquire()
        self._held = True
        self._saved = os.environ.get("SITL_SEED")
        os.environ["SITL_SEED"] = str(seed)

    def release(self) -> None:
        if not self._held:
            return
        self._held = False
        if self._saved is None:
            os.environ.pop("SITL_SEED", None)
        else:
            os.environ["SITL_SEED"] = self._saved
        self._lock.release()


class InProcessRun:
    """Vehicle + controller + in-memory link of one scenario run (see the module docstring).

    ``policy``: flown instead of the scenario's ``fly`` policy (its options still parse), e.g.
    an :class:`ActionPolicy`. ``pause_each_tick``: :meth:`step` returns at every tick (default:
    yes, unless the policy is an :class:`ActionPolicy`: then only at its steps; off: at the
    end). ``on_progress_line``: gets each of the
    vehicle's ``progress t_s=...`` lines (once per sim second), in the vehicle's greenlet.
    ``record``: write truth.csv and controller.csv (off: neither, the logs only; the
    Gymnasium env's default, ~10 % faster).
    """

    def __init__(
        self,
        scenario: Scenario,
        paths: RunPaths,
        *,
        seed: int,
        vehicle_options: VehicleOptions | None = None,
        policy: Any = None,
        pause_each_tick: bool | None = None,
        on_progress_line: Callable[[str], None] | None = None,
        python: str = sys.executable,
        record: bool = True,
    ) -> None:
        self.scenario, self.paths, self.seed = scenario, paths, seed
        self.record = record
        self.vehicle_options = vehicle_options
        self.policy = policy
        if isinstance(policy, ActionPolicy):
            policy.run = self
        if pause_each_tick is None:
            pause_each_tick = not isinstance(policy, ActionPolicy)
        self.pause_each_tick = pause_each_tick
        self.on_progress_line = on_progress_line
        self.python = python
        self.controller_argv: list[str] = []
        self.vehicle_argv: list[str] = []
        self.wire: MemoryWire | None = None
        self.session = None  # fly's Session, once it is built
        self.vehicle: SimulatedVehicle | None = None
        self.vehicle_result = None
        self.controller_code: int | None = None
        self.vehicle_code: int | None = None
        self.controller_exit_s: float | None = None
        self.controller_died_unanswered = False
        self.controller_interrupted = False
        self._ctl: greenlet | None = None
        self._veh: greenlet | None = None
        self._main = getcurrent()
        self._awaiting_action = False
        self._estimate = None
        self._last_action = AttitudeThrust(0.0, 0.0, 0.0, 0.0)
        self._paused_s = 0.0
        self._pause_t0 = time.monotonic()
        self._logs: list[IO[str]] = []
        self._routing: contextlib.ExitStack | None = None

    # -- life cycle -------------------------------------------------------------------------

    @property
    def estimate(self):
        """The controller's latest estimate (:class:`controllers.link.estimate.Estimate`)."""
        if self._awaiting_action:
            return self._estimate
        return getattr(self.session, "estimate", None)

    def run_clock(self) -> float:
        """``time.monotonic()`` less the time the caller held the run paused between steps:
        the controller's wall clock (its link-loss timeout must not fire while, say, an agent
        trains between two steps)."""
        return time.monotonic() - self._paused_s

    def _switch(self, g: greenlet, value: Any = None) -> Any:
        """Resume ``g`` until the run pauses again; the time until the next resume is paused."""
        self._paused_s += time.monotonic() - self._pause_t0
        try:
            return g.switch() if value is None else g.switch(value)
        finally:
            self._pause_t0 = time.monotonic()

    @property
    def done(self) -> bool:
        return self._veh is None or self._veh.dead

    @property
    def sim_time_s(self) -> float:
        return self.vehicle.clock.now_s if self.vehicle is not None else 0.0

    def reset(self, seed: int | None = None) -> None:
        """(Re)build vehicle and controller (``seed``: the run's seed) and run to the first
        pause. The controller starts first, as in ``sitl run``; if it ends before the vehicle
        could start (a usage error), the vehicle is not started (:attr:`done`)."""
        self.close()
        if seed is not None:
            self.seed = seed
        sc, paths = self.scenario, self.paths
        paths.out_dir.mkdir(parents=True, exist_ok=True)
        if sc.controller.schedule_flag:
            import json

            paths.setpoints_json.write_text(
                json.dumps({"setpoints": sc.setpoints.to_json()}, indent=2) + "\n"
            )
        port = IN_PROCESS_PORT
        self.controller_argv = controller_argv(sc, port, paths, self.python, log=self.record)
        self.vehicle_argv = vehicle_argv(
            sc, port, paths, self.seed, self.python, None, self.vehicle_options,
            truth_csv=self.record,
        )  # fmt: skip
        add_camera_stream(sc, self.controller_argv, self.vehicle_argv, avoid_port=port)
        parser = argparse.ArgumentParser(prog="sitl")
        add_vehicle_parser(parser.add_subparsers(dest="command"))
        self._vehicle_args = parser.parse_args(self.vehicle_argv[3:])
        self.wire = MemoryWire()
        self.wire.resume_controller = self._resume_controller
        self.wire.block_controller = self._block_controller
        self.session = self.vehicle = self.vehicle_result = None
        self.controller_code = self.vehicle_code = self.controller_exit_s = None
        self.controller_died_unanswered = self.controller_interrupted = False
        self._ctl_log = open(paths.controller_log, "w", encoding="utf-8", buffering=1)  # noqa: SIM115
        self._veh_log = open(paths.vehicle_log, "w", encoding="utf-8", buffering=1)  # noqa: SIM115
        self._logs = [self._ctl_log, self._veh_log]
        self._routing = contextlib.ExitStack()
        self._routing.enter_context(routed_streams())
        self._main = getcurrent()
        self._paused_s, self._pause_t0 = 0.0, time.monotonic()
        self._ctl = greenlet(self._controller_main, parent=self._main)
        self._veh = greenlet(self._vehicle_main, parent=self._main)
        self._resume_controller()
        if self._ctl.dead:  # e.g. a usage error: the vehicle never starts, as in sitl run
            self._veh = None
            return
        self._pause = self._switch(self._veh)
        if self.done:
            self.finish_controller()

    def step(self, action: AttitudeThrust | None = None) -> bool:
        """Run to the next pause (see :class:`InProcessRun`); ``action`` answers a pending
        :class:`ActionPolicy` step. Returns False once the run has ended (then the controller
        has been given the vehicle's end)."""
        if self.done:
            return False
        if self._awaiting_action:
            if action is None:
                raise ValueError("the controller waits for an action: step(AttitudeThrust(...))")
            self._pause = self._switch(self._ctl, action)
        else:
            self._pause = self._switch(self._veh)
        if self.done:
            self.finish_controller()
            return False
        return True

    def run_to_end(self) -> None:
        """Step until the vehicle's end, then let the controller see it."""
        while self.step():
            pass

    def finish_controller(self, grace_wall_s: float = 2.0) -> None:
        """After the vehicle's end: the controller reads what it was sent (the POWEROFF
        HEARTBEAT on which ``fly`` ends); one that is still running after ``grace_wall_s`` of its
        own wall-clock waits is interrupted, as the launcher's SIGINT/SIGTERM would."""
        g = self._ctl
        if g is None:
            return
        deadline = time.monotonic() + grace_wall_s
        while not g.dead:
            wire = self.wire
            if not wire.to_controller:
                now = time.monotonic()
                if now >= deadline:
                    break
                wake = wire.wake_at_s if wire.wake_at_s is not None else now
                time.sleep(max(0.0, min(wake, deadline) - now))
            self._resume_controller()
        if not g.dead:
            self.controller_interrupted = True
            g.parent = getcurrent()
            g.throw(KeyboardInterrupt)

    def close(self) -> None:
        """End a run still going (the vehicle stops as on SIGINT) and release its files."""
        if self._veh is not None and not self._veh.dead:
            if self.vehicle is not None:
                self.vehicle.stop()
            while not self._veh.dead:
                self._pause = (
                    self._ctl.switch(self._last_action)
                    if self._awaiting_action
                    else self._veh.switch()
                )
        if self._ctl is not None and not self._ctl.dead:
            self.finish_controller(grace_wall_s=0.0)
        self._ctl = self._veh = None
        if self._routing is not None:
            self._routing.close()
            self._routing = None
        for f in self._logs:
            f.close()
        self._logs = []

    # -- the two ends -----------------------------------------------------------------------

    def _controller_main(self) -> int:
        route_to(self._ctl_log)
        code: int
        self._seed_env = _SeedEnv(self.seed)
        try:
            code = fly_cli.main(
                self.controller_argv[3:],
                transport=MemoryTransport(self.wire),
                policy=self.policy,
                on_session=self._on_session,
                wall_clock=self.run_clock,
            )
        except SystemExit as exc:  # argparse: usage errors (exit 2), --help
            code = exc.code if isinstance(exc.code, int) else 1
        except GreenletExit:
            code = 1
        except BaseException:  # what the interpreter does with an uncaught exception
            traceback.print_exc()
            code = 1
        finally:
            self._seed_env.release()
        self.controller_code = code
        self.controller_exit_s = self.sim_time_s
        vehicle = self.vehicle
        if vehicle is not None and not self.done and vehicle.server.setpoints_received() == 0:
            # it never answered: a two-process vehicle would hold tick 0 until stopped
            self.controller_died_unanswered = True
            vehicle.stop()
        return code

    def _on_session(self, session) -> None:
        self.session = session
        self._seed_env.release()  # the policy is built: it has read the variable

    def _vehicle_main(self):
        route_to(self._veh_log)
        args = self._vehicle_args
        try:
            config = build_config(args, links=(MemoryLink(self.wire),))
        except VehicleSetupError as exc:
            print(f"sitl vehicle: error: {exc}", file=sys.stderr)
            self.vehicle_code = 2
            return None
        config.synchronous_link = True
        if self.pause_each_tick:
            config.plugins = (_TickPause(self), *config.plugins)
        announce(args, config, sys.stderr)
        progress = _ProgressLines(self._veh_log, self.on_progress_line)
        try:
            self.vehicle = SimulatedVehicle(config, progress=progress)
            result = self.vehicle.run()
        except OSError as exc:  # e.g. the camera's port
            print(f"sitl vehicle: error: {exc}", file=sys.stderr)
            self.vehicle_code = 2
            return None
        except Exception:
            traceback.print_exc()
            self.vehicle_code = 1
            return None
        report_vehicle(result, sys.stderr)
        self.vehicle_result = result
        self.vehicle_code = 0
        return result

    # -- scheduling -------------------------------------------------------------------------

    def _resume_controller(self) -> None:
        """Run the controller until it waits for input again (or ends, or pauses for an
        action); it then returns here (its parent is the greenlet that resumed it)."""
        g = self._ctl
        if g is None or g.dead:
            return
        here = getcurrent()
        if g.parent is not here:
            g.parent = here
        g.switch()

    def _block_controller(self) -> None:
        self._ctl.parent.switch()

    def _pause_for_action(self, estimate) -> AttitudeThrust:
        """Pause for the caller's action; once the vehicle has ended (the controller still
        steps on its last burst) nobody will give one: the last action is held."""
        self._estimate = estimate
        if self.done:
            return self._last_action
        self._awaiting_action = True
        try:
            action = self._main.switch(_ACTION)
        finally:
            self._awaiting_action = False
        if not isinstance(action, AttitudeThrust):  # resumed to end the run (close)
            action = self._last_action
        self._last_action = action
        return action
