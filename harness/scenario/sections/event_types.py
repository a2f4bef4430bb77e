"""The registry of timeline event types (``[[events]]`` ``type = ...``) and their parameters.

Kept apart from the ``[[events]]`` parser (:mod:`.events`): it is the catalogue that
``docs/scenarios.md`` and ``harness/events`` follow, not validation code.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

# --------------------------------------------------------------------------------------------
# Event types (the timeline). Issue 5 adds the perturbations here.


@dataclass(frozen=True)
class EventParam:
    kind: str  # "str" | "float" | "int" | "bool" | "choice"
    required: bool = False
    default: Any = None
    choices: tuple[str, ...] = ()
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class EventType:
    """One kind of timeline event.

    ``span`` is ``"instant"`` (no ``duration_s``/``until_s`` allowed), ``"interval"`` (one of them
    required) or ``"either"``. ``handled_by`` says who executes it: ``"runner"`` (``sitl run``
    itself, e.g. signals to the controller process), ``"vehicle"`` (``sitl vehicle --scenario``)
    or ``"none"`` (a marker for plots and windows).
    """

    name: str
    description: str
    handled_by: str
    span: str = "either"
    params: Mapping[str, EventParam] = field(default_factory=dict)


def _f(default: float | None = None, *, required: bool = False, min=None, max=None) -> EventParam:
    return EventParam("float", required=required, default=default, min=min, max=max)


#: measurement channels of the sensor_* events (implemented in harness/events/channels.py)
CHANNEL_NAMES = (
    "alt", "north", "east",
    "estimate.alt", "estimate.north", "estimate.east", "estimate.vn", "estimate.ve",
    "estimate.vd", "estimate.roll", "estimate.pitch", "estimate.yaw",
    "baro.alt", "rangefinder.distance",
    "gps.north", "gps.east", "gps.alt", "gps.vn", "gps.ve", "gps.vd",
    "imu.accel_x", "imu.accel_y", "imu.accel_z", "imu.gyro_x", "imu.gyro_y", "imu.gyro_z",
)  # fmt: skip


#: MAV_CMD_INJECT_FAILURE's failure units (PX4 FAILURE_UNIT) and types (FAILURE_TYPE): the
#: names of the ``failure`` event; harness/events/failure_injection.py executes them
FAILURE_UNITS: dict[str, int] = {
    "gyro": 0, "accel": 1, "mag": 2, "baro": 3, "gps": 4, "optical_flow": 5, "vio": 6,
    "distance_sensor": 7, "airspeed": 8, "battery": 100, "motor": 101, "servo": 102,
    "avoidance": 103, "rc_signal": 104, "mavlink_signal": 105,
}  # fmt: skip
FAILURE_TYPES = ("ok", "off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent")
_SENSOR_FAILURES = ("off", "stuck", "garbage", "wrong", "delayed", "intermittent")
#: the failure types each unit has here ("ok", the end of a failure, goes with every one);
#: any other combination is refused (MAVLink: MAV_RESULT_UNSUPPORTED)
SUPPORTED_FAILURES: dict[str, tuple[str, ...]] = {
    "gyro": _SENSOR_FAILURES, "accel": _SENSOR_FAILURES, "mag": ("off", "stuck"),
    "baro": _SENSOR_FAILURES, "gps": _SENSOR_FAILURES, "distance_sensor": _SENSOR_FAILURES,
    "battery": ("off",), "motor": ("off",), "rc_signal": ("off",),
    "mavlink_signal": ("off", "delayed", "intermittent"),
}  # fmt: skip


def _vehicle_event_types() -> list[EventType]:
    """The perturbations executed by the vehicle (``harness/events``), see docs/scenarios.md."""
    channel = EventParam("choice", default="alt", choices=CHANNEL_NAMES)
    # where a force or gust points: a named direction, or azimuth_deg (horizontal) overriding it
    heading = {
        "direction": EventParam(
            "choice", default="north", choices=("north", "east", "south", "west", "up", "down")
        ),
        "azimuth_deg": _f(min=-360.0, max=360.0),
    }
    link_dir = EventParam("choice", default="both", choices=("both", "to_vehicle", "to_controller"))
    sensor = [
        ("sensor_noise", "additive white noise on a measurement channel",
         {"std": _f(required=True, min=0.0),
          "distribution": EventParam("choice", default="gaussian",
                                     choices=("gaussian", "uniform"))}),
        ("sensor_bias", "a constant offset added to the channel", {"bias": _f(required=True)}),
        ("sensor_drift", "a ramp: rate_per_s x time since the start",
         {"rate_per_s": _f(required=True)}),
        ("sensor_spikes", "outliers of +-magnitude on a fraction of the samples",
         {"magnitude": _f(required=True), "probability": _f(0.05, min=0.0, max=1.0)}),
        ("sensor_stuck", "the channel reports value (default: its value at the start)",
         {"value": _f()}),
        ("sensor_freeze", "the channel holds its value at the start", {}),
        ("sensor_dropout", "no samples (probability 1) or a fraction of them lost",
         {"probability": _f(1.0, min=0.0, max=1.0)}),
        ("sensor_delay", "the channel reports what it measured delay_s earlier",
         {"delay_s": _f(required=True, min=0.0, max=10.0)}),
        ("sensor_clamp", "the channel clamped to [min, max] (input clamping)",
         {"min": _f(), "max": _f()}),
        ("sensor_scale", "the channel multiplied by gain", {"gain": _f(required=True)}),
    ]  # fmt: skip
    types = [
        EventType(name, desc, "vehicle", "interval", {"channel": channel, **params})
        for name, desc, params in sensor
    ]
    types += [
        EventType(
            "controller_pause",
            "the vehicle ignores new setpoints and holds the last command (lockstep keeps "
            "running; the offboard signal stays alive), then resumes",
            "vehicle",
            "interval",
        ),
        EventType(
            "push",
            "an external force of force_n newtons in a direction (or azimuth_deg from north, "
            "horizontal) at the CG for the event's duration",
            "vehicle",
            "interval",
            {
                "force_n": _f(required=True, min=0.0, max=200.0),
                **heading,
            },
        ),
        EventType(
            "impulse",
            "an impulse of impulse_ns newton seconds, delivered over one control tick",
            "vehicle",
            "instant",
            {
                "impulse_ns": _f(required=True, min=0.0, max=50.0),
                **heading,
            },
        ),
        EventType(
            "wind",
            "steady wind (JSBSim atmosphere): speed_mps blowing from from_deg (meteorological, "
            "0 = from north), plus down_mps; an interval restores the previous wind at its end",
            "vehicle",
            "either",
            {
                "speed_mps": _f(required=True, min=0.0, max=40.0),
                "from_deg": _f(0.0, min=-360.0, max=360.0),
                "down_mps": _f(0.0, min=-10.0, max=10.0),
            },
        ),
        EventType(
            "turbulence",
            "JSBSim turbulence: milspec or tustin (Dryden spectrum, MIL-F-8785C) with "
            "wind_20ft_mps and severity (probability-of-exceedance index 1-7), or culp with gain",
            "vehicle",
            "interval",
            {
                "model": EventParam(
                    "choice", default="milspec", choices=("milspec", "tustin", "culp")
                ),
                "wind_20ft_mps": _f(5.0, min=0.0, max=40.0),
                "severity": EventParam("int", default=3, min=0, max=7),
                "gain": _f(1.0, min=0.0, max=10.0),
            },
        ),
        EventType(
            "gust",
            "JSBSim cosine gust: magnitude_mps towards direction, ramping up over rise_s, "
            "steady for the event's duration, down over decay_s",
            "vehicle",
            "either",
            {
                "magnitude_mps": _f(required=True, min=0.0, max=40.0),
                **heading,
                "rise_s": _f(0.5, min=0.0),
                "decay_s": _f(0.5, min=0.0),
            },
        ),
        EventType(
            "payload",
            "extra payload mass_kg at the CG (an interval drops it at the end)",
            "vehicle",
            "either",
            {"mass_kg": _f(required=True, min=0.0, max=5.0)},
        ),
        EventType(
            "motor_fault",
            "motor (1 FR, 2 AL, 3 FL, 4 AR) at thrust_scale of its thrust (0 = out), like "
            "ArduPilot SIM_ENGINE_FAIL / SIM_ENGINE_MUL",
            "vehicle",
            "either",
            {
                "motor": EventParam("int", default=1, min=1, max=4),
                "thrust_scale": _f(0.0, min=0.0, max=1.0),
            },
        ),
        EventType(
            "thrust_clamp",
            "the collective thrust command clamped to [min_norm, max_norm]",
            "vehicle",
            "interval",
            {"min_norm": _f(0.0, min=0.0, max=1.0), "max_norm": _f(1.0, min=0.0, max=1.0)},
        ),
        EventType(
            "setpoint_offset",
            "the controller's target moves by alt_m/north_m/east_m: the vehicle reports its "
            "position shifted by minus the offset (the metrics' setpoint moves with it)",
            "vehicle",
            "interval",
            {
                "alt_m": _f(0.0, min=-100.0, max=100.0),
                "north_m": _f(0.0, min=-100.0, max=100.0),
                "east_m": _f(0.0, min=-100.0, max=100.0),
            },
        ),
        EventType(
            "link_fault",
            "MAVLink link between vehicle and controller: latency_s + jitter_s (uniform, "
            "order kept) and loss (probability per datagram), in sim time, seeded",
            "vehicle",
            "interval",
            {
                "latency_s": _f(0.0, min=0.0, max=5.0),
                "jitter_s": _f(0.0, min=0.0, max=5.0),
                "loss": _f(0.0, min=0.0, max=1.0),
                "direction": link_dir,
            },
        ),
        EventType(
            "failure",
            "MAV_CMD_INJECT_FAILURE from the timeline: unit (gps, baro, mag, motor, battery, "
            "rc_signal, mavlink_signal, gyro, accel, distance_sensor) fails the failure way "
            "(off, stuck, wrong, ...) with the estimator's and the failsafes' reaction; an "
            "interval ends with failure 'ok'. instance: the motor 1-4 (0 = all) or sensor",
            "vehicle",
            "either",
            {
                "unit": EventParam("choice", required=True, choices=tuple(SUPPORTED_FAILURES)),
                "failure": EventParam("choice", default="off", choices=FAILURE_TYPES[1:]),
                "instance": EventParam("int", default=0, min=0, max=4),
            },
        ),
        EventType(
            "battery",
            "the battery's state of charge jumps to remaining_pct (it drains on from there, "
            "below SIM_BAT_MIN_PCT too): the battery warnings and failsafes follow",
            "vehicle",
            "instant",
            {"remaining_pct": _f(required=True, min=0.0, max=100.0)},
        ),
        EventType(
            "link_outage",
            "the MAVLink link is cut (burst outage): nothing passes in direction",
            "vehicle",
            "interval",
            {"direction": link_dir},
        ),
    ]
    return types


_DIST = 10_000.0


def mission_event_types() -> list[EventType]:
    """The scripted flight (issue 19), executed by the vehicle (:mod:`harness.events.mission`)
    as a ground station on its bus would send it: mode changes, navigation commands, streamed
    position / velocity setpoints. Positions are local around home: ``north_m``, ``east_m``,
    ``alt_m`` above home [m]."""
    here = {
        "north_m": _f(required=True, min=-_DIST, max=_DIST),
        "east_m": _f(required=True, min=-_DIST, max=_DIST),
        "alt_m": _f(required=True, min=-100.0, max=1000.0),
    }
    return [
        EventType("arm", "MAV_CMD_COMPONENT_ARM_DISARM arm", "vehicle", "instant"),
        EventType("disarm", "MAV_CMD_COMPONENT_ARM_DISARM disarm", "vehicle", "instant"),
        EventType(
            "mode",
            "MAV_CMD_DO_SET_MODE to the mode called name in the vehicle's dialect (PX4: HOLD, "
            "OFFBOARD, POSCTL, ALTCTL, LAND, RTL, TAKEOFF ...; ArduPilot: GUIDED, LOITER, BRAKE, "
            "RTL, LAND, ...)",
            "vehicle",
            "instant",
            {"name": EventParam("str", required=True)},
        ),
        EventType(
            "takeoff",
            "MAV_CMD_NAV_TAKEOFF to alt_m above home (default: MIS_TAKEOFF_ALT on PX4)",
            "vehicle",
            "instant",
            {"alt_m": _f(min=0.5, max=1000.0)},
        ),
        EventType("land", "MAV_CMD_NAV_LAND", "vehicle", "instant"),
        EventType("rtl", "MAV_CMD_NAV_RETURN_TO_LAUNCH", "vehicle", "instant"),
        EventType(
            "goto",
            "MAV_CMD_DO_REPOSITION (COMMAND_INT, as MAVSDK's goto_location / MAVProxy send it) "
            "to north_m/east_m/alt_m, at speed_mps (default: the cruise speed), facing yaw_deg",
            "vehicle",
            "instant",
            {**here, "speed_mps": _f(min=0.1, max=20.0), "yaw_deg": _f(min=-360.0, max=360.0)},
        ),
        EventType(
            "orbit",
            "MAV_CMD_DO_ORBIT: radius_m (> 0 clockwise) at speed_mps around north_m/east_m "
            "(default: here) at alt_m (default: the current height)",
            "vehicle",
            "instant",
            {
                "radius_m": _f(required=True, min=-1000.0, max=1000.0),
                "speed_mps": _f(1.0, min=0.1, max=20.0),
                "north_m": _f(min=-_DIST, max=_DIST),
                "east_m": _f(min=-_DIST, max=_DIST),
                "alt_m": _f(min=0.0, max=1000.0),
            },
        ),
        EventType(
            "change_speed",
            "MAV_CMD_DO_CHANGE_SPEED: the auto modes' ground speed",
            "vehicle",
            "instant",
            {"speed_mps": _f(required=True, min=0.1, max=20.0)},
        ),
        EventType(
            "position_setpoint",
            "SET_POSITION_TARGET_LOCAL_NED every tick: position north_m/east_m/alt_m and "
            "yaw_deg (what OFFBOARD / GUIDED fly)",
            "vehicle",
            "interval",
            {**here, "yaw_deg": _f(0.0, min=-360.0, max=360.0)},
        ),
        EventType(
            "velocity_setpoint",
            "SET_POSITION_TARGET_LOCAL_NED every tick: velocity vn/ve/vd_mps (NED) and a yaw rate",
            "vehicle",
            "interval",
            {
                "vn_mps": _f(0.0, min=-20.0, max=20.0),
                "ve_mps": _f(0.0, min=-20.0, max=20.0),
                "vd_mps": _f(0.0, min=-8.0, max=8.0),
                "yaw_rate_dps": _f(0.0, min=-360.0, max=360.0),
            },
        ),
    ]


EVENT_TYPES: dict[str, EventType] = {
    t.name: t
    for t in [
        EventType(
            "marker",
            "a labelled mark on the timeline (plots, criteria windows); no effect",
            "none",
            "either",
            {"label": EventParam("str", default="")},
        ),
        EventType(
            "controller_kill",
            "sitl run sends a signal to the controller process (default SIGKILL): "
            "link loss as the vehicle sees it",
            "runner",
            "instant",
            {"signal": EventParam("choice", default="KILL", choices=("KILL", "TERM", "INT"))},
        ),
        EventType(
            "controller_stop",
            "sitl run freezes the controller process (SIGSTOP) and resumes it (SIGCONT) "
            "at the event end",
            "runner",
            "interval",
        ),
        *_vehicle_event_types(),
        *mission_event_types(),
    ]
}
