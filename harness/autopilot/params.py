"""PX4-style parameter table: typed, with defaults, bounds and on-change callbacks.

Types follow MAV_PARAM_TYPE: INT32 (6) and REAL32 (9). On the wire PX4 encodes INT32 values
*bytewise* into PARAM_VALUE.param_value (the int's 4 bytes reinterpreted as a float) and
advertises MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE; :func:`encode_wire` / :func:`decode_wire`
do that. Names are at most 16 characters (the PARAM_VALUE.param_id field).

Parameters live on simulation time like everything else; ``set`` is immediate and runs the
callbacks synchronously.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9

_F32 = struct.Struct("<f")
_I32 = struct.Struct("<i")


@dataclass(frozen=True, slots=True)
class ParamSpec:
    name: str
    param_type: int  # MAV_PARAM_TYPE_INT32 or MAV_PARAM_TYPE_REAL32
    default: float
    min_value: float
    max_value: float
    description: str = ""
    unit: str = ""


class ParamError(ValueError):
    """Raised for unknown names and invalid values (the message is user-facing)."""


ChangeCallback = Callable[[str, float], None]  # (name, new_value)


def encode_wire(param_type: int, value: float) -> float:
    """Value for PARAM_VALUE.param_value (PX4 bytewise encoding for INT32)."""
    if param_type == MAV_PARAM_TYPE_INT32:
        return _F32.unpack(_I32.pack(int(value)))[0]
    return float(value)


def decode_wire(param_type: int, wire_value: float) -> float:
    """Inverse of :func:`encode_wire` (PARAM_SET.param_value -> typed value)."""
    if param_type == MAV_PARAM_TYPE_INT32:
        return float(_I32.unpack(_F32.pack(wire_value))[0])
    return float(wire_value)


class ParameterTable:
    """An ordered set of typed parameters with validation and change callbacks."""

    def __init__(self, specs: list[ParamSpec] | None = None) -> None:
        self._specs: dict[str, ParamSpec] = {}
        self._values: dict[str, float] = {}
        self._names: list[str] = []
        self._callbacks: dict[str | None, list[ChangeCallback]] = {}
        for spec in specs or []:
            self.add(spec)

    # -- definition -------------------------------------------------------------------------
    def add(self, spec: ParamSpec) -> None:
        if len(spec.name) > 16 or not spec.name:
            raise ValueError(f"parameter name {spec.name!r} must have 1..16 characters")
        if spec.name in self._specs:
            raise ValueError(f"parameter {spec.name} defined twice")
        if spec.param_type not in (MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32):
            raise ValueError(f"parameter {spec.name}: unsupported type {spec.param_type}")
        if not spec.min_value <= spec.default <= spec.max_value:
            raise ValueError(f"parameter {spec.name}: default outside [min, max]")
        self._specs[spec.name] = spec
        self._values[spec.name] = float(spec.default)
        self._names.append(spec.name)

    @classmethod
    def px4_defaults(cls) -> ParameterTable:
        return cls(list(PX4_DEFAULT_SPECS))

    # -- access -----------------------------------------------------------------------------
    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __len__(self) -> int:
        return len(self._names)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get(self, name: str) -> float:
        """Current value (ints come back as floats with integral value)."""
        try:
            return self._values[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name}") from None

    def get_int(self, name: str) -> int:
        return int(self.get(name))

    def spec(self, name: str) -> ParamSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name}") from None

    def index_of(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str:
        if not 0 <= index < len(self._names):
            raise ParamError(f"parameter index {index} out of range")
        return self._names[index]

    def names(self) -> list[str]:
        return list(self._names)

    def as_dict(self) -> dict[str, float]:
        return {n: self._values[n] for n in self._names}

    # -- change -----------------------------------------------------------------------------
    def validate(self, name: str, value: float) -> float:
        """The value ``set`` would store, or ParamError with a user-facing reason."""
        spec = self.spec(name)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"{name}: not a number") from None
        if not math.isfinite(value):
            raise ParamError(f"{name}: value must be finite")
        if spec.param_type == MAV_PARAM_TYPE_INT32 and value != math.floor(value):
            raise ParamError(f"{name}: integer parameter, got {value:g}")
        if not spec.min_value <= value <= spec.max_value:
            raise ParamError(f"{name}: {value:g} outside [{spec.min_value:g}, {spec.max_value:g}]")
        return value

    def set(self, name: str, value: float) -> float:
        """Validate and store; runs callbacks when the value changes. Returns the stored value."""
        value = self.validate(name, value)
        old = self._values[name]
        if value == old:
            return value
        self._values[name] = value
        for cb in self._callbacks.get(name, ()):
            cb(name, value)
        for cb in self._callbacks.get(None, ()):
            cb(name, value)
        return value

    def on_change(self, name_or_prefix: str | None, callback: ChangeCallback) -> None:
        """Call ``callback(name, new_value)`` after ``name`` changed.

        ``name_or_prefix`` may end in ``*`` (e.g. ``"SIM_*"``) to watch every parameter with that
        prefix, or be ``None`` to watch all.
        """
        if name_or_prefix is not None and name_or_prefix.endswith("*"):
            prefix = name_or_prefix[:-1]
            for n in self._names:
                if n.startswith(prefix):
                    self._callbacks.setdefault(n, []).append(callback)
            return
        if name_or_prefix is not None and name_or_prefix not in self._specs:
            raise ParamError(f"unknown parameter {name_or_prefix}")
        self._callbacks.setdefault(name_or_prefix, []).append(callback)

    def wire_value(self, name: str) -> float:
        return encode_wire(self._specs[name].param_type, self._values[name])


def int_spec(name: str, default: int, lo: int, hi: int, desc: str, unit: str = "") -> ParamSpec:
    """An INT32 parameter's spec (one helper for every module's table)."""
    return ParamSpec(name, MAV_PARAM_TYPE_INT32, float(default), float(lo), float(hi), desc, unit)


def float_spec(
    name: str, default: float, lo: float, hi: float, desc: str, unit: str = ""
) -> ParamSpec:
    """A REAL32 parameter's spec (one helper for every module's table)."""
    return ParamSpec(name, MAV_PARAM_TYPE_REAL32, default, lo, hi, desc, unit)


_i, _f = int_spec, float_spec


#: COM_OBL_RC_ACT values (PX4 >= 1.14). Without RC (our case) PX4 falls back from the manual
#: modes to HOLD; we do the same. 6/7 cut the motors.
OBL_ACT_POSITION = 0
OBL_ACT_ALTITUDE = 1
OBL_ACT_MANUAL = 2
OBL_ACT_RETURN = 3
OBL_ACT_LAND = 4
OBL_ACT_HOLD = 5
OBL_ACT_TERMINATE = 6
OBL_ACT_DISARM = 7

PX4_DEFAULT_SPECS: tuple[ParamSpec, ...] = (
    # --- commander -------------------------------------------------------------------------
    _f("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "Offboard signal lost at this setpoint age", "s"),
    _i(
        "COM_OBL_RC_ACT",
        0,
        0,
        7,
        "Offboard loss action: 0 Position, 1 Altitude, 2 Manual (all -> Hold without RC), "
        "3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm",
    ),
    _f(
        "COM_DISARM_PRFLT",
        10.0,
        -1.0,
        20.0,
        "Auto-disarm after this time armed on the ground without take-off (<= 0 disables)",
        "s",
    ),
    _f("COM_DISARM_LAND", 2.0, -1.0, 20.0, "Auto-disarm after landing (<= 0 disables)", "s"),
    _f("COM_RC_LOSS_T", 0.5, 0.0, 35.0, "Manual control (MANUAL_CONTROL) lost after this age", "s"),
    _i("NAV_RCL_ACT", 2, 0, 6, "Manual control loss: 0 none, 1 Hold, 2 Return, 3 Land"),
    _i(
        "NAV_DLL_ACT",
        0,
        0,
        6,
        "GCS link loss action: 0 disabled, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm",
    ),
    _i("MAV_SYS_ID", 1, 1, 250, "MAVLink system id (takes effect on restart)"),
    _i("MAV_COMP_ID", 1, 1, 250, "MAVLink component id (takes effect on restart)"),
    _i("SYS_FAILURE_EN", 0, 0, 1, "Enable MAV_CMD_INJECT_FAILURE"),
    _i("SYS_AUTOSTART", 4001, 0, 9999999, "Airframe (4001 generic quadrotor x)"),
    # --- multicopter position control (harness/autopilot/position_control.py) ---------------
    # PX4's names and defaults; where our airframe differs (dead band, hover, tilt) it says so
    _f("MPC_THR_HOVER", 0.63, 0.1, 0.9, "Hover thrust (initial value of the online estimate)"),
    _i("MPC_USE_HTE", 1, 0, 1, "Estimate hover thrust online"),
    _f(
        "MPC_THR_MIN",
        0.4,
        0.0,
        0.9,
        "Thrust at the edge of the aircraft's dead band (no lift below)",
    ),
    _f("MPC_THR_MAX", 1.0, 0.0, 1.0, "Maximum collective thrust in auto modes"),
    _f("MPC_LAND_SPEED", 0.7, 0.2, 5.0, "Landing descent speed (below MPC_LAND_ALT2)", "m/s"),
    _f("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "Maximum climb rate (offboard, sticks)", "m/s"),
    _f("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "Maximum descent rate (offboard, sticks)", "m/s"),
    _f("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0, "Maximum horizontal speed (all modes)", "m/s"),
    _f(
        "MPC_TILTMAX_AIR",
        35.0,
        20.0,
        89.0,
        "Maximum tilt in the air (PX4: 45; our airframe)",
        "deg",
    ),
    _f("MPC_MAN_TILT_MAX", 35.0, 1.0, 90.0, "Maximum tilt in manual modes", "deg"),
    _f("MPC_MAN_Y_MAX", 150.0, 0.0, 400.0, "Maximum yaw rate in manual modes", "deg/s"),
    _f("MPC_Z_P", 1.0, 0.1, 1.5, "Vertical position gain", "1/s"),
    _f("MPC_Z_VEL_P_ACC", 4.0, 2.0, 15.0, "Vertical velocity gain", "1/s"),
    _f("MPC_Z_VEL_I_ACC", 2.0, 0.0, 3.0, "Vertical velocity I gain (hover estimate)", "1/s^2"),
    _f("MPC_XY_P", 0.95, 0.0, 2.0, "Horizontal position gain", "1/s"),
    _f("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5.0, "Horizontal velocity gain", "1/s"),
    _f("MPC_XY_VEL_I_ACC", 0.4, 0.0, 60.0, "Horizontal velocity I gain", "1/s^2"),
    _f("MPC_XY_VEL_D_ACC", 0.2, 0.0, 2.0, "Horizontal velocity D gain (on acceleration)"),
    _f("MPC_Z_VEL_D_ACC", 0.0, 0.0, 2.0, "Vertical velocity D gain (on acceleration)"),
    _f("MPC_XY_CRUISE", 5.0, 3.0, 20.0, "Horizontal speed in the auto modes", "m/s"),
    _f("MPC_VEL_MANUAL", 10.0, 3.0, 20.0, "Horizontal speed at full stick (POSCTL)", "m/s"),
    _f("MPC_Z_V_AUTO_UP", 3.0, 0.5, 8.0, "Climb rate in the auto modes", "m/s"),
    _f("MPC_Z_V_AUTO_DN", 1.5, 0.5, 4.0, "Descent rate in the auto modes", "m/s"),
    _f("MPC_ACC_HOR", 3.0, 2.0, 15.0, "Horizontal acceleration in the auto modes", "m/s^2"),
    _f("MPC_ACC_UP_MAX", 4.0, 2.0, 15.0, "Upward acceleration in the auto modes", "m/s^2"),
    _f("MPC_ACC_DOWN_MAX", 3.0, 2.0, 15.0, "Downward acceleration in the auto modes", "m/s^2"),
    _f("MPC_JERK_AUTO", 4.0, 1.0, 80.0, "Jerk limit of the auto modes' trajectories", "m/s^3"),
    _f("MPC_YAWRAUTO_MAX", 45.0, 5.0, 360.0, "Yaw rate in the auto modes", "deg/s"),
    _f("MPC_TKO_SPEED", 1.5, 1.0, 5.0, "Take-off climb rate", "m/s"),
    _f("MPC_TILTMAX_LND", 12.0, 5.0, 89.0, "Maximum tilt while lifting off", "deg"),
    _f("MPC_LAND_ALT1", 10.0, 0.0, 122.0, "Landing: slow down below this height", "m"),
    _f("MPC_LAND_ALT2", 5.0, 0.0, 122.0, "Landing: MPC_LAND_SPEED below this height", "m"),
    _f("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0, "Take-off altitude above home", "m"),
    _f("LNDMC_Z_VEL_MAX", 0.5, 0.1, 10.0, "Land detector: max vertical speed on the ground", "m/s"),
    # --- navigator: return, orbit, geofence --------------------------------------------------
    _f("RTL_RETURN_ALT", 60.0, 0.0, 1000.0, "Return: climb to this height above home", "m"),
    _f("RTL_DESCEND_ALT", 30.0, 0.0, 1000.0, "Return: descend to this height over home", "m"),
    _f("RTL_LAND_DELAY", 0.0, -1.0, 300.0, "Return: hover before landing (-1: stay)", "s"),
    _f(
        "RTL_CONE_ANG",
        45.0,
        0.0,
        90.0,
        "Return: half-angle of the cone above home inside which the return height shrinks "
        "(0: always RTL_RETURN_ALT)",
        "deg",
    ),
    _f("MC_ORBIT_RAD_MAX", 1000.0, 1.0, 10000.0, "Largest orbit radius", "m"),
    _f(
        "GF_MAX_HOR_DIST",
        0.0,
        0.0,
        10000.0,
        "Geofence: targets farther from home are refused (0: no limit)",
        "m",
    ),
    _f(
        "GF_MAX_VER_DIST",
        0.0,
        0.0,
        10000.0,
        "Geofence: targets higher above home are refused (0: no limit)",
        "m",
    ),
    # --- simulation (wired by the vehicle; changes take effect through on_change hooks) ----
    _f(
        "SIM_THR_DEADBAND",
        0.40,
        0.40,
        0.40,
        "The airframe's thrust dead band: commands at or below it idle the props (a fact of the "
        "JSBSim model, fcs/smp/deadband-norm; read-only). fly reads it with MPC_THR_HOVER",
    ),
    _f("SIM_BARO_RND", 0.2, 0.0, 10.0, "Barometer noise std", "m"),
    _f("SIM_BARO_DRIFT", 0.0, -1.0, 1.0, "Barometer drift rate", "m/s"),
    _f("SIM_GPS_NOISE", 0.3, 0.0, 20.0, "GPS horizontal position noise std", "m"),
    _f("SIM_GPS_LAG", 0.1, 0.0, 1.0, "GPS lag", "s"),
    _f("SIM_ACC_RND", 0.05, 0.0, 5.0, "Accelerometer noise std", "m/s^2"),
    _f("SIM_GYR_RND", 0.005, 0.0, 1.0, "Gyro noise std", "rad/s"),
    _f("SIM_RNG_RND", 0.01, 0.0, 1.0, "Rangefinder noise std", "m"),
    _f("SIM_WIND_N", 0.0, -50.0, 50.0, "Wind towards north", "m/s"),
    _f("SIM_WIND_E", 0.0, -50.0, 50.0, "Wind towards east", "m/s"),
    _f("SIM_WIND_D", 0.0, -20.0, 20.0, "Wind downwards", "m/s"),
    _f("SIM_WIND_TURB", 0.0, 0.0, 20.0, "Turbulence intensity", "m/s"),
    _f("SIM_PAYLOAD_KG", 0.0, 0.0, 5.0, "Extra payload mass", "kg"),
    _i("SIM_ENGINE_FAIL", 0, 0, 15, "Bit mask of failed motors (FR, AL, FL, AR)"),
    _f("SIM_ENGINE_MUL", 1.0, 0.0, 2.0, "Thrust gain of the motors in SIM_ENGINE_FAIL"),
    _f("SIM_BATT_CAP_AH", 5.0, 0.1, 100.0, "Simulated battery capacity", "Ah"),
)
