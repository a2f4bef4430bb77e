"""The navigation commands, answered as PX4's commander and navigator answer them:

- MAV_CMD_NAV_TAKEOFF (22): AUTO.TAKEOFF to param 7 (AMSL) when given, else ``MIS_TAKEOFF_ALT``
  above home; accepted disarmed too (arming then takes off), TEMPORARILY_REJECTED after a crash.
- MAV_CMD_NAV_LAND (21): AUTO.LAND here ("Landing at current position").
- MAV_CMD_NAV_RETURN_TO_LAUNCH (20): AUTO.RTL ("Returning to launch").
- MAV_CMD_DO_REPOSITION (192, MAVSDK's ``goto_location``): only with param 2 = 1
  (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE; else UNSUPPORTED, as current PX4): AUTO.LOITER at
  param 5/6 (lat/lon; NaN: here), param 7 (AMSL; NaN: the current altitude), param 4 yaw
  (radians, as PX4 reads it and MAVSDK sends it; NaN: keep), param 1 ground speed (> 0; else
  the current cruise speed, DO_CHANGE_SPEED's or ``MPC_XY_CRUISE``). The
  target is used only while armed (PX4's navigator drops it when disarmed); outside the
  geofence or not a valid place, the vehicle holds where it is and says why.
- MAV_CMD_DO_ORBIT (34): ORBIT (see :mod:`~harness.autopilot.flight_modes.orbit`); refused on
  the ground ("Orbit command rejected").
- MAV_CMD_DO_CHANGE_SPEED (178): param 2 > 0 sets the auto modes' cruise speed, else restores
  ``MPC_XY_CRUISE``; ACCEPTED.
- MAV_CMD_DO_SET_HOME (179): param 1 = 1 the current position, else param 5/6/7 (all finite, or
  DENIED).

COMMAND_INT carries lat/lon as degrees * 1e7 in x/y and the altitude in z, which PX4 reads as
param 5/6/7 whatever the frame says (the server converts). A mixin of
:class:`~harness.autopilot.commander.Commander`; ArduCopter's answers live in its dialect
(:mod:`harness.autopilot.ardupilot_guided`).
"""

from __future__ import annotations

import math

from harness.autopilot.flight_modes import Hold, Orbit, Takeoff
from harness.autopilot.geo import global_to_local
from harness.autopilot.mav_constants import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    SEV_CRITICAL,
    SEV_INFO,
)
from harness.autopilot.modes import FlightMode

CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_ORBIT = 34
CMD_DO_CHANGE_SPEED = 178
CMD_DO_SET_HOME = 179
CMD_DO_REPOSITION = 192
NAV_COMMANDS = frozenset(
    {
        CMD_NAV_RETURN_TO_LAUNCH,
        CMD_NAV_LAND,
        CMD_NAV_TAKEOFF,
        CMD_DO_ORBIT,
        CMD_DO_CHANGE_SPEED,
        CMD_DO_SET_HOME,
        CMD_DO_REPOSITION,
    }
)
_REPOSITION_CHANGE_MODE = 1


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class NavigationCommands:
    """PX4's navigation commands (mixin of :class:`~harness.autopilot.commander.Commander`)."""

    def _nav_command(self, now_s: float, command_id: int, p: list[float], frame) -> int:
        result = self.conventions.nav_command(self, now_s, command_id, p, frame)
        if result is not None:
            return int(result)
        if command_id == CMD_NAV_TAKEOFF:
            return self._cmd_takeoff(p)
        if self.crashed and command_id in (
            CMD_NAV_LAND, CMD_NAV_RETURN_TO_LAUNCH, CMD_DO_REPOSITION, CMD_DO_ORBIT
        ):  # fmt: skip
            return MAV_RESULT_TEMPORARILY_REJECTED
        if command_id == CMD_NAV_LAND:
            self._set_mode(FlightMode.LAND)
            self._text(SEV_INFO, "Landing at current position")
            return MAV_RESULT_ACCEPTED
        if command_id == CMD_NAV_RETURN_TO_LAUNCH:
            self._set_mode(FlightMode.RTL)
            self._text(SEV_INFO, "Returning to launch")
            return MAV_RESULT_ACCEPTED
        if command_id == CMD_DO_REPOSITION:
            return self._cmd_reposition(p)
        if command_id == CMD_DO_ORBIT:
            return self._cmd_orbit(p)
        if command_id == CMD_DO_CHANGE_SPEED:
            self.cruise_speed_mps = p[1] if math.isfinite(p[1]) and p[1] > 0 else None
            return MAV_RESULT_ACCEPTED
        if command_id == CMD_DO_SET_HOME:
            return self._cmd_set_home(p)
        return MAV_RESULT_UNSUPPORTED

    # -- helpers --------------------------------------------------------------------------------
    def local_of_global(
        self, lat_deg: float, lon_deg: float, alt_msl_m: float
    ) -> tuple[float, float, float] | None:
        """Local NED of a global point (NaN lat/lon: the current north/east; NaN altitude: the
        current height), around the current estimate; None when invalid or too far."""
        st = self._last_state
        if st is None:
            return None
        n, e, z = (float(v) for v in st.pos_ned_m)
        if math.isfinite(lat_deg) or math.isfinite(lon_deg):
            ne = global_to_local(lat_deg, lon_deg, st.lat_deg, st.lon_deg, n, e, st.alt_msl_m)
            if ne is None:
                return None
            n, e = ne
        if math.isfinite(alt_msl_m):
            z = z + (st.alt_msl_m - alt_msl_m)
        elif not math.isnan(alt_msl_m):  # +-inf
            return None
        return n, e, z

    # -- commands -------------------------------------------------------------------------------
    def _cmd_takeoff(self, p: list[float]) -> int:
        if self.crashed:
            return MAV_RESULT_TEMPORARILY_REJECTED
        st = self._last_state
        climb = self.params["MIS_TAKEOFF_ALT"]
        if math.isfinite(p[6]) and self.ground_alt_msl_m is not None:
            climb = _clamp(p[6] - self.ground_alt_msl_m, 0.5, 100.0)
        base_z = 0.0
        if self.home_ned_m is not None:
            base_z = self.home_ned_m[2]
        elif st is not None:
            base_z = float(st.pos_ned_m[2])
        self._set_mode(FlightMode.TAKEOFF, number=self.conventions.takeoff_mode_number)
        self.task = Takeoff(base_z - climb)
        return MAV_RESULT_ACCEPTED

    def _cmd_reposition(self, p: list[float]) -> int:
        flags = int(p[1]) if math.isfinite(p[1]) else 0
        if not flags & _REPOSITION_CHANGE_MODE or flags & ~_REPOSITION_CHANGE_MODE:
            return MAV_RESULT_UNSUPPORTED
        self._set_mode(FlightMode.HOLD)
        if not self.armed:
            return MAV_RESULT_ACCEPTED  # PX4's navigator keeps no target while disarmed
        target = self.local_of_global(p[4], p[5], p[6])
        why = "Reposition target invalid" if target is None else self._geofence_problem(target)
        if why is not None:
            self._text(SEV_CRITICAL, "Reposition is outside geofence" if target else why)
            return MAV_RESULT_ACCEPTED
        if math.isfinite(p[0]) and p[0] > 0:  # a ground speed; else the current cruise
            self.cruise_speed_mps = p[0]
        self.task = Hold(target, yaw_rad=p[3] if math.isfinite(p[3]) else math.nan)
        return MAV_RESULT_ACCEPTED

    def _cmd_orbit(self, p: list[float]) -> int:
        center = self.local_of_global(p[4], p[5], p[6])
        reject = self.landed or not self.armed or center is None
        if not reject:
            assert center is not None
            reject = self._geofence_problem(center) is not None
        if reject:
            self._text(SEV_CRITICAL, "Orbit command rejected")
            return MAV_RESULT_TEMPORARILY_REJECTED
        assert center is not None
        given = math.isfinite(p[4]) and math.isfinite(p[5])
        yaw_behaviour = int(p[2]) if math.isfinite(p[2]) and 0 <= p[2] <= 4 else 0
        self._set_mode(FlightMode.ORBIT)
        self.task = Orbit(
            (center[0], center[1]) if given else None,
            center[2] if math.isfinite(p[6]) else math.nan,
            p[0],
            p[1],
            yaw_behaviour,
        )
        return MAV_RESULT_ACCEPTED

    def _cmd_set_home(self, p: list[float]) -> int:
        st = self._last_state
        if math.isfinite(p[0]) and p[0] > 0.5:
            if st is None:
                return MAV_RESULT_TEMPORARILY_REJECTED
            self.home_ned_m = tuple(float(v) for v in st.pos_ned_m)
            self.home_geo = (st.lat_deg, st.lon_deg, st.alt_msl_m)
            return MAV_RESULT_ACCEPTED
        if not (math.isfinite(p[4]) and math.isfinite(p[5]) and math.isfinite(p[6])):
            return MAV_RESULT_DENIED
        local = self.local_of_global(p[4], p[5], p[6])
        if local is None:
            return MAV_RESULT_DENIED
        self.home_ned_m = local
        self.home_geo = (p[4], p[5], p[6])
        return MAV_RESULT_ACCEPTED
