"""The simulated vehicle: JSBSim quadrotor + sensors + PX4-like autopilot + MAVLink endpoint.

One control tick (``1 / control_hz`` of simulation time)::

    state    = fdm.state()                      ground truth at now_s
    crashed  = crash.update(state)
    readings = sensors.sample(state)
    server.poll(now_s)                          commands and setpoints that arrived meanwhile
    commander.update(now_s, state, crashed)     timers, failsafes, landed state (sim time)
    server.publish(now_s, state, readings)      heartbeat + due streams, LOCAL_POSITION_NED last
    [lockstep] server.wait_for_setpoint(...)    the controller's answer to this tick
    fdm.command(commander.inner_loop_command(now_s, state)); fdm.step(steps_per_tick)

The loop never imports the controller; it only sees MAVLink.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from harness.autopilot.battery import BatteryModel
from harness.autopilot.commander import Commander
from harness.autopilot.dialects import conventions_for
from harness.autopilot.estimator_status import EstimatorStatus
from harness.autopilot.failsafe_params import failsafe_specs
from harness.autopilot.failsafes import SystemFailsafes
from harness.autopilot.params import ParameterTable
from harness.clock import ClockConfig, ClockMode, LockstepStart, SimClock
from harness.dynamics.crash import CrashDetector
from harness.dynamics.fdm import FdmConfig, QuadrotorFdm
from harness.dynamics.state import IDLE_COMMAND, InnerLoopCommand, VehicleState
from harness.mavlink.server import VehicleServer
from harness.recording import TlogWriter, TruthRecorder
from harness.sensors import SensorReadings, SensorSuite, SensorSuiteConfig

PX4_SITL_LINKS = ("udpout://127.0.0.1:14540", "udpout://127.0.0.1:14550")
#: ArduCopter SITL's first serial port: a TCP server on 5760 (MAVProxy/`fly` connect as clients).
ARDUPILOT_SITL_LINKS = ("tcpin://0.0.0.0:5760",)

FREE_RUN_PATIENCE_WALL_S = 1.0
"""Lockstep as fast as possible, disengaged: for this long after the last answer each tick waits
up to 1 ms for the controller to come back; after it, each tick only polls."""

# SIM_* parameters that are sensor settings (same SI units on both sides).
SIM_PARAM_TO_SENSOR = {
    "SIM_BARO_RND": "baro.noise_std_m",
    "SIM_GPS_NOISE": "gps.horizontal_noise_std_m",
    "SIM_GPS_LAG": "gps.lag_s",
    "SIM_ACC_RND": "imu.accel_noise_std_mps2",
    "SIM_GYR_RND": "imu.gyro_noise_std_radps",
    "SIM_RNG_RND": "rangefinder.noise_std_m",
}


class VehiclePlugin:
    """Extension point of the vehicle loop (scenario events, camera, fault injection, ...).

    Subclass and override what you need; every hook runs on simulation time, once per control
    tick, in this order::

        on_tick_start(now_s, truth)              change FDM/sensor settings for this tick
        filter_readings(now_s, readings)         perturb raw sensor readings
        filter_estimate(now_s, estimate)         perturb what the autopilot publishes
        before_publish(now_s, truth, estimate)   side channels that must precede the telemetry
        filter_command(now_s, command)           actuator-side faults, holding a command
        close()

    A plugin gets the vehicle in :meth:`attach` (FDM, sensors, commander, server, truth
    recorder). Plugins must not import ``controllers``. The vehicle binds the hooks a plugin's
    class overrides once, after :meth:`attach`; hooks it does not override are never called.
    """

    def attach(self, vehicle: SimulatedVehicle) -> None:
        self.vehicle = vehicle

    def on_tick_start(self, now_s: float, truth: VehicleState) -> None:
        pass

    def filter_readings(self, now_s: float, readings: SensorReadings) -> SensorReadings:
        return readings

    def filter_estimate(self, now_s: float, estimate: VehicleState) -> VehicleState:
        return estimate

    def before_publish(self, now_s: float, truth: VehicleState, estimate: VehicleState) -> None:
        pass

    def filter_command(self, now_s: float, command: InnerLoopCommand) -> InnerLoopCommand:
        return command

    def close(self) -> None:
        pass


@dataclass(slots=True)
class VehicleConfig:
    """Everything that defines a simulated vehicle run; defaults are PX4 SITL instance 0."""

    fdm: FdmConfig = field(default_factory=FdmConfig)
    clock: ClockConfig = field(default_factory=ClockConfig)
    sensors: SensorSuiteConfig = field(default_factory=SensorSuiteConfig)
    links: tuple[str, ...] = PX4_SITL_LINKS
    seed: int = 0
    signing_key: bytes | None = None
    duration_s: float | None = None
    truth_csv: Path | None = None
    tlog: Path | None = None
    params: dict[str, float] = field(default_factory=dict)
    plugins: tuple[VehiclePlugin, ...] = ()
    #: MAVLink dialect and autopilot behaviour: "px4" or "ardupilot" (ArduCopter 4.x)
    flavor: str = "px4"
    #: the controller runs in this process and answers within a poll of the link or not at all
    #: (``sitl run --in-process``: its end runs when the vehicle reads the in-memory link), so
    #: every lockstep wait is one poll, never a wall-clock wait
    synchronous_link: bool = False

    def __post_init__(self) -> None:
        if abs(self.fdm.physics_hz - self.clock.physics_hz) > 1e-9:
            raise ValueError(
                f"fdm.physics_hz ({self.fdm.physics_hz}) != clock.physics_hz "
                f"({self.clock.physics_hz}); set both from one value"
            )
        if self.duration_s is not None and self.duration_s <= 0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")
        if not self.links:
            raise ValueError("at least one MAVLink link is needed (e.g. udpout://127.0.0.1:14540)")


@dataclass(slots=True)
class RunResult:
    sim_time_s: float
    wall_time_s: float
    ticks: int
    crashed: bool
    crash_reason: str
    lockstep_timeouts: int
    stats: dict
    free_run_waits: int = 0
    """Disengaged lockstep ticks (``--speed 0``) that waited up to 1 ms for a silent controller
    (at most :data:`FREE_RUN_PATIENCE_WALL_S` worth after its last answer)."""

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")


class SimulatedVehicle:
    """A PX4-compatible MAVLink vehicle flying the JSBSim quadrotor.

    Construct, then :meth:`run` (blocking) until ``duration_s`` of simulation time has passed or
    :meth:`stop` is called (from a signal handler or another thread).
    """

    def __init__(self, config: VehicleConfig, progress: TextIO | None = None) -> None:
        self.config = config
        seeds = np.random.SeedSequence(config.seed).spawn(2)
        self.fdm = QuadrotorFdm(config.fdm)
        self.sensors = SensorSuite(config.sensors, seeds[0], config.fdm.origin_alt_msl_m)
        self.crash = CrashDetector()
        conventions = conventions_for(config.flavor)
        self.params = ParameterTable.px4_defaults()
        for spec in conventions.extra_params():
            self.params.add(spec)
        for spec in failsafe_specs(config.flavor):
            self.params.add(spec)
        for name, value in config.params.items():
            self.params.set(name, value)
        self._wire_sim_params()
        self.commander = Commander(self.params, conventions=conventions)
        #: what the estimator can deliver (the failure injections set it), the battery, and
        #: the failsafes that watch both (harness/autopilot/failsafes.py)
        self.estimator_status = EstimatorStatus()
        self.battery = BatteryModel(self.params, ardupilot=config.flavor == "ardupilot")
        self.failsafes = SystemFailsafes(self.commander, self.battery, self.estimator_status)
        self.clock = SimClock(config.clock)
        #: recordings are flushed once per second of simulation time
        self._ticks_per_s = max(1, round(config.clock.control_hz))
        self.truth = (
            TruthRecorder(config.truth_csv, flush_every=self._ticks_per_s)
            if config.truth_csv
            else None
        )
        self.tlog = TlogWriter(config.tlog) if config.tlog else None
        self.server = VehicleServer(
            list(config.links),
            self.params,
            self.commander,
            signing_key=config.signing_key,
            tap=self._tap if self.tlog else None,
            spin_wall_s=config.clock.lockstep_spin_wall_s,
            system_id=self.system_id,
        )
        self.server.telemetry.battery = self.battery
        self.server.telemetry.estimator_status = self.estimator_status
        self.server.heartbeat_listeners.append(self.failsafes.on_heartbeat)
        self._stop = threading.Event()
        self._progress = progress
        self._command: InnerLoopCommand = IDLE_COMMAND
        self.lockstep_timeouts = 0
        self.free_run_waits = 0
        self._last_answer_wall_s = time.monotonic()
        self._last_flags: tuple = (False, self.commander.mode.name, False, False, False)
        self._last_io: tuple = ()
        self.plugins = tuple(config.plugins)
        for plugin in self.plugins:
            plugin.attach(self)
        # Per-tick hooks, bound once, of the plugins that override them (a base-class no-op
        # costs a call per tick for nothing). Readings and estimate stay paired per plugin.
        self._tick_start_hooks = _hooks(self.plugins, "on_tick_start")
        self._filter_io_hooks = tuple(
            (p.filter_readings, p.filter_estimate)
            for p in self.plugins
            if _overrides(p, "filter_readings") or _overrides(p, "filter_estimate")
        )
        self._before_publish_hooks = _hooks(self.plugins, "before_publish")
        self._filter_command_hooks = _hooks(self.plugins, "filter_command")

    # -- wiring ---------------------------------------------------------------------------------

    @property
    def system_id(self) -> int:
        """The MAVLink system id at start: MAV_SYS_ID (PX4) / SYSID_THISMAV (ArduPilot)."""
        name = "SYSID_THISMAV" if self.config.flavor == "ardupilot" else "MAV_SYS_ID"
        return int(self.params[name])

    def _wire_sim_params(self) -> None:
        """SIM_* parameters change sensor models at run time (over MAVLink PARAM_SET too)."""
        explicit = set(self.config.params)
        for param, sensor_field in SIM_PARAM_TO_SENSOR.items():
            if param not in self.params:
                raise KeyError(f"SIM parameter {param} is not in the parameter table")
            # The sensor configuration (e.g. --noise-free) is the source of truth unless the
            # parameter was set explicitly; the table then shows what the sensors really do.
            if param in explicit:
                self.sensors.set(sensor_field, self.params.get(param))
            else:
                self.params.set(param, float(self.sensors.get(sensor_field)))

            def on_change(name: str, value: float, sensor_field: str = sensor_field) -> None:
                self.sensors.set(sensor_field, value)

            self.params.on_change(param, on_change)

    def _tap(self, packet: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(self.clock.now_s, packet)

    def stop(self) -> None:
        self._stop.set()

    # -- the loop -------------------------------------------------------------------------------

    def _tick_io(self, now_s: float, truth: VehicleState, crashed: bool) -> VehicleState:
        """Sensors, estimate, input, autopilot timers and telemetry of one tick.

        The autopilot (commander, telemetry) sees the *estimate*, like PX4 sees EKF2's output;
        only the crash detector and the truth log see ground truth.
        """
        for on_tick_start in self._tick_start_hooks:
            on_tick_start(now_s, truth)
        readings = self.sensors.sample(truth)
        estimate = self.sensors.estimate(truth)
        for filter_readings, filter_estimate in self._filter_io_hooks:
            readings = filter_readings(now_s, readings)
            estimate = filter_estimate(now_s, estimate)
        self.server.poll(now_s)
        self.commander.update(now_s, estimate, crashed)
        self.battery.update(now_s, self.commander.armed, truth.motor_cmd_norm)
        self.failsafes.update(now_s)
        for before_publish in self._before_publish_hooks:
            before_publish(now_s, truth, estimate)
        self.server.publish(now_s, estimate, readings, crashed)
        self._last_io = (estimate, readings)
        return estimate

    def run(self) -> RunResult:
        cfg = self.config
        clock = self.clock
        lockstep = cfg.clock.mode is ClockMode.LOCKSTEP
        wait_first = cfg.clock.lockstep_start is LockstepStart.WAIT
        timeout_s = cfg.clock.lockstep_timeout_wall_s
        steps = cfg.clock.steps_per_tick
        end_tick = (
            round(cfg.duration_s * cfg.clock.control_hz) if cfg.duration_s is not None else None
        )
        engaged = False
        wall_start = time.perf_counter()
        next_progress_s = 0.0
        state = self.fdm.state()
        pending_row: tuple | None = None
        try:
            while not self._stop.is_set():
                now_s = clock.now_s
                state = self.fdm.state()
                crashed = self.crash.update(state)
                estimate = self._tick_io(now_s, state, crashed)
                # Bookkeeping of the previous tick runs here, while the controller computes
                # its answer to the burst just sent: it costs no lockstep time.
                if pending_row is not None:
                    self._record(*pending_row)
                    pending_row = None
                if self.failsafes.marks:  # on this tick's row, as the plugins' marks
                    self._mark_failsafes()
                if self.tlog is not None and clock.tick % self._ticks_per_s == 0:
                    self.tlog.flush()
                if self._progress is not None and now_s >= next_progress_s:
                    self._report_progress(now_s, wall_start, state.agl_m)
                    next_progress_s += 1.0
                last_tick = end_tick is not None and clock.tick >= end_tick
                if lockstep and not last_tick:
                    engaged = self._lockstep_wait(now_s, engaged, wait_first, timeout_s)
                    if engaged:  # True exactly when this tick was answered
                        self._last_answer_wall_s = time.monotonic()
                command = self.commander.inner_loop_command(now_s, estimate)
                for filter_command in self._filter_command_hooks:
                    command = filter_command(now_s, command)
                if self.truth is not None:
                    pending_row = (state, command, crashed, self._flags(crashed))
                if last_tick:
                    break
                self.fdm.command(command)
                self.fdm.step(steps)
                clock.advance()
                if not (lockstep and engaged):
                    clock.pace()
        finally:
            if pending_row is not None:
                self._record(*pending_row)
            self.close()
        wall = time.perf_counter() - wall_start
        return RunResult(
            sim_time_s=clock.now_s,
            wall_time_s=wall,
            ticks=clock.tick,
            crashed=self.crash.crashed,
            crash_reason=self.crash.reason,
            lockstep_timeouts=self.lockstep_timeouts,
            stats=dict(self.server.stats),
            free_run_waits=self.free_run_waits,
        )

    def _lockstep_wait(
        self, now_s: float, engaged: bool, wait_first: bool, timeout_s: float
    ) -> bool:
        """Wait for the controller's answer to this tick; returns whether lockstep is engaged.

        Engaged: block until the answer, or ``timeout_s`` of wall time, then disengage.
        Free-running (no controller yet, or it stopped answering): wait at most one paced tick,
        re-engaging as soon as an answer comes. ``wait_first`` holds tick 0 until the very
        first setpoint instead (deterministic start), re-sending its burst every wall second.
        """
        if self.config.synchronous_link:
            answered = self._synchronous_wait(now_s, wait_first)
            if engaged and not answered:
                self.lockstep_timeouts += 1
            return answered
        if engaged:
            if self.server.wait_for_setpoint(now_s, timeout_s):
                return True
            self.lockstep_timeouts += 1
            self.clock.restart_pacing()
            return False
        if wait_first and self.server.setpoints_received() == 0:
            last_resend = time.monotonic()
            while not self._stop.is_set():
                if self.server.wait_for_setpoint(now_s, 0.05):
                    return True
                estimate, readings = self._last_io
                if self.server.clock_stream_pending():
                    # streams only on request (ArduPilot): the controller just asked for its
                    # clock message; publish this tick afresh so that it gets a sample to answer
                    self.server.publish(now_s, estimate, readings, self.crash.crashed)
                elif time.monotonic() - last_resend >= 1.0:
                    last_resend = time.monotonic()
                    self.server.publish(now_s, estimate, readings, self.crash.crashed, resend=True)
            return False
        speed = self.config.clock.speed
        if speed > 0:
            free_run_wait_s = self.config.clock.tick_s / speed
        elif time.monotonic() - self._last_answer_wall_s < FREE_RUN_PATIENCE_WALL_S:
            free_run_wait_s = 0.001
            self.free_run_waits += 1
        else:
            # As fast as possible and the controller has been silent for a while (it exited
            # after a crash, say): poll once per tick instead of waiting 1 ms, which cost a
            # crashed 680 s run ~20 s of idle wall time. Any answer still re-engages at once.
            free_run_wait_s = 0.0
        return self.server.wait_for_setpoint(now_s, free_run_wait_s)

    def _synchronous_wait(self, now_s: float, wait_first: bool) -> bool:
        """:attr:`VehicleConfig.synchronous_link`: one poll, in which the controller answers if
        it does at all. Before the first setpoint, an autopilot that streams only on request
        publishes the tick afresh once the controller asked for its clock message (as
        :meth:`_lockstep_wait` does); a tick-0 burst the controller does not answer is not
        re-sent (it has read it: nothing would change), the vehicle runs on."""
        server = self.server
        answered = server.wait_for_setpoint(now_s, 0.0)
        while (
            not answered
            and wait_first
            and server.setpoints_received() == 0
            and server.clock_stream_pending()
            and not self._stop.is_set()
        ):
            estimate, readings = self._last_io
            server.publish(now_s, estimate, readings, self.crash.crashed)
            answered = server.wait_for_setpoint(now_s, 0.0)
        return answered

    def _mark_failsafes(self) -> None:
        if self.truth is not None:
            for m in self.failsafes.marks:
                self.truth.mark_event(m)
        self.failsafes.marks.clear()

    def _flags(self, crashed: bool) -> tuple[bool, str, bool, bool, bool]:
        """Autopilot flags recorded with a tick: armed, mode, failsafe, offboard signal, crash."""
        c = self.commander
        return (c.armed, c.mode.name, c.failsafe, c.offboard_signal_at(self.clock.now_s), crashed)

    def _record(
        self, state: VehicleState, command: InnerLoopCommand, crashed: bool, flags: tuple
    ) -> None:
        assert self.truth is not None
        armed, mode, failsafe, offboard_signal, _ = flags
        was_armed, was_mode, was_failsafe, _, was_crashed = self._last_flags
        if armed != was_armed:
            self.truth.mark_event("armed" if armed else "disarmed")
        if mode != was_mode:
            self.truth.mark_event(f"mode:{mode}")
        if failsafe and not was_failsafe:
            self.truth.mark_event("failsafe")
        if crashed and not was_crashed:
            self.truth.mark_event(f"crash:{self.crash.reason}")
        self._last_flags = flags
        self.truth.record(
            state, command, armed=armed, mode=mode, offboard_signal=offboard_signal, crashed=crashed
        )

    def _report_progress(self, now_s: float, wall_start: float, agl_m: float) -> None:
        assert self._progress is not None
        wall = time.perf_counter() - wall_start
        rtf = now_s / wall if wall > 0 else 0.0
        self._progress.write(f"progress t_s={now_s:.3f} rtf={rtf:.1f} agl_m={agl_m:.2f}\n")
        self._progress.flush()

    def close(self) -> None:
        for plugin in self.plugins:
            plugin.close()
        # tell the clients the run is over (PX4: HEARTBEAT MAV_STATE_POWEROFF on shutdown), so
        # that a controller ends its session now rather than after its link-loss timeout
        self.commander.power_off()
        with contextlib.suppress(OSError):
            self.server.announce_power_off()
        self.server.close()
        if self.truth is not None:
            self.truth.close()
        if self.tlog is not None:
            self.tlog.close()


def _overrides(plugin, hook: str) -> bool:
    """Whether ``plugin`` has its own ``hook`` (plugins may also be duck-typed, not subclasses)."""
    return getattr(type(plugin), hook) is not getattr(VehiclePlugin, hook)


def _hooks(plugins: tuple, hook: str) -> tuple:
    return tuple(getattr(p, hook) for p in plugins if _overrides(p, hook))


def install_signal_handlers(vehicle: SimulatedVehicle) -> None:
    """Ctrl-C / SIGTERM stop the loop at the next tick, so the logs are closed cleanly."""

    def handler(signum, frame) -> None:
        vehicle.stop()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def main_loop(config: VehicleConfig, progress: bool = False) -> RunResult:
    vehicle = SimulatedVehicle(config, progress=sys.stdout if progress else None)
    install_signal_handlers(vehicle)
    return vehicle.run()
