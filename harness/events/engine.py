"""The event engine: a vehicle plugin that runs the scenario timeline on simulation time.

Per control tick (see :class:`harness.vehicle.VehiclePlugin`): events whose start time has come
start, those whose end has come end (``now_s >= t``, the first tick at or after the time), then
the active injections filter readings, the estimate and the command. ``truth.csv``'s ``event``
column gets ``LABEL:start`` / ``LABEL:end`` (an instantaneous event: ``LABEL``) on the row of the
tick where it took effect.

Randomness: every event gets its own Generator from ``SeedSequence(seed, spawn_key=(0x5E7, i))``
(i = the event's index), link wrappers and run-time injections their own, so adding an event does
not change the noise of another and the vehicle's sensor noise stays as it was.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from harness.autopilot.modes import FlightMode
from harness.clock import ClockMode
from harness.dynamics.state import InnerLoopCommand, VehicleState
from harness.events.channels import CHANNELS, GROUPS
from harness.events.faults import FAULTS
from harness.events.link import FaultyLink
from harness.scenario.schema import Event
from harness.sensors.readings import SensorReadings

if TYPE_CHECKING:  # pragma: no cover
    from harness.vehicle import SimulatedVehicle

SPAWN_KEY = 0x5E7
FPS_PER_MPS = 1.0 / 0.3048

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

# MAV_CMD_INJECT_FAILURE (PX4 failure units and types)
UNIT_GYRO, UNIT_ACCEL, UNIT_MAG, UNIT_BARO, UNIT_GPS = 0, 1, 2, 3, 4
UNIT_DISTANCE_SENSOR = 7
UNIT_MOTOR, UNIT_MAVLINK_SIGNAL = 101, 105
TYPE_OK, TYPE_OFF, TYPE_STUCK, TYPE_GARBAGE, TYPE_WRONG = 0, 1, 2, 3, 4
TYPE_SLOW, TYPE_DELAYED, TYPE_INTERMITTENT = 5, 6, 7
FAILURE_TYPE_NAMES = ("ok", "off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent")
SENSOR_UNITS = {
    UNIT_GYRO: ("gyro", [f"imu.gyro_{a}" for a in "xyz"], 0.5, 0.3),
    UNIT_ACCEL: ("accel", [f"imu.accel_{a}" for a in "xyz"], 5.0, 3.0),
    UNIT_BARO: ("baro", ["baro.alt"], 10.0, 20.0),
    UNIT_GPS: ("gps", ["gps.north", "gps.east", "gps.alt"], 20.0, 50.0),
    UNIT_DISTANCE_SENSOR: ("distance_sensor", ["rangefinder.distance"], 3.0, 2.0),
}  # unit -> (name, channels, garbage noise std, wrong bias)


def direction_vector(direction: str, azimuth_deg: float | None) -> np.ndarray:
    """Unit vector (NED) of a direction name, or horizontal at ``azimuth_deg`` from north."""
    if azimuth_deg is not None:
        a = math.radians(azimuth_deg)
        return np.array([math.cos(a), math.sin(a), 0.0])
    return np.array(
        {
            "north": (1.0, 0.0, 0.0),
            "south": (-1.0, 0.0, 0.0),
            "east": (0.0, 1.0, 0.0),
            "west": (0.0, -1.0, 0.0),
            "up": (0.0, 0.0, -1.0),
            "down": (0.0, 0.0, 1.0),
        }[direction]
    )


# ---------------------------------------------------------------------------------------------
# Injections


class Injection:
    """One active perturbation; hooks run only while it is active."""

    uses_readings = False
    uses_estimate = False
    uses_command = False
    one_tick = False  # an instantaneous event that must be undone at the next tick

    def __init__(self, engine: EventEngine, params: dict[str, Any], rng: np.random.Generator):
        self.engine = engine
        self.p = params
        self.rng = rng

    def start(self, now_s: float) -> None:
        pass

    def end(self, now_s: float) -> None:
        pass

    def readings(self, now_s: float, r: SensorReadings) -> SensorReadings:
        return r

    def estimate(self, now_s: float, est: VehicleState) -> VehicleState:
        return est

    def command(self, now_s: float, cmd: InnerLoopCommand) -> InnerLoopCommand:
        return cmd


class ControllerPause(Injection):
    """Holds the command of the tick before the pause while in OFFBOARD (setpoints ignored)."""

    uses_command = True

    def start(self, now_s):
        self.held = self.engine.last_command

    def command(self, now_s, cmd):
        c = self.engine.vehicle.commander
        if self.held is None or not c.armed or c.mode != FlightMode.OFFBOARD:
            return cmd
        return self.held


class Push(Injection):
    def force(self) -> np.ndarray:
        return self.p["force_n"] * direction_vector(self.p["direction"], self.p["azimuth_deg"])

    def start(self, now_s):
        self.engine.forces[id(self)] = self.force()
        self.engine.apply_forces()

    def end(self, now_s):
        self.engine.forces.pop(id(self), None)
        self.engine.apply_forces()


class Impulse(Push):
    one_tick = True

    def force(self) -> np.ndarray:
        f = self.p["impulse_ns"] / self.engine.tick_s
        return f * direction_vector(self.p["direction"], self.p["azimuth_deg"])


class Wind(Injection):
    def start(self, now_s):
        to = math.radians(self.p["from_deg"] + 180.0)
        s = self.p["speed_mps"]
        self.prev = self.engine.event_wind
        self.engine.event_wind = np.array([s * math.cos(to), s * math.sin(to), self.p["down_mps"]])
        self.engine.apply_wind()

    def end(self, now_s):  # back to what blew before (e.g. an earlier, lasting wind event)
        self.engine.event_wind = self.prev
        self.engine.apply_wind()


TURBULENCE_TYPES = {"culp": 2, "milspec": 3, "tustin": 4}  # JSBSim atmosphere/turb-type


class Turbulence(Injection):
    def start(self, now_s):
        self.engine.set_turbulence(
            TURBULENCE_TYPES[self.p["model"]],
            self.p["wind_20ft_mps"],
            self.p["severity"],
            self.p["gain"],
        )

    def end(self, now_s):
        self.engine.set_turbulence(0, 0.0, 0, 1.0)
        self.engine.apply_sim_turbulence()


class Gust(Injection):
    def __init__(self, engine, params, rng, duration_s: float = 0.0):
        super().__init__(engine, params, rng)
        self.duration_s = duration_s

    def start(self, now_s):
        p = self.p
        d = direction_vector(p["direction"], p["azimuth_deg"])
        steady = max(0.0, self.duration_s - p["rise_s"] - p["decay_s"])
        fdm = self.engine.vehicle.fdm
        for name, value in (
            ("startup-duration-sec", p["rise_s"]),
            ("steady-duration-sec", steady),
            ("end-duration-sec", p["decay_s"]),
            ("magnitude-ft_sec", p["magnitude_mps"] * FPS_PER_MPS),
            ("frame", 3.0),  # local NED
            ("X-velocity-ft_sec", d[0]),
            ("Y-velocity-ft_sec", d[1]),
            ("Z-velocity-ft_sec", d[2]),
            ("start", 1.0),
        ):
            fdm.set_property(f"atmosphere/cosine-gust/{name}", value)


class Payload(Injection):
    def start(self, now_s):
        self.prev = self.engine.event_payload_kg
        self.engine.event_payload_kg = self.p["mass_kg"]
        self.engine.apply_payload()

    def end(self, now_s):
        self.engine.event_payload_kg = self.prev
        self.engine.apply_payload()


class MotorFault(Injection):
    def start(self, now_s):
        i = self.p["motor"] - 1
        self.prev = self.engine.event_motor_gain[i]
        self.engine.event_motor_gain[i] = self.p["thrust_scale"]
        self.engine.apply_motors()

    def end(self, now_s):
        self.engine.event_motor_gain[self.p["motor"] - 1] = self.prev
        self.engine.apply_motors()


class ThrustClamp(Injection):
    uses_command = True

    def command(self, now_s, cmd):
        t = min(cmd.thrust_norm, self.p["max_norm"])
        if self.engine.vehicle.commander.armed:  # a disarmed vehicle's props stay idle
            t = max(t, self.p["min_norm"])
        return cmd if t == cmd.thrust_norm else dataclasses.replace(cmd, thrust_norm=t)


class SetpointOffset(Injection):
    """Report the position shifted by minus the offset: the controller moves by plus it."""

    uses_readings = True
    uses_estimate = True

    def _shifts(self) -> list[tuple[str, float]]:
        p = self.p
        out = [("estimate.alt", -p["alt_m"]), ("baro.alt", -p["alt_m"]),
               ("rangefinder.distance", -p["alt_m"]), ("gps.alt", -p["alt_m"]),
               ("estimate.north", -p["north_m"]), ("gps.north", -p["north_m"]),
               ("estimate.east", -p["east_m"]), ("gps.east", -p["east_m"])]  # fmt: skip
        return [(n, d) for n, d in out if d]

    def readings(self, now_s, r):
        for name, d in self._shifts():
            ch = CHANNELS[name]
            if ch.source == "estimate":
                continue
            reading = getattr(r, ch.source)
            if reading is not None:
                r = dataclasses.replace(r, **{ch.source: ch.set(reading, ch.get(reading) + d)})
        return r

    def estimate(self, now_s, est):
        for name, d in self._shifts():
            ch = CHANNELS[name]
            if ch.source == "estimate":
                est = ch.set(est, ch.get(est) + d)
        return est


class SensorFault(Injection):
    """One fault kind on one channel (or every member of a group), own instance per member."""

    uses_readings = True
    uses_estimate = True

    def __init__(self, engine, params, rng, kind: str, channels: Sequence[str] | None = None):
        super().__init__(engine, params, rng)
        self.kind = kind
        if channels is None:
            name = params["channel"]
            channels = [GROUPS[name][0], *GROUPS[name][1]] if name in GROUPS else [name]
        self.channels = [CHANNELS[c] for c in channels]
        self.fault_cls = FAULTS[kind]
        self.faults: dict[str, Any] = {}
        self.held: dict[str, float] = {}

    def start(self, now_s):
        rngs = [np.random.default_rng(s) for s in _seed_seq(self.rng).spawn(len(self.channels))]
        self.faults = {
            ch.name: self.fault_cls(self.p, r, now_s)
            for ch, r in zip(self.channels, rngs, strict=True)
        }

    def readings(self, now_s, r):
        for ch in self.channels:
            if ch.source == "estimate":
                continue
            reading = getattr(r, ch.source)
            if reading is None:
                continue
            out = self.faults[ch.name].apply(now_s, ch.get(reading))
            r = dataclasses.replace(r, **{ch.source: None if out is None else ch.set(reading, out)})
        return r

    def estimate(self, now_s, est):
        for ch in self.channels:
            if ch.source != "estimate":
                continue
            out = self.faults[ch.name].apply(now_s, ch.get(est))
            if out is None:  # an estimate cannot be absent: it holds its last value
                out = self.held.get(ch.name, ch.get(est))
            self.held[ch.name] = out
            est = ch.set(est, out)
        return est


def _seed_seq(rng: np.random.Generator) -> np.random.SeedSequence:
    return np.random.SeedSequence(int(rng.integers(0, 2**63)))


class LinkFault(Injection):
    def _targets(self):
        d = self.p["direction"]
        for link in self.engine.links:
            if d in ("both", "to_vehicle"):
                yield link.to_vehicle
            if d in ("both", "to_controller"):
                yield link.to_controller

    def start(self, now_s):
        for st in self._targets():
            st.latency_s, st.jitter_s, st.loss = (
                self.p.get("latency_s", 0.0),
                self.p.get("jitter_s", 0.0),
                self.p.get("loss", 0.0),
            )

    def end(self, now_s):
        for st in self._targets():
            st.latency_s = st.jitter_s = st.loss = 0.0


class LinkOutage(LinkFault):
    def start(self, now_s):
        for st in self._targets():
            st.outage += 1

    def end(self, now_s):
        for st in self._targets():
            st.outage = max(0, st.outage - 1)


def make_injection(engine: EventEngine, event: Event, rng: np.random.Generator) -> Injection:
    t, p = event.type, event.params
    if t in FAULTS:
        return SensorFault(engine, p, rng, t)
    if t == "gust":
        return Gust(engine, p, rng, event.end_s - event.t_s)
    cls = {
        "controller_pause": ControllerPause,
        "push": Push,
        "impulse": Impulse,
        "wind": Wind,
        "turbulence": Turbulence,
        "payload": Payload,
        "motor_fault": MotorFault,
        "thrust_clamp": ThrustClamp,
        "setpoint_offset": SetpointOffset,
        "link_fault": LinkFault,
        "link_outage": LinkOutage,
    }.get(t)
    if cls is None:
        raise ValueError(f"event type {t!r} is not executed by the vehicle")
    return cls(engine, p, rng)


# ---------------------------------------------------------------------------------------------
# The engine


class EventEngine:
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
            inj = make_injection(self, e, self._rng(e.index))
            self._timeline.append((e.t_s, 0, "start", e, inj))
            if e.end_s > e.t_s:
                self._timeline.append((e.end_s, 1, "end", e, inj))
        # ends before starts at the same time (back-to-back events), then by index
        self._timeline.sort(key=lambda x: (x[0], -x[1], x[3].index))
        vehicle.commander.failure_injection_handler = self.inject_failure
        self._wire_sim_params()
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

    def filter_readings(self, now_s: float, readings: SensorReadings) -> SensorReadings:
        if not self.active:
            return readings
        for inj in self.active:
            if inj.uses_readings:
                readings = inj.readings(now_s, readings)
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

    # -- MAV_CMD_INJECT_FAILURE ---------------------------------------------------------------
    def inject_failure(self, unit: int, failure_type: int, instance: int) -> int:
        """PX4 failure injection; returns a MAV_RESULT (UNSUPPORTED for what we do not model)."""
        if not 0 <= failure_type < len(FAILURE_TYPE_NAMES):
            return MAV_RESULT_UNSUPPORTED
        tname = FAILURE_TYPE_NAMES[failure_type]
        now_s = self.vehicle.clock.now_s
        if unit in SENSOR_UNITS:
            name, channels, garbage_std, wrong_bias = SENSOR_UNITS[unit]
            if instance not in (0, 1):
                return MAV_RESULT_UNSUPPORTED
            specs = {  # failure type -> (fault kind, its FAULTS class's parameters)
                TYPE_OFF: ("sensor_dropout", {"probability": 1.0}),
                TYPE_STUCK: ("sensor_stuck", {"value": None}),
                TYPE_GARBAGE: ("sensor_noise", {"std": garbage_std, "distribution": "uniform"}),
                TYPE_WRONG: ("sensor_bias", {"bias": wrong_bias}),
                TYPE_DELAYED: ("sensor_delay", {"delay_s": 0.5}),
                TYPE_INTERMITTENT: ("sensor_dropout", {"probability": 0.5}),
            }
            if failure_type == TYPE_OK:
                self._clear_runtime(unit, now_s)
                self._marks.append(f"inject:{name}:ok")
                return MAV_RESULT_ACCEPTED
            if failure_type not in specs:
                return MAV_RESULT_UNSUPPORTED
            kind, params = specs[failure_type]
            self._clear_runtime(unit, now_s)
            inj = SensorFault(self, params, self._next_runtime_rng(), kind, channels)
            self._start_runtime(unit, inj, now_s)
            self._marks.append(f"inject:{name}:{tname}")
            return MAV_RESULT_ACCEPTED
        if unit == UNIT_MOTOR:
            if failure_type not in (TYPE_OK, TYPE_OFF) or not 0 <= instance <= 4:
                return MAV_RESULT_UNSUPPORTED
            motors = range(4) if instance == 0 else [instance - 1]
            for i in motors:
                self.event_motor_gain[i] = 1.0 if failure_type == TYPE_OK else 0.0
            self.apply_motors()
            self._marks.append(f"inject:motor{instance or ''}:{tname}")
            return MAV_RESULT_ACCEPTED
        if unit == UNIT_MAVLINK_SIGNAL:
            specs = {
                TYPE_OFF: (LinkOutage, {"direction": "both"}),
                TYPE_INTERMITTENT: (LinkFault, {"direction": "both", "loss": 0.5}),
                TYPE_DELAYED: (LinkFault, {"direction": "to_vehicle", "latency_s": 0.5}),
            }
            if failure_type == TYPE_OK:
                self._clear_runtime(unit, now_s)
                self._marks.append("inject:mavlink_signal:ok")
                return MAV_RESULT_ACCEPTED
            if failure_type not in specs:
                return MAV_RESULT_UNSUPPORTED
            cls, params = specs[failure_type]
            self._clear_runtime(unit, now_s)
            self._start_runtime(unit, cls(self, params, self._next_runtime_rng()), now_s)
            self._marks.append(f"inject:mavlink_signal:{tname}")
            return MAV_RESULT_ACCEPTED
        return MAV_RESULT_UNSUPPORTED

    def _next_runtime_rng(self) -> np.random.Generator:
        self._runtime_count += 1
        return self._rng(2_000_000 + self._runtime_count)

    def _start_runtime(self, unit: int, inj: Injection, now_s: float) -> None:
        inj.start(now_s)
        self.active.append(inj)
        self._runtime.setdefault((unit, 0), []).append(inj)

    def _clear_runtime(self, unit: int, now_s: float) -> None:
        for inj in self._runtime.pop((unit, 0), []):
            inj.end(now_s)
            if inj in self.active:
                self.active.remove(inj)
