"""The flight session: connect, wait for the autopilot, then one controller step per state sample.

Life of a session (phases, see :class:`Phase`)::

    CONNECTING  wait (wall clock) for a HEARTBEAT of an autopilot (component 1)
    STARTING    first LOCAL_POSITION_NED seen: request streams (SET_MESSAGE_INTERVAL), wait for
                EXTENDED_SYS_STATE + SYS_STATUS; arming gate (on ground, pre-arm checks pass)
    ARMING      ARM sent, idle setpoints streaming
    OFFBOARD    setpoints have flowed: request the attitude-control mode (PX4 OFFBOARD)
    FLYING      the policy drives; safety limits enforced; ends on --duration (vehicle time),
                Ctrl-C/SIGTERM, controller error, envelope violation, or external mode change
    LANDING     LAND (flavour-specific list of commands), wait for ON_GROUND
    DISARMING   DISARM until the heartbeat says disarmed
    DONE

**Vehicle time only.** Each *new* LOCAL_POSITION_NED (its ``time_boot_ms``) is one step: the
estimate is built from the latest of every other message, the phase logic runs, due commands
(new ones and retries, counted in vehicle time by :class:`CommandManager`) are sent, then exactly
one SET_ATTITUDE_TARGET whose ``time_boot_ms`` echoes the sample. ACKs are handled as they arrive.
Setpoints keep flowing in every phase — outside OFFBOARD the autopilot ignores them, and in
lockstep they are the reply the simulated vehicle waits for.

The only wall-clock timeouts are the ones that cannot be measured in vehicle time because vehicle
time has stopped arriving: waiting for the first HEARTBEAT / first sample, and link loss (no
HEARTBEAT for ``link_timeout_s`` of wall time; a HEARTBEAT gap of the same length in vehicle time,
while samples still flow, counts as link loss too).
"""

from __future__ import annotations

import contextlib
import math
import select
import signal
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

from link_protocol.datagram import DatagramParser

from ..frames import euler_to_quat
from ..log import CsvLog
from ..policies.base import AttitudeThrust, Policy
from .commands import CommandManager, CommandState, PendingCommand, send_command
from .connection import (
    DEFAULT_SOURCE_COMPONENT,
    DEFAULT_SOURCE_SYSTEM,
    LinkOpenError,
    SetpointFramer,
    mavlink,
    open_connection,
)
from .estimate import Estimate, EstimateBuilder
from .flavor import AutopilotFlavor, CommandSpec, UnsupportedAutopilotError, flavor_for, interval_us
from .safety import SafetyLimits, SafetyMonitor, prearm_ok
from .urls import DEFAULT_URL, parse_url

TYPE_MASK_ATTITUDE_THRUST = 0x07  # ignore body roll/pitch/yaw rates: quaternion + thrust
LANDED_NAMES = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
#: The message types ``Session._dispatch`` handles itself (the estimate's sources aside).
SESSION_MESSAGES = (
    "LOCAL_POSITION_NED", "HEARTBEAT", "COMMAND_ACK", "SYS_STATUS", "EXTENDED_SYS_STATE",
    "STATUSTEXT", "PARAM_VALUE",
)  # fmt: skip


class Phase(Enum):
    CONNECTING = "connecting"
    STARTING = "starting"
    ARMING = "arming"
    OFFBOARD = "offboard"
    FLYING = "flying"
    LANDING = "landing"
    DISARMING = "disarming"
    DONE = "done"


@dataclass
class SessionConfig:
    """Everything the link layer needs; the CLI fills it from ``fly`` options.

    Times are vehicle time unless named ``*_wall_s``.
    """

    url: str = DEFAULT_URL
    control_rate_hz: float = 36.0  # requested rate of the control-rate streams [Hz]
    duration_s: float | None = None  # time under policy control before landing [s], None = no end
    heartbeat_timeout_wall_s: float = 30.0  # waiting for the first autopilot HEARTBEAT [s wall]
    # HEARTBEAT seen, waiting for LOCAL_POSITION_NED: an ArduCopter sends none until its EKF has
    # an origin (GPS, ~40 s after a SITL boot)
    first_sample_timeout_wall_s: float = 60.0
    link_timeout_s: float = 3.0  # no HEARTBEAT for this long (wall or vehicle) = link lost [s]
    preflight_timeout_s: float = 60.0  # to become armable (on ground, healthy; EKF ready) [s]
    setpoints_before_offboard: int = 5  # setpoints streamed before the mode request [-]
    land_timeout_s: float = 60.0  # LAND to disarmed [s]
    source_system: int = DEFAULT_SOURCE_SYSTEM
    source_component: int = DEFAULT_SOURCE_COMPONENT
    signing_key: bytes | None = None
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    allow_param_write: bool = False  # may set autopilot parameters (ArduPilot GUID_OPTIONS bit 3)
    log_path: str | None = None
    verbose: bool = False
    # replaces fields of each estimate before the policy sees it (``fly --state-source vision``):
    # an object with ``update(Estimate) -> Estimate``, ``close()`` and optionally ``summary()``
    state_source: object | None = None


class LinkLostError(RuntimeError):
    pass


class Session:
    """One flight. ``run()`` returns the exit code (0 ok, 1 failed/aborted)."""

    def __init__(self, config: SessionConfig, policy: Policy, out=None) -> None:
        self.cfg = config
        self.policy = policy
        self.out = out if out is not None else sys.stderr
        self.link = parse_url(config.url)  # UrlError early, before anything opens
        self.safety = SafetyMonitor(config.limits)
        self.builder = EstimateBuilder()
        self.phase = Phase.CONNECTING
        self.conn = None
        self._parser: DatagramParser | None = None  # UDP links
        self._parse = None  # set with the connection: DatagramParser.parse or parse_buffer
        self._pending = None  # UDP: poll(0) of the socket (is another datagram waiting?)
        self._setpoint: SetpointFramer | None = None
        self._backlog: deque = deque()  # parsed, not yet dispatched (see _read)
        self.flavor: AutopilotFlavor | None = None
        self.cmds: CommandManager | None = None
        self.target_system = 0
        self.target_component = 0
        # vehicle status from the autopilot's HEARTBEAT / SYS_STATUS
        self.armed = False
        self.custom_mode = 0
        self.mode = "?"
        self.sys_status = None
        self.have_ext_state = False
        # timing
        self.t_s = float("nan")  # vehicle time of the current/last step
        self.last_time_boot_ms = -1
        self.phase_t0 = 0.0
        self.control_t0 = 0.0
        self.last_hb_wall = 0.0
        self.last_hb_vehicle_s = float("nan")
        self.last_own_hb_s = -math.inf
        self.steps = 0
        self.setpoints_sent = 0
        self.bad_packets = 0
        # outcome
        self.exit_code = EXIT_OK
        self.reason = ""
        self._stop_request: str | None = None
        self._closing = False  # set once the session is writing its logs and leaving
        self._events: list[str] = []
        self._mode_cmd: PendingCommand | None = None
        self._hb_after_mode_ack = False
        self._land_cmds: list[CommandSpec] = []
        self._land_cmd: PendingCommand | None = None
        self._land_sent = False
        self._disarm_cmd: PendingCommand | None = None
        self._arm_cmd: PendingCommand | None = None
        self._stream_cmds: list[PendingCommand] = []
        self._gate_problem: str | None = None
        self._prearm_text: str | None = None  # last "PreArm: ..." style STATUSTEXT
        self._warning_text: str | None = None  # last STATUSTEXT of severity WARNING or worse
        self._last_cmd = AttitudeThrust(0.0, 0.0, 0.0, 0.0)
        self._yaw_hold = 0.0
        self._signals: dict[str, float] = {}
        self._raw_thrust = float("nan")
        self._nan_signals: tuple[float, ...] = ()
        self.log: CsvLog | None = None

    # ------------------------------------------------------------------ output
    def say(self, text: str) -> None:
        print(f"fly: {text}", file=self.out, flush=True)

    def event(self, text: str) -> None:
        """A log line that also goes into the CSV ``event`` column of this step."""
        self.say(text if math.isnan(self.t_s) else f"[t={self.t_s:.2f} s] {text}")
        self._events.append(text.replace(",", ";"))

    # ------------------------------------------------------------------ signals
    def request_stop(self, reason: str) -> None:
        """Ask the session to leave cleanly at the next step (signal-handler safe)."""
        if self._closing:
            return  # already leaving: an interrupt must not cut the logs short
        if self._stop_request is None:
            self._stop_request = reason
        else:  # second request: leave now
            raise KeyboardInterrupt

    def _install_signals(self):
        old = {}

        def handler(signum, _frame):
            self.request_stop(f"interrupted ({signal.Signals(signum).name})")

        for s in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(ValueError):  # not the main thread
                old[s] = signal.signal(s, handler)
        return old

    # ------------------------------------------------------------------ run
    def run(self) -> int:
        old = self._install_signals()
        try:
            return self._run()
        except KeyboardInterrupt:
            self.say("second interrupt: leaving now (LAND sent, no landing supervision)")
            self._blind_land()
            return EXIT_FAILED
        finally:
            self._closing = True  # signals are ignored until the logs are written
            try:
                self.policy.close()
            except Exception as exc:
                self.say(f"policy close failed: {exc}")
            if self.log is not None:
                self.log.close()
            if self.cfg.state_source is not None:
                if hasattr(self.cfg.state_source, "summary"):
                    self.say(self.cfg.state_source.summary())
                self.cfg.state_source.close()
            if self.conn is not None:
                self.conn.close()
            for s, h in old.items():
                signal.signal(s, h)

    def _run(self) -> int:
        cfg = self.cfg
        self.say(f"connecting to {self.link} ...")
        self.conn = open_connection(
            self.link, cfg.source_system, cfg.source_component, cfg.signing_key
        )
        if cfg.signing_key is not None:
            self.say("MAVLink 2 signing: outgoing messages signed")
        # UDP: whole datagrams, decoded without pymavlink's byte-wise state machine
        udp = self.link.scheme in ("udpin", "udpout")
        self._parser = DatagramParser(self.conn.mav) if udp else None
        self._parse = self._parser.parse if self._parser else self.conn.mav.parse_buffer
        if udp and hasattr(select, "poll"):
            poller = select.poll()
            poller.register(self.conn.fd, select.POLLIN)
            self._pending = poller.poll
        self._setpoint = SetpointFramer(self.conn)
        columns = (
            ["t_s", "time_boot_ms", "phase", "armed", "mode", *Estimate.FIELDS,
             "cmd_roll_rad", "cmd_pitch_rad", "cmd_yaw_rad", "cmd_thrust_norm",
             "policy_thrust_norm", *self.policy.signal_names, "event"]
        )  # fmt: skip
        self.log = CsvLog(cfg.log_path, columns)
        self._nan_signals = (math.nan,) * len(self.policy.signal_names)  # defaults of the row
        try:
            self._wait_heartbeat()
            self._wait_first_sample()
            self._loop()
        except LinkLostError as exc:
            self.exit_code = EXIT_FAILED
            self.reason = str(exc)
            note = (
                self.flavor.failsafe_note if self.flavor else "the autopilot's failsafe takes over"
            )
            self.say(f"LINK LOST: {exc} -> LAND sent blindly; {note}")
            self._blind_land()
        if self.log is not None:
            self.log.flush()
        verdict = "ok" if self.exit_code == EXIT_OK else "FAILED"
        ignored = ""  # with a key the link refuses (and counts) these: see open_connection
        if cfg.signing_key is not None:
            n = self.conn.mav.signing.reject_count
            ignored = f", {n} unsigned or badly signed packets ignored"
        self.say(
            f"done ({verdict}): {self.reason or 'finished'}; {self.steps} steps, "
            f"{self.cmds.retries if self.cmds else 0} command retries{ignored}"
            + (f", log {cfg.log_path}" if cfg.log_path else "")
        )
        return self.exit_code

    # ------------------------------------------------------------------ receive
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
        start = time.monotonic()
        deadline = start + timeout_wall_s
        next_action = start + first_action_wall_s
        while True:
            now = time.monotonic()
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
        self.last_hb_wall = time.monotonic()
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
            now = time.monotonic()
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
                self.last_hb_wall = time.monotonic()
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

    # ------------------------------------------------------------------ step
    def _enter(self, phase: Phase) -> None:
        self.phase = phase
        self.phase_t0 = self.t_s

    def _step(self, est: Estimate) -> None:
        t = est.time_s
        self.t_s = t
        self.steps += 1
        self._signals = {}
        self._raw_thrust = float("nan")
        if self.phase is Phase.CONNECTING:
            self.last_hb_vehicle_s = t
            self._yaw_hold = float(est.euler_rad[2])
            self._enter(Phase.STARTING)
            for spec in self.flavor.stream_requests(self.cfg.control_rate_hz):
                self._stream_cmds.append(self.cmds.submit(spec, replace=False))
        elif t - self.last_hb_vehicle_s > self.cfg.link_timeout_s:
            raise LinkLostError(
                f"no HEARTBEAT for {t - self.last_hb_vehicle_s:.1f} s of vehicle time"
            )
        if self._stop_request and self.phase in (
            Phase.STARTING, Phase.ARMING, Phase.OFFBOARD, Phase.FLYING,
        ):  # fmt: skip
            self._abort(self._stop_request)
        for note in self.flavor.pop_notes():
            self.event(note)
        cmd = self._phase_logic(est)
        for method, args in self.flavor.outgoing(t):
            getattr(self.conn.mav, method)(*args)
        if t - self.last_own_hb_s >= 1.0:
            self._send_own_heartbeat()
            self.last_own_hb_s = t
        self.cmds.send_due(self.conn, t)
        self._send_setpoint(est.time_boot_ms, cmd)
        self._last_cmd = cmd
        self.log.write(
            [t, est.time_boot_ms, self.phase.value, int(self.armed), self.mode, *est.as_row(),
             cmd.roll_rad, cmd.pitch_rad, cmd.yaw_rad, cmd.thrust_norm, self._raw_thrust,
             *map(self._signals.get, self.policy.signal_names, self._nan_signals),
             ";".join(self._events)]
        )  # fmt: skip
        self._events.clear()

    def _send_setpoint(self, time_boot_ms: int, cmd: AttitudeThrust) -> None:
        q = euler_to_quat(cmd.roll_rad, cmd.pitch_rad, cmd.yaw_rad)
        send = self._setpoint.send if self._setpoint else self.conn.mav.set_attitude_target_send
        send(
            time_boot_ms,
            self.target_system,
            self.target_component,
            TYPE_MASK_ATTITUDE_THRUST,
            q,
            0.0,
            0.0,
            0.0,
            cmd.thrust_norm,
        )  # fmt: skip  (no thrust_body: not in every dialect; a 10th positional = force_mavlink1)
        self.setpoints_sent += 1

    def _idle(self) -> AttitudeThrust:
        return AttitudeThrust(0.0, 0.0, self._yaw_hold, 0.0)

    def _hold_last(self) -> AttitudeThrust:
        """Level, last thrust: the reply while the autopilot is (about to be) in charge."""
        return AttitudeThrust(0.0, 0.0, self._last_cmd.yaw_rad, self._last_cmd.thrust_norm)

    def _finish(self, reason: str, failed: bool) -> None:
        if failed:
            self.exit_code = EXIT_FAILED
        if not self.reason:
            self.reason = reason
        self._enter(Phase.DONE)

    def _abort(self, reason: str, failed: bool = True) -> None:
        """Leave from whatever phase: land if we may be airborne, else disarm/stop."""
        if failed:
            self.exit_code = EXIT_FAILED
        if not self.reason:
            self.reason = reason
        if self.phase in (Phase.FLYING,):
            self._begin_land(reason)
        elif self.phase in (Phase.ARMING, Phase.OFFBOARD):
            self.event(f"{reason}: on the ground -> DISARM")
            self._begin_disarm()
        elif self.phase is Phase.STARTING:
            self.event(f"{reason}: not armed -> stop")
            self._enter(Phase.DONE)

    def _begin_land(self, reason: str) -> None:
        self.event(f"{reason} -> LAND")
        self._land_cmds = list(self.flavor.land_commands())
        self._land_cmd = self.cmds.submit(self._land_cmds.pop(0))
        self._enter(Phase.LANDING)

    def _begin_disarm(self) -> None:
        self._disarm_cmd = self.cmds.submit(self.flavor.disarm_command())
        self._enter(Phase.DISARMING)

    def _phase_logic(self, est: Estimate) -> AttitudeThrust:
        t = est.time_s
        cfg = self.cfg
        ph = self.phase
        if ph is Phase.STARTING:
            if self.armed:
                self._finish(
                    "vehicle already armed: fly starts only from a disarmed vehicle on the ground",
                    failed=True,
                )
                self.event(self.reason)
                return self._idle()
            refusal = self.flavor.refusal()
            if refusal is not None:
                self._finish(refusal, failed=True)
                self.event(f"FAILED: {refusal}")
                return self._idle()
            streams_done = all(pc.state.done for pc in self._stream_cmds)
            if streams_done and self.have_ext_state and self.sys_status is not None:
                problem = self._arming_gate(est)
                if problem is None and self.flavor.mode_before_arm:
                    problem = self._mode_before_arm()
                if problem is None:
                    for pc in self._stream_cmds:
                        if pc.state is not CommandState.ACCEPTED:
                            self.event(f"warning: {pc.spec.name} {pc.result_name}")
                    self._hand_over_thrust_model()
                    _ok, why = prearm_ok(self.sys_status)
                    self.event(f"on ground, {why} -> ARM")
                    self._arm_cmd = self.cmds.submit(self.flavor.arm_command())
                    self._enter(Phase.ARMING)
                    return self._idle()
                self._gate_problem = problem
            if t - self.phase_t0 > cfg.preflight_timeout_s:
                why = self._gate_problem or (
                    "streams not answered"
                    if not streams_done
                    else "no EXTENDED_SYS_STATE/SYS_STATUS received"
                )
                self._finish(
                    f"not ready to arm after {cfg.preflight_timeout_s:g} s: {why}", failed=True
                )
                self.event(self.reason)
            return self._idle()
        if ph is Phase.ARMING:
            pc = self._arm_cmd
            if self.flavor.mode_before_arm and self.armed:  # mode already set: fly once armed
                self._enter(Phase.OFFBOARD)
            elif self.flavor.mode_before_arm and pc.state is CommandState.ACCEPTED:
                pass  # wait for the HEARTBEAT to show the vehicle armed
            elif pc.state is CommandState.ACCEPTED or self.armed:
                if self.setpoints_sent >= cfg.setpoints_before_offboard:
                    self._mode_cmd = self.cmds.submit(self.flavor.attitude_mode_command())
                    self._enter(Phase.OFFBOARD)
            elif pc.state.done:
                retry = self.flavor.arm_retryable(pc.result) or (pc.state is CommandState.TIMEOUT)
                if retry and t - self.phase_t0 < cfg.preflight_timeout_s:
                    if t - pc.done_s >= 1.0:
                        self._arm_cmd = self.cmds.submit(self.flavor.arm_command())
                else:
                    why = f": {self._prearm_text}" if self._prearm_text else ""
                    self._finish(f"arming refused ({pc.result_name}){why}", failed=True)
                    self.event(self.reason)
            return self._idle()
        if ph is Phase.OFFBOARD:
            pc = self._mode_cmd
            if pc.state is CommandState.ACCEPTED:
                self.event(f"{self.flavor.name} attitude control mode active: policy in control")
                self.control_t0 = t
                self._enter(Phase.FLYING)
                self.policy.reset(est)
                return self._fly(est)
            if pc.state.done:
                self.exit_code = EXIT_FAILED
                why = f": {self._warning_text}" if self._warning_text else ""
                self.reason = f"mode change refused ({pc.result_name}){why}"
                self.event(f"{self.reason} -> DISARM")
                self._begin_disarm()
            return self._idle()
        if ph is Phase.FLYING:
            return self._fly(est)
        if ph is Phase.LANDING:
            return self._landing(est)
        if ph is Phase.DISARMING:
            return self._disarming(est)
        return self._hold_last()

    def _check_state_source(self, est: Estimate) -> None:
        """A state source that lost its fix in flight (e.g. no marker for seconds) -> LAND."""
        problem = getattr(self.cfg.state_source, "problem", None)
        why = problem(est.time_s) if problem is not None else None
        if why and self.phase is Phase.FLYING:
            self.exit_code = EXIT_FAILED
            self.reason = why
            self._begin_land(why)

    def _hand_over_thrust_model(self) -> None:
        """Tell the policy what the autopilot's thrust means (see ``ThrustModel``), once."""
        configure = getattr(self.policy, "set_thrust_model", None)
        if configure is None:
            return
        model = self.flavor.thrust_model()
        if model is None:
            self.event(
                f"warning: no {self.flavor.HOVER_PARAM} from the autopilot: the policy keeps its "
                "built-in thrust numbers"
            )
            return
        configure(model)
        self.event(f"thrust model: hover {model.hover_norm:g}, dead band {model.idle_norm:g} "
                   f"({model.source})")  # fmt: skip

    def _arming_gate(self, est: Estimate) -> str | None:
        if not getattr(self.cfg.state_source, "ready", True):
            return "state source not ready (no vision fix yet)"
        if est.landed_state != mavlink.MAV_LANDED_STATE_ON_GROUND:
            name = LANDED_NAMES.get(est.landed_state, str(est.landed_state))
            return f"not on the ground (EXTENDED_SYS_STATE landed_state {name})"
        ok, why = prearm_ok(self.sys_status)
        if not ok:
            return f"{why}: {self._prearm_text}" if self._prearm_text else why
        return self.flavor.preflight_problem()

    def _mode_before_arm(self) -> str | None:
        """ArduPilot: put the vehicle in its attitude-control mode before arming."""
        pc = self._mode_cmd
        if pc is None or pc.state in (CommandState.FAILED, CommandState.TIMEOUT):
            if pc is not None:
                self.event(f"{pc.spec.name} {pc.result_name}: retrying")
            self._mode_cmd = self.cmds.submit(self.flavor.attitude_mode_command())
            self._hb_after_mode_ack = False
            return "setting the attitude-control mode"
        if pc.state is not CommandState.ACCEPTED or not self._hb_after_mode_ack:
            return "waiting for the attitude-control mode"
        if not self.flavor.is_attitude_mode(self.custom_mode):
            return f"vehicle reports mode {self.mode}, not the attitude-control mode"
        return None

    def _fly(self, est: Estimate) -> AttitudeThrust:
        t = est.time_s
        if self._hb_after_mode_ack and not self.flavor.is_attitude_mode(self.custom_mode):
            self.exit_code = EXIT_FAILED
            self.reason = f"vehicle left attitude control mode (now {self.mode})"
            self.event(f"{self.reason}: controller stops commanding, waits for landing")
            self._enter(Phase.LANDING)
            self._land_sent = True  # somebody else is in charge: do not command LAND
            return self._hold_last()
        if not self.armed and self._hb_after_mode_ack:
            self._finish("vehicle disarmed in flight", failed=True)
            self.event(self.reason)
            return self._idle()
        violation = self.safety.envelope_violation(est)
        if violation is None and not self.flavor.thrust_is_raw():
            # e.g. ArduPilot GUID_OPTIONS bit 3 cleared in flight (PARAM_VALUE broadcast):
            # our raw thrust would now be read as a climb-rate demand
            violation = "autopilot no longer reads thrust as raw thrust (GUID_OPTIONS) -> LAND"
        if violation is not None:
            self.exit_code = EXIT_FAILED
            self.reason = violation
            self._begin_land(violation)
            return self._hold_last()
        t_ctl = t - self.control_t0
        if self.cfg.duration_s is not None and t_ctl >= self.cfg.duration_s:
            self._begin_land(f"duration {self.cfg.duration_s:g} s reached")
            return self._hold_last()
        try:
            cmd, signals = self.policy.step(est, t_ctl)
            values = (cmd.roll_rad, cmd.pitch_rad, cmd.yaw_rad, cmd.thrust_norm)
            isfinite = math.isfinite
            if not (isfinite(values[0]) and isfinite(values[1]) and isfinite(values[2])
                    and isfinite(values[3])):  # fmt: skip
                raise ValueError(f"non-finite command {values}")
        except Exception as exc:
            self.exit_code = EXIT_FAILED
            self.reason = f"controller error: {type(exc).__name__}: {exc}"
            traceback.print_exc(file=self.out)
            self._begin_land(self.reason)
            return self._hold_last()
        self._signals = signals
        self._raw_thrust = cmd.thrust_norm
        cmd, notes = self.safety.clamp(cmd)
        for n in notes:
            self.event(n)
        return cmd

    def _landing(self, est: Estimate) -> AttitudeThrust:
        t = est.time_s
        pc = self._land_cmd
        if pc is not None and pc.state in (CommandState.FAILED, CommandState.TIMEOUT):
            if self._land_cmds:
                self._land_cmd = self.cmds.submit(self._land_cmds.pop(0))
            else:
                self.event("LAND refused by the autopilot: retrying")
                self._land_cmds = list(self.flavor.land_commands())
                self._land_cmd = self.cmds.submit(self._land_cmds.pop(0))
        if not self.armed and self._hb_seen_since(self.phase_t0):
            self._finish(self.reason or "landed", failed=False)
            self.event("landed and disarmed")
            return self._hold_last()
        if est.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND and (
            pc is None or pc.state is CommandState.ACCEPTED or self._land_sent
        ):
            self.event("on the ground -> DISARM")
            self._begin_disarm()
            return self._hold_last()
        if t - self.phase_t0 > self.cfg.land_timeout_s:
            self._finish(f"landing not finished within {self.cfg.land_timeout_s:g} s", failed=True)
            self.event(self.reason)
        return self._hold_last()

    def _hb_seen_since(self, t0: float) -> bool:
        return not math.isnan(self.last_hb_vehicle_s) and self.last_hb_vehicle_s >= t0

    def _disarming(self, est: Estimate) -> AttitudeThrust:
        t = est.time_s
        pc = self._disarm_cmd
        if (pc.state is CommandState.ACCEPTED) or (
            not self.armed and self._hb_seen_since(self.phase_t0)
        ):
            self.event("disarmed")
            self._finish(self.reason or "landed and disarmed", failed=False)
            return self._idle()
        if pc.state.done and t - pc.done_s >= 1.0:  # denied (e.g. still settling): retry
            self._disarm_cmd = self.cmds.submit(self.flavor.disarm_command())
        if t - self.phase_t0 > self.cfg.land_timeout_s:
            self._finish(f"disarm not confirmed within {self.cfg.land_timeout_s:g} s", failed=True)
            self.event(self.reason)
        return self._idle()

    def _blind_land(self) -> None:
        """Best effort when supervision is impossible: send LAND a few times, no waiting."""
        if self.conn is None or self.flavor is None or not self.armed:
            return
        try:
            for spec in self.flavor.land_commands()[:1]:
                for i in range(3):
                    send_command(self.conn.mav, self.target_system, self.target_component, spec, i)
        except OSError:
            pass


#: phases in which a POWEROFF HEARTBEAT is not acted on: before the session has a vehicle (a
#: stale one may still be saying goodbye) and after it has ended
_NO_POWEROFF = (Phase.CONNECTING, Phase.DONE)


class _NoVehicleError(RuntimeError):
    """Start-up failure (no heartbeat / no samples): exit 1 with the message."""


class _AbortError(RuntimeError):
    """Interrupted before any vehicle time existed."""


def run_session(config: SessionConfig, policy: Policy, out=None) -> int:
    """Run one flight; print the reason of a start-up failure; return the exit code."""
    session = Session(config, policy, out=out)
    try:
        return session.run()
    except (_NoVehicleError, _AbortError, LinkOpenError, UnsupportedAutopilotError) as exc:
        session.say(f"FAILED: {exc}")
        return EXIT_FAILED
