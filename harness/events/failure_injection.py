"""MAV_CMD_INJECT_FAILURE (PX4 failure units and types) and its two other entrances: a
scenario's ``failure`` event and ArduPilot SITL's failure parameters (SIM_GPS_DISABLE,
SIM_BARO_DISABLE, SIM_MAG1_FAIL, SIM_RC_FAIL); one implementation for all three.

What each failure does (the catalogue of supported combinations is
``harness.scenario.sections.event_types.SUPPORTED_FAILURES``; any other answers
MAV_RESULT_UNSUPPORTED):

- gps, baro: off / stuck / wrong as the estimator lives them (:mod:`.nav_failures`: no fix,
  dead reckoning, EKF2's gates and resets, GLOBAL_POSITION_INT withheld, the position-loss
  failsafe); garbage (uniform noise), delayed (0.5 s), intermittent (half the samples lost) on
  the raw readings only. mag: off / stuck (:mod:`.nav_failures`).
- gyro, accel, distance_sensor: off (no samples), stuck, garbage, wrong (a bias), delayed,
  intermittent on the raw readings (SYS_STATUS health follows the samples).
- motor: off (instance 1-4 = FR, AL, FL, AR; 0 = all), the airframe loses its thrust.
- battery: off: the monitor reads an empty pack (emergency level: warnings, failsafes).
- rc_signal: off: MANUAL_CONTROL no longer arrives (the manual-control-loss failsafe).
- mavlink_signal: off (the link is cut both ways), intermittent (half the datagrams lost),
  delayed (0.5 s towards the vehicle).

Each run-time injection gets its own Generator. A mixin of
:class:`~harness.events.engine.EventEngine`, which holds the active injections.
"""

from __future__ import annotations

import numpy as np

from harness.events.injections import Injection, LinkFault, LinkOutage, SensorFault
from harness.events.nav_failures import NAV_FAILURES
from harness.scenario.sections.event_types import (
    FAILURE_TYPES,
    FAILURE_UNITS,
    SUPPORTED_FAILURES,
)

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

# MAV_CMD_INJECT_FAILURE (PX4 failure units and types)
UNIT_GYRO, UNIT_ACCEL, UNIT_MAG, UNIT_BARO, UNIT_GPS = 0, 1, 2, 3, 4
UNIT_DISTANCE_SENSOR = 7
UNIT_BATTERY, UNIT_MOTOR, UNIT_RC_SIGNAL, UNIT_MAVLINK_SIGNAL = 100, 101, 104, 105
TYPE_OK, TYPE_OFF, TYPE_STUCK, TYPE_GARBAGE, TYPE_WRONG = 0, 1, 2, 3, 4
TYPE_SLOW, TYPE_DELAYED, TYPE_INTERMITTENT = 5, 6, 7
FAILURE_TYPE_NAMES = FAILURE_TYPES
UNIT_NAMES = {number: name for name, number in FAILURE_UNITS.items()}
SENSOR_UNITS = {
    UNIT_GYRO: ("gyro", [f"imu.gyro_{a}" for a in "xyz"], 0.5, 0.3),
    UNIT_ACCEL: ("accel", [f"imu.accel_{a}" for a in "xyz"], 5.0, 3.0),
    UNIT_BARO: ("baro", ["baro.alt"], 10.0, 20.0),
    UNIT_GPS: ("gps", ["gps.north", "gps.east", "gps.alt"], 20.0, 50.0),
    UNIT_DISTANCE_SENSOR: ("distance_sensor", ["rangefinder.distance"], 3.0, 2.0),
}  # unit -> (name, channels, garbage noise std, wrong bias)
#: ArduPilot SITL's failure switches -> the unit they fail "off" while set to 1
SIM_FAILURE_PARAMS = {
    "SIM_GPS_DISABLE": UNIT_GPS,
    "SIM_BARO_DISABLE": UNIT_BARO,
    "SIM_MAG1_FAIL": UNIT_MAG,
    "SIM_RC_FAIL": UNIT_RC_SIGNAL,
}
MSG_MANUAL_CONTROL, MSG_RC_CHANNELS_OVERRIDE = 69, 70


class FailureInjection:
    """MAV_CMD_INJECT_FAILURE at run time (mixin of
    :class:`~harness.events.engine.EventEngine`, which holds the active injections)."""

    # -- MAV_CMD_INJECT_FAILURE ---------------------------------------------------------------
    def inject_failure(self, unit: int, failure_type: int, instance: int) -> int:
        """PX4 failure injection; returns a MAV_RESULT (UNSUPPORTED for what we do not model)."""
        name = UNIT_NAMES.get(unit)
        if name not in SUPPORTED_FAILURES or not 0 <= failure_type < len(FAILURE_TYPES):
            return MAV_RESULT_UNSUPPORTED
        tname = FAILURE_TYPES[failure_type]
        if tname != "ok" and tname not in SUPPORTED_FAILURES[name]:
            return MAV_RESULT_UNSUPPORTED
        if instance not in ((0, 1, 2, 3, 4) if unit == UNIT_MOTOR else (0, 1)):
            return MAV_RESULT_UNSUPPORTED
        now_s = self.vehicle.clock.now_s
        if unit == UNIT_MOTOR:
            motors = range(4) if instance == 0 else [instance - 1]
            for i in motors:
                self.event_motor_gain[i] = 1.0 if failure_type == TYPE_OK else 0.0
            self.apply_motors()
            self._marks.append(f"inject:motor{instance or ''}:{tname}")
            return MAV_RESULT_ACCEPTED
        if unit == UNIT_BATTERY:
            self.vehicle.battery.fail(failure_type != TYPE_OK)
            self._marks.append(f"inject:battery:{tname}")
            return MAV_RESULT_ACCEPTED
        self._clear_runtime(unit, now_s)
        self._marks.append(f"inject:{name}:{tname}")
        if failure_type == TYPE_OK:
            return MAV_RESULT_ACCEPTED
        self._start_runtime(unit, self._failure_injection(unit, failure_type), now_s)
        return MAV_RESULT_ACCEPTED

    def _failure_injection(self, unit: int, failure_type: int) -> Injection:
        """The injection that runs ``unit``'s failure (a supported, non-ok one)."""
        rng = self._next_runtime_rng()
        tname = FAILURE_TYPES[failure_type]
        nav = NAV_FAILURES.get(UNIT_NAMES[unit])
        if nav is not None and tname in ("off", "stuck", "wrong"):
            return nav(self, {}, rng, tname)
        if unit in SENSOR_UNITS:
            _, channels, garbage_std, wrong_bias = SENSOR_UNITS[unit]
            kind, params = {  # failure type -> (fault kind, its FAULTS class's parameters)
                TYPE_OFF: ("sensor_dropout", {"probability": 1.0}),
                TYPE_STUCK: ("sensor_stuck", {"value": None}),
                TYPE_GARBAGE: ("sensor_noise", {"std": garbage_std, "distribution": "uniform"}),
                TYPE_WRONG: ("sensor_bias", {"bias": wrong_bias}),
                TYPE_DELAYED: ("sensor_delay", {"delay_s": 0.5}),
                TYPE_INTERMITTENT: ("sensor_dropout", {"probability": 0.5}),
            }[failure_type]
            return SensorFault(self, params, rng, kind, channels)
        if unit == UNIT_RC_SIGNAL:
            return RcSignalLoss(self, {}, rng)
        cls, params = {  # the MAVLink signal
            TYPE_OFF: (LinkOutage, {"direction": "both"}),
            TYPE_INTERMITTENT: (LinkFault, {"direction": "both", "loss": 0.5}),
            TYPE_DELAYED: (LinkFault, {"direction": "to_vehicle", "latency_s": 0.5}),
        }[failure_type]
        return cls(self, params, rng)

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

    # -- ArduPilot SITL's failure parameters ----------------------------------------------------
    def _wire_failure_params(self) -> None:
        params = self.vehicle.params
        for name, unit in SIM_FAILURE_PARAMS.items():
            if name not in params:
                continue

            def on_change(_n: str, value: float, unit: int = unit) -> None:
                self.inject_failure(unit, TYPE_OFF if value else TYPE_OK, 0)

            params.on_change(name, on_change)
            if params[name]:
                self.inject_failure(unit, TYPE_OFF, 0)


class RcSignalLoss(Injection):
    """rc_signal off: the links drop every datagram that carries MANUAL_CONTROL or
    RC_CHANNELS_OVERRIDE, as if the receiver had lost its transmitter."""

    def start(self, now_s):
        for link in self.engine.links:
            link.drop_msg_ids = link.drop_msg_ids | {MSG_MANUAL_CONTROL, MSG_RC_CHANNELS_OVERRIDE}

    def end(self, now_s):
        for link in self.engine.links:
            link.drop_msg_ids = frozenset()


class FailureEvent(Injection):
    """A scenario's ``failure`` event: MAV_CMD_INJECT_FAILURE at its start, ``ok`` at its end
    (an instantaneous one lasts)."""

    def start(self, now_s):
        p = self.p
        self.engine.inject_failure(FAILURE_UNITS[p["unit"]], FAILURE_TYPES.index(p["failure"]),
                                   p["instance"])  # fmt: skip

    def end(self, now_s):
        self.engine.inject_failure(FAILURE_UNITS[self.p["unit"]], TYPE_OK, self.p["instance"])


class BatteryEvent(Injection):
    """A scenario's ``battery`` event: the pack's state of charge jumps to remaining_pct."""

    def start(self, now_s):
        self.engine.vehicle.battery.set_remaining(self.p["remaining_pct"] / 100.0)


#: the scenario event types this module executes
FAILURE_EVENTS: dict[str, type[Injection]] = {"failure": FailureEvent, "battery": BatteryEvent}
