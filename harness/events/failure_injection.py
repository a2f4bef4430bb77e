"""MAV_CMD_INJECT_FAILURE (PX4 failure units and types): sensor, motor and MAVLink-signal
failures started and cleared at run time as injections with their own Generators.

A mixin of :class:`~harness.events.engine.EventEngine`; split off so that the PX4 failure
numbers and what each one injects read in one place.
"""

from __future__ import annotations

import numpy as np

from harness.events.injections import Injection, LinkFault, LinkOutage, SensorFault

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


class FailureInjection:
    """MAV_CMD_INJECT_FAILURE at run time (mixin of
    :class:`~harness.events.engine.EventEngine`, which holds the active injections)."""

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
