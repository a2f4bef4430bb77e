"""The parameters of the failure injections and the failsafes (:mod:`.failsafes`,
:mod:`.battery`, ``harness/events``), with each firmware's names and defaults.

Kept in one list per dialect, appended to the vehicle's table after the dialect's own
(:func:`failsafe_specs`), so the indices of every older parameter stay where they were.
"""

from __future__ import annotations

from harness.autopilot.params import ParamSpec
from harness.autopilot.params import float_spec as _f
from harness.autopilot.params import int_spec as _i

#: both dialects: PX4's battery and link-loss failsafes, EKF2's dead-reckoning limit, and the
#: simulator's failure switches (ArduPilot SITL's names, like SIM_ENGINE_FAIL)
COMMON_SPECS: tuple[ParamSpec, ...] = (
    _f("BAT_LOW_THR", 0.15, 0.12, 0.5, "Battery low: warn below this remaining fraction"),
    _f("BAT_CRIT_THR", 0.07, 0.05, 0.5, "Battery critical below this remaining fraction"),
    _f("BAT_EMERGEN_THR", 0.05, 0.03, 0.5, "Battery emergency below this remaining fraction"),
    _i("COM_LOW_BAT_ACT", 0, 0, 3,
       "Battery failsafe: 0 warning, 2 Land at critical, 3 Return at critical and Land at "
       "emergency"),
    _f("COM_DL_LOSS_T", 10.0, 5.0, 300.0,
       "GCS data link lost after this long without a GCS heartbeat (NAV_DLL_ACT)", "s"),
    _i("EKF2_NOAID_TOUT", 5_000_000, 500_000, 50_000_000,
       "Dead reckoning without GPS: the horizontal position is invalid after this", "us"),
    _f("SIM_BAT_MIN_PCT", 50.0, 0.0, 100.0,
       "Simulated battery: the charge never drops below this (PX4 SITL: 50)", "%"),
    _i("SIM_GPS_DISABLE", 0, 0, 1, "1: the simulated GPS is off (no fix)"),
    _i("SIM_BARO_DISABLE", 0, 0, 1, "1: the simulated barometer is off"),
    _i("SIM_MAG1_FAIL", 0, 0, 1, "1: the simulated compass is off"),
    _i("SIM_RC_FAIL", 0, 0, 1, "1: no RC (MANUAL_CONTROL input is lost)"),
)  # fmt: skip

#: ArduCopter's battery monitor and failsafes, its EKF failsafe and its system id
ARDUPILOT_SPECS: tuple[ParamSpec, ...] = (
    _f("SIM_BATT_VOLTAGE", 12.6, 0.0, 100.0, "Simulated battery voltage when full", "V"),
    _f("BATT_LOW_VOLT", 10.5, 0.0, 100.0, "Battery low below this voltage (0: unused)", "V"),
    _f("BATT_CRT_VOLT", 0.0, 0.0, 100.0, "Battery critical below this voltage (0: unused)",
       "V"),
    _f("BATT_LOW_MAH", 0.0, 0.0, 1e6, "Battery low below this capacity left (0: unused)",
       "mAh"),
    _f("BATT_CRT_MAH", 0.0, 0.0, 1e6,
       "Battery critical below this capacity left (0: unused)", "mAh"),
    _f("BATT_LOW_TIMER", 10.0, 0.0, 120.0, "A battery level counts once it held this long",
       "s"),
    _i("BATT_FS_LOW_ACT", 0, 0, 7,
       "Battery low action: 0 none, 1 Land, 2 RTL, 3 SmartRTL or RTL, 4 SmartRTL or Land, "
       "5 Terminate, 6 RTL, 7 Brake or Land"),
    _i("BATT_FS_CRT_ACT", 0, 0, 7, "Battery critical action (as BATT_FS_LOW_ACT)"),
    _i("FS_EKF_ACTION", 1, 1, 3,
       "EKF failsafe (no position estimate): 1 Land, 2 AltHold, 3 Land even in Stabilize"),
    _i("SYSID_THISMAV", 1, 1, 255, "MAVLink system id (takes effect on restart)"),
)  # fmt: skip


def failsafe_specs(flavor: str) -> list[ParamSpec]:
    """The parameters to append for ``flavor`` ("px4" or "ardupilot")."""
    return [*COMMON_SPECS, *(ARDUPILOT_SPECS if flavor == "ardupilot" else ())]
