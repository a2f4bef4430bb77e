"""The simulated autopilot: PX4-style parameters, modes, commander (arming, failsafes, LAND)."""

from harness.autopilot.commander import AttitudeSetpoint, Commander, ManualSetpoint
from harness.autopilot.modes import FlightMode, custom_mode
from harness.autopilot.params import ParamError, ParameterTable

__all__ = [
    "AttitudeSetpoint",
    "Commander",
    "FlightMode",
    "ManualSetpoint",
    "ParamError",
    "ParameterTable",
    "custom_mode",
]
