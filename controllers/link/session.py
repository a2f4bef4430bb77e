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
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from link_protocol.datagram import DatagramParser

from ..log import CsvLog
from ..policies.base import AttitudeThrust, Policy
from .commands import CommandManager, PendingCommand
from .connection import (
    DEFAULT_SOURCE_COMPONENT,
    DEFAULT_SOURCE_SYSTEM,
    LinkOpenError,
    SetpointFramer,
    open_connection,
)
from .estimate import Estimate, EstimateBuilder
from .flavor import AutopilotFlavor, CommandSpec, UnsupportedAutopilotError
from .lifecycle import LANDED_NAMES, PhaseMachine
from .phase import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_USAGE,
    LinkLostError,
    Phase,
    _AbortError,
    _NoVehicleError,
)
from .receive import SESSION_MESSAGES, SessionReceiver
from .safety import SafetyLimits, SafetyMonitor
from .setpoints import TYPE_MASK_ATTITUDE_THRUST, SetpointStream
from .urls import DEFAULT_URL, parse_url

#: re-exported: tests, ``controllers.cli`` and tools import these from here
__all__ = [
    "EXIT_FAILED", "EXIT_OK", "EXIT_USAGE", "LANDED_NAMES", "SESSION_MESSAGES",
    "TYPE_MASK_ATTITUDE_THRUST", "LinkLostError", "Phase", "Session", "SessionConfig",
    "open_connection", "run_session",
]  # fmt: skip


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
    # opens the link instead of ``url`` (``open(source_system, source_component)``, datagrams):
    # the in-process run's in-memory link, controllers/link/memory.py
    transport: object | None = None
    # SIGINT/SIGTERM end the session cleanly; off where the caller owns the signals (in-process)
    handle_signals: bool = True
    # the wall clock of the start-up waits and the link-loss timeout (default time.monotonic);
    # the in-process run's does not advance while its caller holds the run paused
    wall_clock: Callable[[], float] | None = None


class Session(SessionReceiver, PhaseMachine, SetpointStream):
    """One flight. ``run()`` returns the exit code (0 ok, 1 failed/aborted)."""

    def __init__(self, config: SessionConfig, policy: Policy, out=None) -> None:
        self.cfg = config
        self._wall = config.wall_clock or time.monotonic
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
        #: the latest estimate (of the last step: what the policy saw, or would have in flight)
        self.estimate: Estimate | None = None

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
        if not self.cfg.handle_signals:
            return old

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
        self.say(f"connecting to {cfg.transport or self.link} ...")
        self.conn = open_connection(
            self.link, cfg.source_system, cfg.source_component, cfg.signing_key,
            transport=cfg.transport,
        )  # fmt: skip
        if cfg.signing_key is not None:
            self.say("MAVLink 2 signing: outgoing messages signed")
        # UDP: whole datagrams, decoded without pymavlink's byte-wise state machine
        udp = self.link.scheme in ("udpin", "udpout")
        if cfg.transport is not None:
            udp = bool(getattr(cfg.transport, "datagrams", False))
        self._parser = DatagramParser(self.conn.mav) if udp else None
        self._parse = self._parser.parse if self._parser else self.conn.mav.parse_buffer
        if hasattr(self.conn, "pending"):  # the in-memory link: its own poll
            self._pending = self.conn.pending
        elif udp and hasattr(select, "poll"):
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

    # ------------------------------------------------------------------ step
    def _step(self, est: Estimate) -> None:
        t = est.time_s
        self.t_s = t
        self.estimate = est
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


def run_session(config: SessionConfig, policy: Policy, out=None, on_session=None) -> int:
    """Run one flight; print the reason of a start-up failure; return the exit code.
    ``on_session(session)`` is called before it runs (the in-process runner reads its state)."""
    session = Session(config, policy, out=out)
    if on_session is not None:
        on_session(session)
    try:
        return session.run()
    except (_NoVehicleError, _AbortError, LinkOpenError, UnsupportedAutopilotError) as exc:
        session.say(f"FAILED: {exc}")
        return EXIT_FAILED
