"""The failsafes that watch the vehicle's own health rather than its setpoint stream: battery
level, loss of the position estimate, loss of the GCS data link.

The setpoint-stream failsafes (offboard loss COM_OBL_RC_ACT, manual control loss NAV_RCL_ACT,
ArduPilot's FS_GCS_ENABLE) live in the commander (:mod:`.arming`); these run right after it,
once per control tick on simulation time (:meth:`SystemFailsafes.update`), and switch modes
through the commander as a failsafe does (``commander.failsafe`` set, a STATUSTEXT, the mode
held until the user picks another one).

- Battery (:mod:`.battery`'s warning level, each level acted on once): PX4 COM_LOW_BAT_ACT
  0 warns only, 2 lands at critical, 3 returns at critical and lands at emergency; ArduPilot
  BATT_FS_LOW_ACT / BATT_FS_CRT_ACT (1 LAND, 2/3/6 RTL, 4 SMART_RTL, 5 disarm, 7 LAND). Only
  in the air; a warning STATUSTEXT at every new level.
- Position loss (:class:`~.estimator_status.EstimatorStatus` ``xy_valid`` false, e.g. GPS off
  for EKF2_NOAID_TOUT): a mode that needs a position (HOLD, TAKEOFF, RTL, ORBIT, LAND, GUIDED,
  OFFBOARD with position targets) becomes PX4's Descend (a level landing without horizontal
  control, :class:`~.flight_modes.descend.Descend`, reported as AUTO.LAND: Return needs a
  global position, Land a local one); POSCTL falls back to ALTCTL while manual control lasts.
  ArduPilot: the EKF failsafe FS_EKF_ACTION (1/3 LAND without position, 2 ALT_HOLD). Attitude
  modes (OFFBOARD with attitude setpoints, GUIDED_NOGPS, STABILIZED, ALTCTL) fly on.
- GCS data link (PX4): with NAV_DLL_ACT set (1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm)
  and a GCS heartbeat (MAV_TYPE_GCS) seen once, COM_DL_LOSS_T without one triggers it in the
  air; a GCS heartbeat clears it. ArduPilot's GCS failsafe is FS_GCS_ENABLE (the commander's).

PX4 holds for COM_FAIL_ACT_T before most failsafe actions; we act at once, as the commander's
offboard-loss failsafe does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from harness.autopilot.ardupilot import ALT_HOLD, LAND, RTL, SMART_RTL, TO_INTERNAL
from harness.autopilot.battery import (
    CHARGE_CRITICAL,
    CHARGE_EMERGENCY,
    CHARGE_LOW,
    CHARGE_OK,
    LEVEL_NAMES,
    BatteryModel,
)
from harness.autopilot.conventions import MAV_AUTOPILOT_ARDUPILOTMEGA
from harness.autopilot.estimator_status import EstimatorStatus
from harness.autopilot.flight_modes.descend import Descend
from harness.autopilot.mav_constants import SEV_CRITICAL, SEV_EMERGENCY, SEV_INFO, SEV_WARNING
from harness.autopilot.modes import FlightMode

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander

MAV_TYPE_GCS = 6

#: modes that fly on the horizontal position estimate
_POSITION_MODES = frozenset(
    {FlightMode.HOLD, FlightMode.TAKEOFF, FlightMode.RTL, FlightMode.ORBIT, FlightMode.LAND,
     FlightMode.GUIDED, FlightMode.POSCTL}
)  # fmt: skip
#: severity of what a failsafe does (a later, milder one does not undo a harsher one)
_SEVERITY = {"hold": 1, "alt": 1, "rtl": 2, "smart_rtl": 2, "land": 3, "descend": 3,
             "disarm": 4}  # fmt: skip


class SystemFailsafes:
    """Battery, position-loss and data-link failsafes of one vehicle (module docstring)."""

    def __init__(
        self, commander: Commander, battery: BatteryModel, status: EstimatorStatus
    ) -> None:
        self.commander = commander
        self.battery = battery
        self.status = status
        self.ardupilot = commander.conventions.mav_autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA
        #: truth.csv event marks (``battery:low``, ``failsafe:descend`` ...), drained by the vehicle
        self.marks: list[str] = []
        self._level_seen = CHARGE_OK
        self._level_acted = CHARGE_OK
        self._gcs_last_s: float | None = None
        self._dll_lost = False
        self._active: str | None = None  # the harshest action taken since arming

    # -- inputs ------------------------------------------------------------------------------
    def on_heartbeat(self, now_s: float, src_system: int, mav_type: int) -> None:
        """A HEARTBEAT arrived (the server's listener): GCS heartbeats keep the data link."""
        if mav_type == MAV_TYPE_GCS:
            self._gcs_last_s = now_s
            if self._dll_lost:
                self._dll_lost = False
                self.marks.append("datalink:regained")
                self.commander._text(SEV_INFO, "Data link regained")

    # -- per tick ----------------------------------------------------------------------------
    def update(self, now_s: float) -> None:
        c = self.commander
        self._battery_warnings()
        if not c.armed:
            self._level_acted = CHARGE_OK
            self._active = None
            return
        if not c.landed:
            self._battery_action()
            self._data_link(now_s)
        self._position()

    # -- battery -----------------------------------------------------------------------------
    def _battery_warnings(self) -> None:
        level = self.battery.level
        if level == self._level_seen:
            return
        if level > self._level_seen and level > CHARGE_OK:
            self.marks.append(f"battery:{LEVEL_NAMES.get(level, level)}")
            self.commander._text(*self._battery_text(level))
        self._level_seen = level

    def _battery_text(self, level: int) -> tuple[int, str]:
        b = self.battery
        if self.ardupilot:
            word = "low" if level == CHARGE_LOW else "critical"
            return SEV_CRITICAL, (
                f"Battery 1 is {word} {b.voltage_v():.2f}V used {b.consumed_mah:.0f} mAh"
            )
        pct = round(b.remaining() * 100)
        if level == CHARGE_LOW:
            return SEV_WARNING, f"Low battery level! Return advised ({pct}%)"
        if level == CHARGE_CRITICAL:
            return SEV_CRITICAL, f"Critical battery level! ({pct}%)"
        return SEV_EMERGENCY, f"Emergency battery level! Land now ({pct}%)"

    def _battery_action(self) -> None:
        level = self.battery.level
        if level <= self._level_acted:
            return
        self._level_acted = level
        pick = self._ardupilot_battery_action if self.ardupilot else self._px4_battery_action
        action = pick(level)
        if action is not None:
            self._act(action, f"battery {LEVEL_NAMES.get(level, level)}")

    def _px4_battery_action(self, level: int) -> str | None:
        act = int(self.commander.params["COM_LOW_BAT_ACT"])
        if act == 2 and level >= CHARGE_CRITICAL:
            return "land"
        if act == 3 and level == CHARGE_CRITICAL:
            return "rtl"
        if act == 3 and level >= CHARGE_EMERGENCY:
            return "land"
        return None

    def _ardupilot_battery_action(self, level: int) -> str | None:
        p = self.commander.params
        act = int(p["BATT_FS_LOW_ACT"] if level == CHARGE_LOW else p["BATT_FS_CRT_ACT"])
        return {1: "land", 2: "rtl", 3: "rtl", 4: "smart_rtl", 5: "disarm", 6: "rtl",
                7: "land"}.get(act)  # fmt: skip

    # -- data link ---------------------------------------------------------------------------
    def _data_link(self, now_s: float) -> None:
        if self.ardupilot or self._dll_lost or self._gcs_last_s is None:
            return
        p = self.commander.params
        act = int(p["NAV_DLL_ACT"])
        if act == 0 or now_s - self._gcs_last_s < p["COM_DL_LOSS_T"]:
            return
        self._dll_lost = True
        self.marks.append("datalink:lost")
        action = {1: "hold", 2: "rtl", 3: "land", 5: "disarm", 6: "disarm"}.get(act)
        if action is not None:
            self._act(action, "data link lost")

    # -- position ----------------------------------------------------------------------------
    def _position(self) -> None:
        c = self.commander
        if self.status.xy_valid or isinstance(c.task, Descend):
            return
        mode = c.mode
        needs = mode in _POSITION_MODES or (mode == FlightMode.OFFBOARD and c._offboard_trajectory)
        if not needs:
            return
        if self.ardupilot and int(c.params["FS_EKF_ACTION"]) == 2:
            if mode != FlightMode.ALTCTL:
                self._act("alt", "EKF variance", force=True)
            return
        if not self.ardupilot and mode == FlightMode.POSCTL and c.manual_signal_at(c._now_s):
            self._act("alt", "no position, altitude mode", force=True)
            return
        self._act("descend", "no position estimate", force=True)

    # -- acting ------------------------------------------------------------------------------
    def _act(self, action: str, why: str, force: bool = False) -> None:
        """Switch to ``action``'s mode (``force``: whatever ran before, the position loss
        overrides a failsafe that needs the position it lost)."""
        c = self.commander
        if (
            not force
            and self._active is not None
            and _SEVERITY[self._active] > _SEVERITY.get(action, 0)
        ):
            return
        self._active = action
        self.marks.append(f"failsafe:{action}")
        if self.ardupilot:
            c._text(SEV_CRITICAL, "EKF Failsafe" if why == "EKF variance" or action == "descend"
                    else f"Failsafe: {why}")  # fmt: skip
        else:
            c._text(SEV_CRITICAL, f"Failsafe: {why}, {_VERB[action]}")
        if action == "disarm":
            c._disarm(f"Disarmed: {why}", SEV_CRITICAL)
            return
        if action == "hold":
            c._set_mode(FlightMode.HOLD, failsafe=True)
        elif action == "alt":
            c._set_mode(
                FlightMode.ALTCTL, failsafe=True, number=ALT_HOLD if self.ardupilot else None
            )
        elif action in ("rtl", "smart_rtl"):
            if self.ardupilot:
                number = SMART_RTL if action == "smart_rtl" else RTL
                c._set_mode(TO_INTERNAL[number], failsafe=True, number=number)
            else:
                c._set_mode(FlightMode.RTL, failsafe=True)
        elif action == "land":
            c._set_mode(FlightMode.LAND, failsafe=True, number=LAND if self.ardupilot else None)
        else:  # descend
            c._set_mode(FlightMode.LAND, failsafe=True, number=LAND if self.ardupilot else None)
            c.task = Descend()


_VERB = {"hold": "holding", "alt": "altitude control", "rtl": "returning",
         "smart_rtl": "returning", "land": "landing", "descend": "descending",
         "disarm": "disarming"}  # fmt: skip
