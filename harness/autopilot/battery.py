"""The simulated battery and the autopilot's battery monitor: the pack's charge, current and
voltage, and the warning level each firmware derives from them (BATTERY_STATUS.charge_state,
the battery failsafes of :mod:`harness.autopilot.failsafes`).

The pack (what PX4's and ArduPilot's SITL simulate): current 0.3 A disarmed, ``0.5 + 30 m^1.5``
A armed (``m`` the mean motor command), integrated on simulation time against
``SIM_BATT_CAP_AH``; the charge never drops below ``SIM_BAT_MIN_PCT`` (PX4 SITL's 50 %: a GCS
shows a draining battery without a failsafe interrupting the flight). Voltage: 4S LiPo on PX4,
``4 (3.5 + 0.7 r) - 0.01 I``; on ArduPilot the same curve scaled to ``SIM_BATT_VOLTAGE`` (its
full-pack voltage, 12.6 V = 3S by default), so lowering it trips BATT_LOW_VOLT as on ArduCopter
SITL. A scenario's ``battery`` event or MAV_CMD_INJECT_FAILURE (unit battery) sets the charge
or fails the pack (:meth:`BatteryModel.set_remaining`, :meth:`BatteryModel.fail`).

The monitor's warning level (MAV_BATTERY_CHARGE_STATE): PX4 compares the remaining fraction
with BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR; ArduPilot the voltage with BATT_LOW_VOLT /
BATT_CRT_VOLT and the remaining mAh with BATT_LOW_MAH / BATT_CRT_MAH (0 = unused), held for
BATT_LOW_TIMER seconds. Both keep the worst level reached while armed (a sagging pack does not
clear a failsafe), and re-evaluate from scratch while disarmed.
"""

from __future__ import annotations

from collections.abc import Sequence

from harness.autopilot.failsafe_params import ARDUPILOT_SPECS, COMMON_SPECS
from harness.autopilot.params import ParameterTable

# MAV_BATTERY_CHARGE_STATE
CHARGE_OK = 1
CHARGE_LOW = 2
CHARGE_CRITICAL = 3
CHARGE_EMERGENCY = 4
CHARGE_FAILED = 5
LEVEL_NAMES = {CHARGE_OK: "ok", CHARGE_LOW: "low", CHARGE_CRITICAL: "critical",
               CHARGE_EMERGENCY: "emergency", CHARGE_FAILED: "failed"}  # fmt: skip

#: defaults of the monitor's parameters for a table without them (a bare server in a test)
_DEFAULTS = {spec.name: spec.default for spec in (*COMMON_SPECS, *ARDUPILOT_SPECS)}
_PX4_CELLS = 4
#: how often the monitor re-evaluates its warning level [s of sim time] (PX4 publishes
#: battery_status at 10 Hz); a set charge or a failure is evaluated on the next update
LEVEL_PERIOD_S = 0.1
_FULL_CELL_V = 4.2


def _cell_v(remaining: float) -> float:
    """Open-circuit cell voltage of the pack's simple LiPo curve at ``remaining`` (0..1)."""
    return 3.5 + 0.7 * remaining


class BatteryModel:
    """One pack and its monitor, stepped once per control tick (:meth:`update`); ``ardupilot``
    selects ArduPilot's voltage scaling and warning rules."""

    def __init__(self, params: ParameterTable, ardupilot: bool = False) -> None:
        self.params = params
        self.ardupilot = ardupilot
        self.consumed_mah = 0.0
        self.current_a = 0.0
        #: the monitor's MAV_BATTERY_CHARGE_STATE (CHARGE_OK ... CHARGE_FAILED)
        self.level = CHARGE_OK
        self._last_t: float | None = None
        self._floor: float | None = None  # None: SIM_BAT_MIN_PCT; an event's charge: 0
        self._failed = False
        self._armed = False
        self._pending: dict[int, float] = {}  # ArduPilot: level -> since when it holds [s]
        self._next_level_s = 0.0  # the monitor evaluates at LEVEL_PERIOD_S (and on a change)

    def _p(self, name: str) -> float:
        params = self.params
        return params[name] if name in params else _DEFAULTS[name]

    # -- the pack ----------------------------------------------------------------------------
    def update(self, now_s: float, armed: bool, motor_cmd_norm: Sequence[float]) -> None:
        """Integrate the current since the last call (idempotent within one tick: dt = 0) and
        re-evaluate the warning level."""
        dt = 0.0 if self._last_t is None else max(0.0, now_s - self._last_t)
        self._last_t = now_s
        if armed:
            m = motor_cmd_norm.tolist() if hasattr(motor_cmd_norm, "tolist") else motor_cmd_norm
            mean = (m[0] + m[1] + m[2] + m[3]) * 0.25
            self.current_a = 0.5 + 30.0 * mean**1.5
        else:
            self.current_a = 0.3
        self.consumed_mah += self.current_a * dt / 3.6
        if armed != self._armed:
            self._armed = armed
            self._pending.clear()
            self._next_level_s = now_s
        if now_s >= self._next_level_s - 1e-9:
            self._next_level_s = now_s + LEVEL_PERIOD_S
            self._update_level(now_s)

    @property
    def capacity_mah(self) -> float:
        return self.params["SIM_BATT_CAP_AH"] * 1000.0

    def remaining(self) -> float:
        """State of charge 0..1 (what BATTERY_STATUS.battery_remaining reports)."""
        if self._failed:
            return 0.0
        floor = self._floor if self._floor is not None else self._p("SIM_BAT_MIN_PCT") / 100
        return max(floor, 1.0 - self.consumed_mah / self.capacity_mah)

    def voltage_v(self) -> float:
        rem = self.remaining()
        if self.ardupilot:
            full = self._p("SIM_BATT_VOLTAGE")
            return full * _cell_v(rem) / _FULL_CELL_V - 0.01 * self.current_a
        return _PX4_CELLS * _cell_v(rem) - 0.01 * self.current_a

    @property
    def cells(self) -> int:
        """Cells reported in BATTERY_STATUS.voltages (ArduPilot: from SIM_BATT_VOLTAGE)."""
        if self.ardupilot:
            return max(1, round(self._p("SIM_BATT_VOLTAGE") / _FULL_CELL_V))
        return _PX4_CELLS

    def set_remaining(self, fraction: float) -> None:
        """Set the state of charge (a scenario's ``battery`` event): it drains on from there,
        below SIM_BAT_MIN_PCT too."""
        fraction = min(max(float(fraction), 0.0), 1.0)
        self.consumed_mah = (1.0 - fraction) * self.capacity_mah
        self._floor = 0.0
        self._next_level_s = 0.0  # re-evaluated on the next update

    def fail(self, failed: bool) -> None:
        """MAV_CMD_INJECT_FAILURE battery off (True) / ok (False): the monitor reads an empty
        pack (remaining 0 %, the cells at their empty voltage); the motors keep their power."""
        self._failed = bool(failed)
        self._next_level_s = 0.0

    # -- the monitor -------------------------------------------------------------------------
    def _update_level(self, now_s: float) -> None:
        if self._failed:
            level = CHARGE_EMERGENCY
        elif self.ardupilot:
            level = self._ardupilot_level(now_s)
        else:
            level = self._px4_level()
        self.level = max(self.level, level) if self._armed else level

    def _px4_level(self) -> int:
        p, rem = self._p, self.remaining()
        if rem < p("BAT_EMERGEN_THR"):
            return CHARGE_EMERGENCY
        if rem < p("BAT_CRIT_THR"):
            return CHARGE_CRITICAL
        if rem < p("BAT_LOW_THR"):
            return CHARGE_LOW
        return CHARGE_OK

    def _ardupilot_level(self, now_s: float) -> int:
        """ArduPilot's AP_BattMonitor: a level counts once its condition held BATT_LOW_TIMER."""
        p = {n: self._p(n) for n in ("BATT_CRT_VOLT", "BATT_CRT_MAH", "BATT_LOW_VOLT",
                                     "BATT_LOW_MAH", "BATT_LOW_TIMER")}  # fmt: skip
        volts = self.voltage_v()
        left_mah = self.capacity_mah - self.consumed_mah
        crit = (p["BATT_CRT_VOLT"] > 0 and volts < p["BATT_CRT_VOLT"]) or (
            p["BATT_CRT_MAH"] > 0 and left_mah < p["BATT_CRT_MAH"]
        )
        low = (
            crit
            or (p["BATT_LOW_VOLT"] > 0 and volts < p["BATT_LOW_VOLT"])
            or (p["BATT_LOW_MAH"] > 0 and left_mah < p["BATT_LOW_MAH"])
        )
        level = CHARGE_OK
        for lvl, holds in ((CHARGE_LOW, low), (CHARGE_CRITICAL, crit)):
            if not holds:
                self._pending.pop(lvl, None)
                continue
            since = self._pending.setdefault(lvl, now_s)
            if now_s - since >= p["BATT_LOW_TIMER"] - 1e-9:
                level = lvl
        return level
