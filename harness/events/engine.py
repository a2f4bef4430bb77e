"""The event engine: a vehicle plugin that runs the scenario timeline on simulation time.

Per control tick (see :class:`harness.vehicle.VehiclePlugin`): events whose start time has come
start, those whose end has come end (``now_s >= t``, the first tick at or after the time), then
the active injections filter readings, the estimate and the command. ``truth.csv``'s ``event``
column gets ``LABEL:start`` / ``LABEL:end`` (an instantaneous event: ``LABEL``) on the row of the
tick where it took effect.

Randomness: every event gets its own Generator from ``SeedSequence(seed, spawn_key=(0x5E7, i))``
(i = the event's index), link wrappers and run-time injections their own, so adding an event does
not change the noise of another and the vehicle's sensor noise stays as it was.

The engine keeps the timeline, the shared physical state (forces, wind, payload, motor gains,
turbulence) and the plugin hooks; the injections live in :mod:`harness.events.injections`,
MAV_CMD_INJECT_FAILURE in :mod:`harness.events.failure_injection` (a mixin). Every name this
module had before the split is still importable from here.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from harness.autopilot.modes import FlightMode
from harness.clock import ClockMode
from harness.dynamics.state import InnerLoopCommand, VehicleState
from harness.events.channels import CHANNELS, GROUPS
from harness.events.failure_injection import (
    FAILURE_EVENTS,
    FAILURE_TYPE_NAMES,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_FAILED,
    MAV_RESULT_UNSUPPORTED,
    SENSOR_UNITS,
    TYPE_DELAYED,
    TYPE_GARBAGE,
    TYPE_INTERMITTENT,
    TYPE_OFF,
    TYPE_OK,
    TYPE_SLOW,
    TYPE_STUCK,
    TYPE_WRONG,
    UNIT_ACCEL,
    UNIT_BARO,
    UNIT_BATTERY,
    UNIT_DISTANCE_SENSOR,
    UNIT_GPS,
    UNIT_GYRO,
    UNIT_MAG,
    UNIT_MAVLINK_SIGNAL,
    UNIT_MOTOR,
    UNIT_RC_SIGNAL,
    FailureInjection,
)
from harness.events.faults import FAULTS
from harness.events.injections import (
    FPS_PER_MPS,
    TURBULENCE_TYPES,
    ControllerPause,
    Gust,
    Impulse,
    Injection,
    LinkFault,
    LinkOutage,
    MotorFault,
    Payload,
    Push,
    SensorFault,
    SetpointOffset,
    ThrustClamp,
    Turbulence,
    Wind,
    _seed_seq,
    direction_vector,
    make_injection,
)
from harness.events.link import FaultyLink
from harness.events.mission import make_mission_injection
from harness.scenario.schema import Event
from harness.sensors.readings import SensorReadings

if TYPE_CHECKING:  # pragma: no cover
    from harness.vehicle import SimulatedVehicle

#: re-exported: every name this module had before the split
__all__ = [
    "CHANNELS",
    "FAILURE_TYPE_NAMES",
    "FAULTS",
    "FPS_PER_MPS",
    "GROUPS",
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_FAILED",
    "MAV_RESULT_UNSUPPORTED",
    "SENSOR_UNITS",
    "TURBULENCE_TYPES",
    "TYPE_DELAYED",
    "TYPE_GARBAGE",
    "TYPE_INTERMITTENT",
    "TYPE_OFF",
    "TYPE_OK",
    "TYPE_SLOW",
    "TYPE_STUCK",
    "TYPE_WRONG",
    "UNIT_ACCEL",
    "UNIT_BARO",
    "UNIT_BATTERY",
    "UNIT_DISTANCE_SENSOR",
    "UNIT_GPS",
    "UNIT_GYRO",
    "UNIT_MAG",
    "UNIT_MAVLINK_SIGNAL",
    "UNIT_MOTOR",
    "UNIT_RC_SIGNAL",
    "ClockMode",
    "ControllerPause",
    "Event",
    "FailureInjection",
    "FaultyLink",
    "FlightMode",
    "Gust",
    "Impulse",
    "Injection",
    "InnerLoopCommand",
    "LinkFault",
    "LinkOutage",
    "MotorFault",
    "Payload",
    "Push",
    "SensorFault",
    "SensorReadings",
    "SetpointOffset",
    "ThrustClamp",
    "Turbulence",
    "VehicleState",
    "Wind",
    "_seed_seq",
    "direction_vector",
    "make_injection",
]

SPAWN_KEY = 0x5E7


class EventEngine(FailureInjection):
    """Vehicle plugin (duck-typed :class:`harness.vehicle.VehiclePlugin`) running a timeline."""

    def __init__(self, events: Iterable[Event] = (), seed: int = 0) -> None:
        self.events = [e for e in events if e.handled_by == "vehicle"]
        self.seed = int(seed)
        self.vehicle: SimulatedVehicle | None = None
        self.last_command: InnerLoopCommand | None = None
        self.forces: dict[int, np.ndarray] = {}
        self.event_wind = np.zeros(3)
        self.event_payload_kg = 0.0
        self.event_motor_gain = [1.0] * 4
        self.links: list[FaultyLink] = []
        self.active: list[Injection] = []
        self._timeline: list[tuple[float, int, str, Event, Injection]] = []
        self._marks: list[str] = []
        self._runtime: dict[tuple[int, int], list[Injection]] = {}
        self._runtime_count = 0
        self.tick_s = 1.0 / 36.0
        self._latency: list[tuple[float, float]] | None = None
        self._t_burst = 0.0
        #: this tick's readings after every injection (what the failure models fuse)
        self.readings_out: SensorReadings | None = None

    def _rng(self, *key: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(SPAWN_KEY, *key)))

    # -- plugin hooks -------------------------------------------------------------------------
    def attach(self, vehicle: SimulatedVehicle) -> None:
        self.vehicle = vehicle
        self.tick_s = vehicle.config.clock.tick_s
        server = vehicle.server
        self.links = [
            FaultyLink(link, lambda: vehicle.clock.now_s, self._rng(1_000_000 + i),
                       server.mark_answered)
            for i, link in enumerate(server.links)
        ]  # fmt: skip
        server.links = list(self.links)
        for e in self.events:
            rng = self._rng(e.index)
            inj = make_mission_injection(self, e.type, e.params, rng)
            failure = FAILURE_EVENTS.get(e.type)  # failure, battery
            inj = inj or (failure(self, e.params, rng) if failure else make_injection(self, e, rng))
            self._timeline.append((e.t_s, 0, "start", e, inj))
            if e.end_s > e.t_s:
                self._timeline.append((e.end_s, 1, "end", e, inj))
        # ends before starts at the same time (back-to-back events), then by index
        self._timeline.sort(key=lambda x: (x[0], -x[1], x[3].index))
        vehicle.commander.failure_injection_handler = self.inject_failure
        self._wire_sim_params()
        self._wire_failure_params()
        lockstep = vehicle.config.clock.mode is ClockMode.LOCKSTEP
        self._latency = [] if lockstep and vehicle.config.truth_csv is not None else None

    def on_tick_start(self, now_s: float, truth: VehicleState) -> None:
        if self.active:
            for inj in [i for i in self.active if i.one_tick]:
                inj.end(now_s)
                self.active.remove(inj)
        tl = self._timeline
        while tl and tl[0][0] <= now_s + 1e-9:
            _, _, phase, event, inj = tl.pop(0)
            if phase == "start":
                inj.start(now_s)
                self.active.append(inj)
                instant = event.end_s <= event.t_s
                self._marks.append(event.label if instant else f"{event.label}:start")
                if instant and not inj.one_tick:
                    self.active.remove(inj)  # a lasting change (wind, payload, ...): done
            else:
                inj.end(now_s)
                if inj in self.active:
                    self.active.remove(inj)
                self._marks.append(f"{event.label}:end")
        for inj in self.active:
            if inj.uses_tick:  # streamed setpoints of the scripted flight
                inj.tick(now_s)

    def filter_readings(self, now_s: float, readings: SensorReadings) -> SensorReadings:
        if not self.active:
            return readings
        for inj in self.active:
            if inj.uses_readings:
                readings = inj.readings(now_s, readings)
        self.readings_out = readings
        return readings

    def filter_estimate(self, now_s: float, estimate: VehicleState) -> VehicleState:
        if not self.active:
            return estimate
        for inj in self.active:
            if inj.uses_estimate:
                estimate = inj.estimate(now_s, estimate)
        return estimate

    def before_publish(self, now_s: float, truth: VehicleState, estimate: VehicleState) -> None:
        if self._latency is not None:  # the burst's wall time, only when step latency is logged
            self._t_burst = time.perf_counter()

    def filter_command(self, now_s: float, command: InnerLoopCommand) -> InnerLoopCommand:
        for inj in self.active:
            if inj.uses_command:
                command = inj.command(now_s, command)
        self.last_command = command
        if self._latency is not None:
            self._latency.append((now_s, (time.perf_counter() - self._t_burst) * 1e3))
        if self._marks:
            truth = self.vehicle.truth if self.vehicle is not None else None
            if truth is not None:
                for m in self._marks:
                    truth.mark_event(m)
            self._marks.clear()
        return command

    def close(self) -> None:
        """Write ``step_latency.csv`` beside truth.csv (lockstep runs): wall ms from each burst
        to the command of that tick, i.e. the controller's answer time plus the round trip."""
        rows, self._latency = self._latency, None
        truth_csv = self.vehicle.config.truth_csv if self.vehicle is not None else None
        if not rows or truth_csv is None:
            return
        lines = ["time_s,step_latency_ms\n"]
        lines += [f"{t!r},{ms:.4f}\n" for t, ms in rows[1:]]  # tick 0 waited for the start
        with contextlib.suppress(OSError):
            truth_csv.with_name("step_latency.csv").write_text("".join(lines))

    # -- shared physical state ----------------------------------------------------------------
    def apply_forces(self) -> None:
        total = np.zeros(3)
        for f in self.forces.values():
            total = total + f
        self.vehicle.fdm.set_external_force_ned(total)

    def _param(self, name: str, default: float = 0.0) -> float:
        params = self.vehicle.params
        return params.get(name) if name in params else default

    def apply_wind(self) -> None:
        base = np.array([self._param(f"SIM_WIND_{a}") for a in "NED"])
        self.vehicle.fdm.set_wind_ned(base + self.event_wind)

    def apply_payload(self) -> None:
        self.vehicle.fdm.set_mass_kg(self._param("SIM_PAYLOAD_KG") + self.event_payload_kg)

    def apply_motors(self) -> None:
        mask = int(self._param("SIM_ENGINE_FAIL"))
        mul = self._param("SIM_ENGINE_MUL", 1.0)
        for i in range(4):
            gain = self.event_motor_gain[i] * (mul if mask & (1 << i) else 1.0)
            self.vehicle.fdm.set_motor_gain(i, gain)

    def set_turbulence(self, turb_type: int, wind_20ft_mps: float, severity: int, gain: float):
        fdm = self.vehicle.fdm
        if turb_type:
            fdm.set_property("atmosphere/randomseed", float(self.seed % 2**31))
        fdm.set_property("atmosphere/turb-type", float(turb_type))
        fdm.set_property(
            "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps", wind_20ft_mps * FPS_PER_MPS
        )
        fdm.set_property("atmosphere/turbulence/milspec/severity", float(severity))
        fdm.set_property("atmosphere/turb-gain", float(gain))

    def apply_sim_turbulence(self) -> None:
        w = self._param("SIM_WIND_TURB")
        if w > 0:
            self.set_turbulence(3, w, 3, 1.0)

    def _wire_sim_params(self) -> None:
        params = self.vehicle.params
        hooks = {
            "SIM_WIND_N": self.apply_wind, "SIM_WIND_E": self.apply_wind,
            "SIM_WIND_D": self.apply_wind, "SIM_PAYLOAD_KG": self.apply_payload,
            "SIM_ENGINE_FAIL": self.apply_motors, "SIM_ENGINE_MUL": self.apply_motors,
        }  # fmt: skip
        for name, fn in hooks.items():
            if name in params:
                params.on_change(name, lambda _n, _v, fn=fn: fn())
        if "SIM_WIND_TURB" in params:

            def on_turb(_n: str, value: float) -> None:
                if value > 0:
                    self.set_turbulence(3, value, 3, 1.0)
                else:
                    self.set_turbulence(0, 0.0, 0, 1.0)

            params.on_change("SIM_WIND_TURB", on_turb)
        self.apply_wind()
        self.apply_payload()
        self.apply_motors()
        self.apply_sim_turbulence()
