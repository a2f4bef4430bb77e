"""Encoders of the streams that report the position controller and the navigation modes:
VFR_HUD, POSITION_TARGET_LOCAL_NED, POSITION_TARGET_GLOBAL_INT and ORBIT_EXECUTION_STATUS.

As PX4 sends them: the position targets only while the position controller flies (armed, in a
position-controlled mode): LOCAL_NED what it flew this tick (the trajectory's point), GLOBAL_INT
where the mode is going (the goto target, home, the orbit centre: PX4's position setpoint
triplet), axes without a value flagged ignored in ``type_mask``; the orbit status only while
orbiting (radius signed, centre as lat/lon * 1e7, altitude AMSL, frame MAV_FRAME_GLOBAL), VFR_HUD
always (no airspeed sensor: the airspeed field
carries the ground speed; throttle the mean motor command in percent; altitude AMSL). Local
positions become global around the estimate (:mod:`harness.autopilot.geo`).

A mixin of :class:`~harness.mavlink.telemetry.TelemetryEncoder`, beside
:mod:`harness.mavlink.stream_encoders`.
"""

from __future__ import annotations

import math

from harness.autopilot.geo import local_to_global
from harness.autopilot.position_targets import (
    FRAME_GLOBAL_INT,
    FRAME_LOCAL_NED,
    TM_AX,
    TM_AY,
    TM_AZ,
    TM_VX,
    TM_VY,
    TM_VZ,
    TM_X,
    TM_Y,
    TM_YAW,
    TM_YAW_RATE,
    TM_Z,
)
from harness.mavlink.message_ids import (
    ORBIT_EXECUTION_STATUS,
    POSITION_TARGET_GLOBAL_INT,
    POSITION_TARGET_LOCAL_NED,
    VFR_HUD,
)
from harness.mavlink.stream_encoders import _i16, _i32, _u16

_FRAME_GLOBAL = 0
_POS_BITS = (TM_X, TM_Y, TM_Z)
_VEL_BITS = (TM_VX, TM_VY, TM_VZ)
_ACC_BITS = (TM_AX, TM_AY, TM_AZ)


def _fields(sp) -> tuple[int, list[float]]:
    """type_mask and the 11 values (position, velocity, acceleration, yaw, yaw rate) of a
    flown setpoint; non-finite values are ignored in the mask and sent as 0."""
    mask = 0
    values: list[float] = []
    for vec, bits in ((sp.pos_ned_m, _POS_BITS), (sp.vel_ned_mps, _VEL_BITS),
                      (sp.acc_ned_mps2, _ACC_BITS)):  # fmt: skip
        for v, bit in zip(vec, bits, strict=True):
            if math.isfinite(v):
                values.append(float(v))
            else:
                mask |= bit
                values.append(0.0)
    for v, bit in ((sp.yaw_rad, TM_YAW), (sp.yaw_rate_radps, TM_YAW_RATE)):
        if math.isfinite(v):
            values.append(float(v))
        else:
            mask |= bit
            values.append(0.0)
    return mask, values


class NavStreamEncoders:
    """Position-control and navigation streams (mixin of
    :class:`~harness.mavlink.telemetry.TelemetryEncoder`)."""

    def _vfr_hud(self, now_s, tb_ms, t_us, st):
        vn, ve, vd = st.vel_ned_mps.tolist()
        speed = math.hypot(vn, ve)
        hdg = _i16(math.degrees(float(st.euler_rad[2])) % 360.0) % 360
        m = st.motor_cmd_norm
        throttle = _u16(float(m[0] + m[1] + m[2] + m[3]) * 25.0) if self.commander.armed else 0
        # airspeed, groundspeed, alt, climb, heading, throttle (wire order)
        return self.framer.pack(self._t[VFR_HUD], speed, speed, st.alt_msl_m, -vd, hdg, throttle)

    def _position_target_local_ned(self, now_s, tb_ms, t_us, st):
        sp = self.commander.flown_setpoint()
        if sp is None:
            return None
        mask, v = _fields(sp)
        return self.framer.pack(
            self._t[POSITION_TARGET_LOCAL_NED], tb_ms, *v, mask, FRAME_LOCAL_NED
        )

    def _position_target_global_int(self, now_s, tb_ms, t_us, st):
        sp = self.commander.flown_setpoint()
        if sp is None:
            return None
        mask, v = _fields(sp)
        lat = lon = 0
        alt = 0.0
        n, e, z = self.commander.goal_ned_m() or sp.pos_ned_m
        mask &= ~0x7  # the goal's ignore bits, not the flown point's
        mask |= sum(
            bit for bit, c in zip(_POS_BITS, (n, e, z), strict=True) if not math.isfinite(c)
        )
        ref_n, ref_e, ref_z = (float(x) for x in st.pos_ned_m)
        if math.isfinite(n) and math.isfinite(e):
            la, lo = local_to_global(n, e, st.lat_deg, st.lon_deg, ref_n, ref_e, st.alt_msl_m)
            lat, lon = _i32(la * 1e7), _i32(lo * 1e7)
        if math.isfinite(z):
            alt = st.alt_msl_m - (z - ref_z)
        return self.framer.pack(
            self._t[POSITION_TARGET_GLOBAL_INT], tb_ms, lat, lon, alt, *v[3:], mask,
            FRAME_GLOBAL_INT,
        )  # fmt: skip

    def _orbit_execution_status(self, now_s, tb_ms, t_us, st):
        o = self.commander.orbit_status()
        if o is None:
            return None
        cn, ce = o["center_ne_m"]
        ref_n, ref_e, ref_z = (float(x) for x in st.pos_ned_m)
        la, lo = local_to_global(cn, ce, st.lat_deg, st.lon_deg, ref_n, ref_e, st.alt_msl_m)
        alt = st.alt_msl_m - (o["z_ned_m"] - ref_z)
        return self.framer.pack(
            self._t[ORBIT_EXECUTION_STATUS], t_us, o["radius_m"], _i32(la * 1e7), _i32(lo * 1e7),
            alt, _FRAME_GLOBAL,
        )  # fmt: skip
