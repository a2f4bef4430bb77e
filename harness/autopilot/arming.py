"""Arming, disarming and the per-tick safety logic of the commander: arm checks, the land
detector, crash handling, offboard/manual/GCS-loss failsafes, take-off completion and
auto-disarm.

A mixin of :class:`~harness.autopilot.commander.Commander` (see its module docstring for the
rules); split off so that everything that can arm, disarm or force a mode reads in one place.
"""

from __future__ import annotations

import math

from harness.autopilot.flight_modes import hold_task
from harness.autopilot.mav_constants import (
    FORCE_MAGIC,
    LANDED_IN_AIR,
    LANDED_LANDING,
    LANDED_ON_GROUND,
    LANDED_TAKEOFF,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    SEV_CRITICAL,
    SEV_EMERGENCY,
    SEV_INFO,
)
from harness.autopilot.modes import MANUAL_MODES, FlightMode
from harness.autopilot.params import (
    OBL_ACT_DISARM,
    OBL_ACT_LAND,
    OBL_ACT_RETURN,
    OBL_ACT_TERMINATE,
)
from harness.dynamics.state import VehicleState

_LIFTOFF_TIME_S = 0.1
_TOUCHDOWN_TIME_S = 0.3


class ArmingAndFailsafes:
    """Arm/disarm and ``update`` (mixin of :class:`~harness.autopilot.commander.Commander`)."""

    def _arm(self, now_s: float) -> None:
        self.armed = True
        self.takeoff_since_arm = False
        self._landed_since_s = now_s
        self._need_target = True
        self.position_control.reset_integrator()
        st = self._last_state
        if st is not None:
            pos = st.pos_ned_m
            self.home_ned_m = (float(pos[0]), float(pos[1]), float(pos[2]))
            self.home_geo = (st.lat_deg, st.lon_deg, st.alt_msl_m)
        self.change_seq += 1

    def _disarm(self, reason: str, severity: int = SEV_INFO) -> None:
        if not self.armed:
            return
        self.armed = False
        self.failsafe = False if not self.crashed else self.failsafe
        self.change_seq += 1
        self._text(severity, reason)

    def _cmd_arm(self, now_s: float, p: list[float]) -> int:
        if not math.isfinite(p[0]) or p[0] not in (0.0, 1.0):
            return MAV_RESULT_DENIED
        force = math.isfinite(p[1]) and int(p[1]) == FORCE_MAGIC
        if p[0] == 1.0:
            if self.armed:
                return MAV_RESULT_ACCEPTED
            reason = None if force else self._arm_refusal(now_s)
            if reason is not None:
                self._text(SEV_CRITICAL, self.conventions.arm_denied_text(reason))
                return self.conventions.refused_result
            self._arm(now_s)
            self._text(SEV_INFO, "Armed by external command")
            return MAV_RESULT_ACCEPTED
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        manual_att = self.mode in (FlightMode.MANUAL, FlightMode.STABILIZED, FlightMode.ACRO)
        if not (force or self.landed or manual_att):
            self._text(SEV_CRITICAL, "Disarming denied: not landed")
            return self.conventions.refused_result
        self._disarm("Disarmed by external command")
        return MAV_RESULT_ACCEPTED

    def _arm_refusal(self, now_s: float) -> str | None:
        prearm = self.conventions.prearm_failure(now_s, self)
        if prearm is not None:
            return prearm
        if self.crashed:
            return "crash detected"
        if not self.landed:
            return "vehicle not landed"
        if self.mode in (FlightMode.LAND, FlightMode.RTL):
            return "mode not suitable for arming"
        if (
            self.mode == FlightMode.OFFBOARD
            and self.conventions.attitude_mode_needs_signal
            and not self.offboard_signal_at(now_s)
        ):
            return "offboard signal lost"
        if self.mode in MANUAL_MODES and not self.manual_signal_at(now_s):
            return "no manual control input"
        return None

    def update(self, now_s: float, state: VehicleState, crashed: bool) -> None:
        """Timers, land detector, crash handling and failsafes; call once per control tick."""
        dt = 0.0 if self._last_update_s is None else max(0.0, now_s - self._last_update_s)
        self._last_update_s = now_s
        self._now_s = now_s
        self._last_state = state
        if self.ground_alt_msl_m is None:
            self.ground_alt_msl_m = state.alt_msl_m + float(state.pos_ned_m[2])
        if self.home_ned_m is None:
            self.home_ned_m = (
                float(state.pos_ned_m[0]),
                float(state.pos_ned_m[1]),
                float(state.pos_ned_m[2]),
            )
            self.home_geo = (state.lat_deg, state.lon_deg, state.alt_msl_m)

        if crashed and not self.crashed:
            self.crashed = True
            self.failsafe = True
            self._text(SEV_EMERGENCY, "crash detected")
            self._disarm("Disarmed: crash detected", SEV_CRITICAL)
            self.change_seq += 1

        self._land_detector(now_s, dt, state)
        for severity, text in self.conventions.periodic_texts(now_s, self):
            self._text(severity, text)

        if not self.armed:
            return
        p = self.params
        conv = self.conventions
        fs = conv.gcs_failsafe(now_s, self)
        if fs is not None:
            self._text(SEV_CRITICAL, "GCS Failsafe")
            self._set_mode(fs[0], failsafe=True, number=fs[1])
        # offboard loss
        if (
            self.mode == FlightMode.OFFBOARD
            and conv.setpoint_loss_failsafe
            and not self.offboard_signal_at(now_s)
        ):
            self._offboard_failsafe()
            if not self.armed:
                return
        # manual control loss in manual modes (only matters in the air)
        if (
            self.mode in MANUAL_MODES
            and not self.landed
            and not self.manual_signal_at(now_s)
            and not self.failsafe
        ):
            act = int(p["NAV_RCL_ACT"])
            if act == 2:
                self._text(SEV_CRITICAL, "Failsafe: manual control lost, returning")
                self._set_mode(FlightMode.RTL, failsafe=True)
            elif act == 3:
                self._text(SEV_CRITICAL, "Failsafe: manual control lost, landing")
                self._set_mode(FlightMode.LAND, failsafe=True)
            elif act == 1:
                self._text(SEV_CRITICAL, "Failsafe: manual control lost, holding")
                self._set_mode(FlightMode.HOLD, failsafe=True)
        # take-off complete -> HOLD (PX4 loiters after take-off; the dialect may say otherwise)
        task = self.task
        if self.mode == FlightMode.TAKEOFF and task is not None and task.finished:
            self._text(SEV_INFO, "Takeoff complete")
            mode, number = conv.after_takeoff(self)
            self._set_mode(mode, number=number)
            if self.mode in (FlightMode.HOLD, FlightMode.GUIDED):  # hold the take-off altitude
                self.task = hold_task(self, (math.nan, math.nan, task.target_z))
        # auto-disarm
        if self.landed:
            landed_for = now_s - self._landed_since_s
            if self.mode in (FlightMode.LAND, FlightMode.RTL) and self.takeoff_since_arm:
                self._disarm("Landing detected, disarmed")
            elif not self.takeoff_since_arm:
                t = p["COM_DISARM_PRFLT"]
                if t > 0 and landed_for >= t:
                    self._disarm("Disarmed by auto preflight disarming")
            else:
                t = p["COM_DISARM_LAND"]
                if t > 0 and landed_for >= t:
                    self._disarm("Disarmed by landing")

    def _offboard_failsafe(self) -> None:
        act = int(self.params["COM_OBL_RC_ACT"])
        if act in (OBL_ACT_TERMINATE, OBL_ACT_DISARM):
            self._text(SEV_CRITICAL, "Failsafe: offboard lost, terminating")
            self._disarm("Disarmed: offboard lost", SEV_CRITICAL)
            self._set_mode(FlightMode.HOLD, failsafe=False)
            return
        if act == OBL_ACT_RETURN:
            self._text(SEV_CRITICAL, "Failsafe: offboard lost, returning")
            self._set_mode(FlightMode.RTL, failsafe=True)
        elif act == OBL_ACT_LAND:
            self._text(SEV_CRITICAL, "Failsafe: offboard lost, landing")
            self._set_mode(FlightMode.LAND, failsafe=True)
        else:  # position / altitude / manual without RC, or hold
            self._text(SEV_CRITICAL, "Failsafe: offboard lost, holding")
            self._set_mode(FlightMode.HOLD, failsafe=True)

    def _land_detector(self, now_s: float, dt: float, state: VehicleState) -> None:
        vz_ok = abs(float(state.vel_ned_mps[2])) < self.params["LNDMC_Z_VEL_MAX"]
        if state.on_ground and vz_ok:
            self._ground_time_s += dt
            self._air_time_s = 0.0
        elif not state.on_ground:
            self._air_time_s += dt
            self._ground_time_s = 0.0
        if self.landed:
            if self._air_time_s >= _LIFTOFF_TIME_S:
                self.landed = False
                if self.armed:
                    self.takeoff_since_arm = True
        elif self._ground_time_s >= _TOUCHDOWN_TIME_S or (not self.armed and state.on_ground):
            self.landed = True
            self._landed_since_s = now_s
            self._need_target = True
        if self.landed:
            self.landed_state = LANDED_ON_GROUND
        elif self.mode == FlightMode.TAKEOFF:
            self.landed_state = LANDED_TAKEOFF
        elif self.mode == FlightMode.LAND:
            self.landed_state = LANDED_LANDING
        elif self.task is not None and self.task.landed_state_hint is not None:
            self.landed_state = self.task.landed_state_hint  # e.g. the return's landing
        else:
            self.landed_state = LANDED_IN_AIR
