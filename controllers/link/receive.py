"""Receiving for the session: datagram reads with a backlog, the wall-clock start-up waits
(first HEARTBEAT, first LOCAL_POSITION_NED), the flight loop and the message dispatch.

A mixin of :class:`~.session.Session` (it uses the session's state); split off so that the
transport side of a step reads apart from the phase logic (:mod:`.lifecycle`).
"""

from __future__ import annotations

import select
from collections.abc import Callable

from .commands import CommandManager, CommandState, send_command
from .connection import mavlink
from .estimate import EstimateBuilder
from .flavor import CommandSpec, flavor_for, interval_us
from .phase import _NO_POWEROFF, LinkLostError, Phase, _AbortError, _NoVehicleError

#: The message types ``Session._dispatch`` handles itself (the estimate's sources aside).
SESSION_MESSAGES = (
    "LOCAL_POSITION_NED", "HEARTBEAT", "COMMAND_ACK", "SYS_STATUS", "EXTENDED_SYS_STATE",
    "STATUSTEXT", "PARAM_VALUE",
)  # fmt: skip


class SessionReceiver:
    """Receive, wait and dispatch (mixin of :class:`~.session.Session`)."""

    def _read(self, timeout_wall_s: float):
        """Wait up to ``timeout_wall_s`` for input; yield every parsed message.

        Messages a caller did not consume (it stopped iterating, e.g. on the first HEARTBEAT)
        stay in a backlog that the next call yields first: the rest of that datagram (the first
        LOCAL_POSITION_NED) is not lost, so the first step does not wait for a re-sent burst.
        """
        backlog = self._backlog
        if not backlog:
            backlog.extend(self._receive(timeout_wall_s))
        while backlog:
            yield backlog.popleft()

    def _receive(self, timeout_wall_s: float) -> list:
        """The backlog, else every message of the datagrams that arrive within the timeout.

        A list, not a generator: the flight loop dispatches it in a plain ``for`` loop (one
        generator resumption per message was a measurable part of a step).
        """
        backlog = self._backlog
        if backlog:
            msgs = list(backlog)
            backlog.clear()
            return msgs
        conn = self.conn
        pending = self._pending
        try:
            if pending is not None:  # poll: no fd lists built per call, as select needs
                ready = pending(max(0.0, timeout_wall_s) * 1000.0)
            else:
                ready, _, _ = select.select([conn.fd], [], [], timeout_wall_s)
        except (OSError, ValueError):
            ready = [True]
        if not ready:
            return []
        parse = self._parse or conn.mav.parse_buffer
        out: list = []
        while True:
            data = conn.recv()
            if not data:
                return out
            msgs = parse(data)
            if msgs:
                out += msgs
            if pending is not None and not pending(0):
                return out  # drained (an empty recv would cost a raised EAGAIN)

    def _send_own_heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE,
        )  # fmt: skip

    @staticmethod
    def _is_autopilot_heartbeat(msg) -> bool:
        return (
            msg.get_type() == "HEARTBEAT"
            and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
            and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
            and msg.type != mavlink.MAV_TYPE_GCS
        )

    def _wait_wall(
        self,
        timeout_wall_s: float,
        timeout_error: str,
        first_action_wall_s: float,
        action: Callable[[], None],
        read_s: float,
        handle: Callable[[object], bool],
    ) -> None:
        """Start-up wait on the wall clock (no vehicle time yet): read until ``handle(msg)`` is
        true; ``action()`` after ``first_action_wall_s``, then every wall second; Ctrl-C ->
        :class:`_AbortError`; ``timeout_wall_s`` -> :class:`_NoVehicleError` (``timeout_error``)."""
        start = self._wall()
        deadline = start + timeout_wall_s
        next_action = start + first_action_wall_s
        while True:
            now = self._wall()
            if self._stop_request:
                raise _AbortError(self._stop_request)
            if now >= deadline:
                raise _NoVehicleError(timeout_error)
            if now >= next_action:
                action()
                next_action = now + 1.0
            for msg in self._read(min(read_s, deadline - now)):
                if handle(msg):
                    return

    def _wait_heartbeat(self) -> None:
        def handle(msg) -> bool:
            if self._is_autopilot_heartbeat(msg):
                self._on_first_heartbeat(msg)
                return True
            if msg.get_type() == "BAD_DATA":
                self.bad_packets += 1
            return False

        t = self.cfg.heartbeat_timeout_wall_s
        self._wait_wall(
            t,
            f"no autopilot HEARTBEAT on {self.link} within {t:g} s (is the vehicle running and "
            "sending to this address? PX4 SITL and `sitl vehicle` send to udp 14540; ArduCopter "
            "SITL and `sitl vehicle --flavor ardupilot` listen on tcp 5760: connect "
            "tcpout://127.0.0.1:5760)",
            0.0,
            self._send_own_heartbeat,  # lets a udpin vehicle learn our address (udpout links)
            0.2,
            handle,
        )

    def _on_first_heartbeat(self, msg) -> None:
        self.target_system = msg.get_srcSystem()
        self.target_component = msg.get_srcComponent()
        self.flavor = flavor_for(msg.autopilot)
        self.flavor.bind(self.target_system, self.target_component)
        self.flavor.allow_param_write = self.cfg.allow_param_write
        if self._parser is not None:
            # nobody else reads messages: frames of other types (GPS, battery, ... about one in
            # seven) are still CRC-checked but not decoded
            names = (*SESSION_MESSAGES, *EstimateBuilder.SOURCES)
            self._parser.wanted = frozenset(getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in names)
            # the per-tick messages only the estimate reads: fields only, no pymavlink object
            light = ("LOCAL_POSITION_NED", *EstimateBuilder.SOURCES)
            self._parser.light = frozenset(getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in light)
        self.cmds = CommandManager(self.target_system, self.target_component)
        self._on_heartbeat(msg)
        self.last_hb_wall = self._wall()
        vtype = mavlink.enums["MAV_TYPE"].get(msg.type)
        tname = vtype.name.removeprefix("MAV_TYPE_") if vtype else str(msg.type)
        self.say(
            f"vehicle found: {self.flavor.name} (autopilot {msg.autopilot}) system "
            f"{self.target_system} component {self.target_component}, type {tname}, "
            f"mode {self.mode}, {'ARMED' if self.armed else 'disarmed'}"
        )

    def _wait_first_sample(self) -> None:
        """Until the first LOCAL_POSITION_NED; asks for it (wall-clock retries) if not streamed."""
        request = CommandSpec(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval_us(self.cfg.control_rate_hz),
             0, 0, 0, 0, 0),
            "SET_MESSAGE_INTERVAL LOCAL_POSITION_NED",
        )  # fmt: skip

        def ask() -> None:  # bootstrap for autopilots that stream nothing unasked
            send_command(self.conn.mav, self.target_system, self.target_component, request)
            self._send_own_heartbeat()

        t = self.cfg.first_sample_timeout_wall_s
        self._wait_wall(
            t,
            f"vehicle sends HEARTBEAT but no LOCAL_POSITION_NED within {t:g} s "
            "(no local position estimate?)",
            # an autopilot that streams nothing unasked (ArduPilot) is asked at once
            1.0 if self.flavor.streams_by_default else 0.0,
            ask,
            0.1,
            self._dispatch,
        )

    def _loop(self) -> None:
        receive, dispatch = self._receive, self._dispatch
        while self.phase is not Phase.DONE:
            msgs = receive(0.05)
            for k, msg in enumerate(msgs):
                if dispatch(msg) and self.phase is Phase.DONE:
                    self._backlog.extend(msgs[k + 1 :])  # as _read leaves them
                    break
            if self.phase is Phase.DONE:
                break
            now = self._wall()
            if now - self.last_hb_wall > self.cfg.link_timeout_s:
                raise LinkLostError(
                    f"no HEARTBEAT from the autopilot for {now - self.last_hb_wall:.1f} s (wall)"
                )
            if self.log is not None:
                self.log.flush_if_due()

    def _dispatch(self, msg) -> bool:
        """Handle one message; return True when it was a new clock sample (a step ran)."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.bad_packets += 1
            return False
        if msg.get_srcSystem() != self.target_system:
            return False
        if mtype == "LOCAL_POSITION_NED":
            if msg.get_srcComponent() != self.target_component:
                return False
            tb = int(msg.time_boot_ms)
            if tb <= self.last_time_boot_ms:
                if tb < self.last_time_boot_ms - 1000:
                    raise LinkLostError(
                        f"vehicle time went back from {self.last_time_boot_ms} ms to {tb} ms "
                        "(autopilot rebooted?)"
                    )
                return False
            self.last_time_boot_ms = tb
            est = self.builder.on_local_position(msg)
            if self.cfg.state_source is not None:
                est = self.cfg.state_source.update(est)
                self._check_state_source(est)
            self._step(est)
            return True
        if mtype == "HEARTBEAT":
            if (
                self._is_autopilot_heartbeat(msg)
                and msg.get_srcComponent() == self.target_component
            ):
                self._on_heartbeat(msg)
                self.last_hb_wall = self._wall()
                self.last_hb_vehicle_s = self.t_s
            return False
        if mtype == "COMMAND_ACK":
            self._on_ack(msg)
            return False
        if mtype == "SYS_STATUS":
            self.sys_status = msg
        elif mtype == "EXTENDED_SYS_STATE":
            self.have_ext_state = True
        elif mtype == "STATUSTEXT":
            text = msg.text
            if isinstance(text, bytes):  # pymavlink leaves undecodable text as bytes
                text = text.split(b"\0", 1)[0].decode("utf-8", "replace")
            self.say(f"vehicle says: {text}")
            if self.flavor is not None and self.flavor.is_prearm_text(text):
                self._prearm_text = text
            if msg.severity <= mavlink.MAV_SEVERITY_WARNING:
                self._warning_text = text
        elif mtype == "PARAM_VALUE":
            if self.flavor is not None:
                self.flavor.on_param_value(msg)
            return False
        self.builder.on_typed(mtype, msg)
        return False

    def _on_heartbeat(self, msg) -> None:
        if msg.system_status == mavlink.MAV_STATE_POWEROFF and self.phase not in _NO_POWEROFF:
            # the vehicle is shutting down (a simulation's end, a GCS shutdown): nothing is left
            # to fly, land or disarm, and waiting for the link-loss timeout would gain nothing
            self.event("vehicle is powering off (HEARTBEAT MAV_STATE_POWEROFF): session ends")
            self._finish("vehicle powered off", failed=False)
            return
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        mode = self.flavor.mode_name(msg.custom_mode) if self.flavor else str(msg.custom_mode)
        if self.phase is not Phase.CONNECTING and (armed != self.armed or mode != self.mode):
            self.event(f"vehicle {'ARMED' if armed else 'disarmed'}, mode {mode}")
        self.armed = armed
        self.custom_mode = msg.custom_mode
        self.mode = mode
        if self._mode_cmd is not None and self._mode_cmd.state is CommandState.ACCEPTED:
            self._hb_after_mode_ack = True

    def _on_ack(self, msg) -> None:
        if self.cmds is None:
            return
        pc = self.cmds.on_ack(msg, self.t_s)
        if pc is None:
            return
        if pc.state is CommandState.ACCEPTED:
            if self.cfg.verbose or pc.spec.command_id != mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                self.event(f"{pc.spec.name}: accepted")
        elif pc.state is CommandState.FAILED:
            self.event(f"{pc.spec.name}: {pc.result_name}")
