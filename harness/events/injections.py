"""The perturbations the event engine runs: one :class:`Injection` subclass per executed event
type (pauses, pushes and impulses, wind, turbulence, gusts, payload, motor faults, thrust clamp,
setpoint offset, sensor faults, link faults and outages) and :func:`make_injection`, which picks
one for a scenario event.

Split off :mod:`harness.events.engine` (which re-exports every name): each injection reads
and changes only the engine's shared state, so what an event does reads apart from when.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from harness.autopilot.modes import FlightMode
from harness.dynamics.state import InnerLoopCommand, VehicleState
from harness.events.channels import CHANNELS, GROUPS
from harness.events.faults import FAULTS
from harness.scenario.schema import Event
from harness.sensors.readings import SensorReadings

if TYPE_CHECKING:  # pragma: no cover
    from harness.events.engine import EventEngine


FPS_PER_MPS = 1.0 / 0.3048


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
    uses_tick = False  # :meth:`tick` runs at the start of every tick while active
    one_tick = False  # an instantaneous event that must be undone at the next tick

    def __init__(self, engine: EventEngine, params: dict[str, Any], rng: np.random.Generator):
        self.engine = engine
        self.p = params
        self.rng = rng

    def start(self, now_s: float) -> None:
        pass

    def end(self, now_s: float) -> None:
        pass

    def tick(self, now_s: float) -> None:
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
