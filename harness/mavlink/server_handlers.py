"""Message handlers of :class:`~harness.mavlink.server.VehicleServer` other than the
parameter protocol: heartbeat, SET_MODE, data-stream requests, PING, TIMESYNC, MAVFTP refusal,
COMMAND_LONG/COMMAND_INT (stream commands here, the rest via the commander), setpoints
(SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED/_GLOBAL_INT, MANUAL_CONTROL, with the
lockstep answer bookkeeping) and the mission
protocol of a vehicle that stores no mission.

A mixin of ``VehicleServer``; split off so that what each message does reads in one place.
"""

from __future__ import annotations

import math

from harness.autopilot.commander import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    AttitudeSetpoint,
    ManualSetpoint,
    PositionTarget,
)
from harness.dynamics.state import fast_constructor
from harness.mavlink import telemetry as tm
from harness.mavlink.server_constants import (
    _CMD_GET_MESSAGE_INTERVAL,
    _CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    _CMD_SET_MESSAGE_INTERVAL,
    _COMMAND_INT,
    _FTP_ERR_FILE_NOT_FOUND,
    _FTP_ERR_UNKNOWN_COMMAND,
    _FTP_OPEN_OPCODES,
    _INT16_MAX,
    _MAX_MESSAGE_ID,
    _MAX_REPORTED_MESSAGE_ID,
    _MESSAGE_ID_COMMANDS,
    _MISSION_ACCEPTED,
    _MISSION_CLEAR_ALL,
    _MISSION_COUNT,
    _MISSION_INVALID_SEQUENCE,
    _MISSION_NO_SPACE,
    _MISSION_REQUEST_LIST,
    _MISSION_TYPE_ALL,
    _MISSION_TYPES,
    _MISSION_UNSUPPORTED,
    _SET_MODE,
    _SET_POSITION_TARGET_GLOBAL_INT,
    SEV_ERROR,
)

#: AttitudeSetpoint by position (its frozen __init__ costs ~2.5x; one setpoint a tick)
_new_attitude_setpoint = fast_constructor(AttitudeSetpoint)
#: PositionTarget by position (likewise: a position-target client sends one a tick)
_new_position_target = fast_constructor(PositionTarget)


class MessageHandlers:
    """What each handled message does, parameters aside (mixin of
    :class:`~harness.mavlink.server.VehicleServer`)."""

    # ------------------------------------------------------------------ handlers
    def _on_heartbeat(self, m, src_sys, src_comp):
        self.conventions.on_heartbeat(self._now_s, src_sys, self.params)
        for listener in self.heartbeat_listeners:
            listener(self._now_s, src_sys, m.type)

    def _on_set_mode(self, m, src_sys, src_comp):
        """SET_MODE: ArduPilot answers with a COMMAND_ACK for "command" 11 (the message id)."""
        result = self.commander.handle_set_mode(self._now_s, m.base_mode, m.custom_mode)
        if not self.conventions.streams_by_default:  # ArduPilot; PX4 sends no ACK for it
            self._replies.append(self.telemetry.command_ack(_SET_MODE, result, src_sys, src_comp))

    def _on_request_data_stream(self, m, src_sys, src_comp):
        """REQUEST_DATA_STREAM (ArduPilot stream groups, what MAVProxy sends); PX4 ignores it."""
        groups = self.conventions.data_streams
        ids = groups.get(int(m.req_stream_id))
        if not ids:
            self.stats["ignored"] += 1
            return
        rate = float(m.req_message_rate)
        interval_us = -1.0 if (m.start_stop == 0 or rate <= 0) else 1e6 / rate
        for mid in ids:
            self.scheduler.set_interval_us(mid, interval_us)

    def _on_ping(self, m, src_sys, src_comp):
        if m.target_system == 0:  # a request (a reply would target us)
            self._replies.append(self.telemetry.ping_reply(m.time_usec, m.seq, src_sys, src_comp))

    def _on_timesync(self, m, src_sys, src_comp):
        if m.tc1 == 0:
            now_ns = int(self._now_s * 1e9)
            self._replies.append(self.telemetry.timesync_reply(now_ns, m.ts1))

    def _on_ftp(self, m, src_sys, src_comp):
        payload = bytes(m.payload)
        opcode = payload[3] if len(payload) > 3 else 0
        err = _FTP_ERR_FILE_NOT_FOUND if opcode in _FTP_OPEN_OPCODES else _FTP_ERR_UNKNOWN_COMMAND
        self.stats["ftp_refused"] = self.stats.get("ftp_refused", 0) + 1
        self._replies.append(self.telemetry.ftp_nak(payload, src_sys, src_comp, err))

    def _on_command(self, m, src_sys, src_comp):
        self.stats["commands"] += 1
        cmd = int(m.command)
        frame = None
        if m.get_msgId() == _COMMAND_INT:
            frame = int(m.frame)
            # x/y/z -> params 5-7 the dialect's way (PX4: lat/lon * 1e7 whatever the frame)
            x, y, z = self.conventions.command_int_position(frame, int(m.x), int(m.y), m.z)
            p = [m.param1, m.param2, m.param3, m.param4, x, y, z]
        else:
            p = [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7]
        problem = self.conventions.command_input_problem(cmd, p)
        if problem is not None:  # what the real autopilot refuses or dies on: never accepted
            self.stats["commands_refused_input"] = self.stats.get("commands_refused_input", 0) + 1
            self._text(SEV_ERROR, problem)
            result = MAV_RESULT_DENIED
        else:
            result = self._execute_command(cmd, p, frame)
        self._replies.append(self.telemetry.command_ack(cmd, result, src_sys, src_comp))

    def _execute_command(self, cmd: int, p: list[float], frame: int | None = None) -> int:
        sched = self.scheduler
        if cmd in _MESSAGE_ID_COMMANDS:
            mid = _integer_param(p[0], _MAX_MESSAGE_ID)
            if mid is None:  # NaN, 1e30, -1, 32.5, 2**24 ...: no message has that id
                return MAV_RESULT_DENIED
            if cmd == _CMD_SET_MESSAGE_INTERVAL:  # the scheduler checks the interval
                ok = sched.set_interval_us(mid, p[1])
                return MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED
            if cmd == _CMD_GET_MESSAGE_INTERVAL:
                if mid > _MAX_REPORTED_MESSAGE_ID:  # MESSAGE_INTERVAL cannot name it
                    return MAV_RESULT_DENIED
                self._replies.append(self.telemetry.message_interval(mid, sched.interval_us(mid)))
                return MAV_RESULT_ACCEPTED
            return MAV_RESULT_ACCEPTED if sched.request_once(mid) else MAV_RESULT_DENIED
        if cmd == _CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            sched.request_once(tm.AUTOPILOT_VERSION)
            return MAV_RESULT_ACCEPTED
        return int(
            self.commander.handle_command(self._now_s, cmd, p, self._last_state, frame=frame)
        )

    def _count_setpoint(self, accepted: bool, time_boot_ms: int | None) -> int:
        if not accepted:
            self.stats["setpoints_rejected"] += 1
            return 0
        self.stats["setpoints"] += 1
        if time_boot_ms is not None:
            if self._burst_tb_ms is not None and time_boot_ms == self._burst_tb_ms:
                self._echo_mode = self._burst_tb_ms != 0 or self._echo_mode
                self._answered = True
            elif not self._echo_mode:
                self._answered = True
        else:
            self._answered = True
        return 1

    def _on_set_attitude_target(self, m, src_sys, src_comp):
        q = m.q
        # quat_wxyz, body_rates_frd_radps, thrust_norm, type_mask, time_boot_ms
        sp = _new_attitude_setpoint(
            (q[0], q[1], q[2], q[3]),
            (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate),
            m.thrust,
            m.type_mask,
            m.time_boot_ms,
        )
        ok = self.commander.handle_setpoint(self._now_s, sp)
        return self._count_setpoint(ok, int(m.time_boot_ms))

    def _on_set_position_target(self, m, src_sys, src_comp):
        """SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT (lat/lon degrees * 1e7 -> degrees); the
        commander reads frames and type_mask as PX4 does (or refuses, counted). An accepted
        target answers a lockstep burst like an attitude setpoint."""
        is_global = m.get_msgId() == _SET_POSITION_TARGET_GLOBAL_INT
        if is_global:
            x, y = m.lat_int * 1e-7, m.lon_int * 1e-7
            z = m.alt
        else:
            x, y, z = m.x, m.y, m.z
        # coordinate_frame, type_mask, x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate,
        # is_global, time_boot_ms
        target = _new_position_target(
            int(m.coordinate_frame), int(m.type_mask), x, y, z, m.vx, m.vy, m.vz,
            m.afx, m.afy, m.afz, m.yaw, m.yaw_rate, is_global, int(m.time_boot_ms),
        )  # fmt: skip
        ok = self.commander.handle_position_target(self._now_s, target)
        return self._count_setpoint(ok, int(m.time_boot_ms))

    def _on_manual_control(self, m, src_sys, src_comp):
        def axis(v: int, invalid: float) -> float:
            return invalid if v == _INT16_MAX else v / 1000.0

        sp = ManualSetpoint(x=axis(m.x, 0.0), y=axis(m.y, 0.0), z=axis(m.z, 0.5), r=axis(m.r, 0.0))
        ok = self.commander.handle_setpoint(self._now_s, sp)
        return self._count_setpoint(ok, None)

    # -- missions
    def _on_mission(self, m, src_sys, src_comp):
        """The mission protocol for a vehicle that stores no mission, geofence or rally points
        (it flies offboard): a download is an empty list (MISSION_COUNT 0), an upload of any
        item is refused with MISSION_ACK NO_SPACE (of zero items, or a clear, accepted), and
        items or item requests outside a transfer are out of sequence. Unknown mission types
        are UNSUPPORTED. Refusals are counted (``mission_refused``)."""
        msg_id = m.get_msgId()
        mtype = int(getattr(m, "mission_type", 0))
        if mtype not in _MISSION_TYPES and not (
            msg_id == _MISSION_CLEAR_ALL and mtype == _MISSION_TYPE_ALL
        ):
            result = _MISSION_UNSUPPORTED
        elif msg_id == _MISSION_REQUEST_LIST:
            self._replies.append(self.telemetry.mission_count(0, mtype, src_sys, src_comp))
            return
        elif msg_id == _MISSION_COUNT:
            result = _MISSION_ACCEPTED if int(m.count) == 0 else _MISSION_NO_SPACE
        elif msg_id == _MISSION_CLEAR_ALL:
            result = _MISSION_ACCEPTED
        else:  # MISSION_ITEM(_INT), MISSION_REQUEST(_INT): no transfer is in progress
            result = _MISSION_INVALID_SEQUENCE
        self._replies.append(self.telemetry.mission_ack(result, mtype, src_sys, src_comp))


def _integer_param(value: float, max_value: int) -> int | None:
    """A command parameter that stands for an integer (an id, an index): the integer if the
    value is one in [0, max_value], else None (NaN, +-inf, fractions, out of range)."""
    if not (0 <= value <= max_value) or value != math.floor(value):
        return None  # (NaN fails the comparison)
    return int(value)
