"""COMMAND_LONG / COMMAND_ACK state machine on vehicle time.

Commands are never awaited: :meth:`CommandManager.submit` queues one, :meth:`CommandManager.due`
returns what must be (re)sent at vehicle time ``t_s`` — the session sends those *before* the step's
setpoint — and :meth:`CommandManager.on_ack` settles them when COMMAND_ACK arrives. Retries and
timeouts are counted in vehicle time, so a paused or sped-up simulation behaves identically.

At most one command per command id is in flight, because COMMAND_ACK only names the command id:
further commands with the same id wait in a FIFO (e.g. one SET_MESSAGE_INTERVAL per stream) and
go out when the previous one is settled; ``submit(..., replace=True)`` instead supersedes what is
queued or in flight for that id (e.g. a new ARM), which then ends as ``SUPERSEDED``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from .connection import mavlink
from .flavor import CommandSpec


class CommandState(Enum):
    QUEUED = "queued"  # not sent yet
    SENT = "sent"  # sent, waiting for ACK
    IN_PROGRESS = "in_progress"  # ACK MAV_RESULT_IN_PROGRESS: no retries, wait for the final ACK
    ACCEPTED = "accepted"
    FAILED = "failed"  # ACK with any other result (denied, unsupported, failed, ...)
    TIMEOUT = "timeout"  # no ACK after all retries
    SUPERSEDED = "superseded"

    @property
    def done(self) -> bool:
        return self not in (CommandState.QUEUED, CommandState.SENT, CommandState.IN_PROGRESS)


RESULT_NAMES = {
    e: v.name.removeprefix("MAV_RESULT_") for e, v in mavlink.enums["MAV_RESULT"].items()
}


@dataclass
class PendingCommand:
    spec: CommandSpec
    state: CommandState = CommandState.QUEUED
    attempts: int = 0
    last_sent_s: float = float("nan")
    result: int | None = None
    done_s: float = float("nan")

    @property
    def result_name(self) -> str:
        if self.result is None:
            return self.state.value
        return RESULT_NAMES.get(self.result, str(self.result))


def send_command(
    mav, target_system: int, target_component: int, spec: CommandSpec, confirmation: int = 0
) -> None:
    """One COMMAND_LONG of ``spec`` on ``mav`` (a pymavlink MAVLink object)."""
    p = spec.params
    mav.command_long_send(
        target_system, target_component, spec.command_id, confirmation,
        p[0], p[1], p[2], p[3], p[4], p[5], p[6],
    )  # fmt: skip


class CommandManager:
    """Tracks outstanding commands; see module docstring.

    ``retry_interval_s`` (vehicle time between attempts) and ``max_attempts`` follow MAVSDK's
    0.5 s and 4 attempts (first + 3 retries); ``in_progress_timeout_s`` bounds a command the
    vehicle answered with IN_PROGRESS.
    """

    def __init__(
        self,
        target_system: int,
        target_component: int,
        retry_interval_s: float = 0.5,
        max_attempts: int = 4,
        in_progress_timeout_s: float = 10.0,
    ) -> None:
        self.target_system = target_system
        self.target_component = target_component
        self.retry_interval_s = retry_interval_s
        self.max_attempts = max_attempts
        self.in_progress_timeout_s = in_progress_timeout_s
        self._outstanding: dict[int, PendingCommand] = {}
        self._waiting: dict[int, list[PendingCommand]] = {}
        self.retries = 0
        self.unmatched_acks = 0

    def submit(self, spec: CommandSpec, replace: bool = True) -> PendingCommand:
        cid = spec.command_id
        pc = PendingCommand(spec)
        if replace:
            for old in [self._outstanding.pop(cid, None), *self._waiting.pop(cid, [])]:
                if old is not None:
                    old.state = CommandState.SUPERSEDED
            self._outstanding[cid] = pc
        elif cid in self._outstanding:
            self._waiting.setdefault(cid, []).append(pc)
        else:
            self._outstanding[cid] = pc
        return pc

    def busy(self) -> bool:
        return bool(self._outstanding)

    def _finish(self, pc: PendingCommand, state: CommandState, t_s: float) -> None:
        pc.state = state
        pc.done_s = t_s
        cid = pc.spec.command_id
        self._outstanding.pop(cid, None)
        queue = self._waiting.get(cid)
        if queue:
            self._outstanding[cid] = queue.pop(0)
            if not queue:
                del self._waiting[cid]

    def due(self, t_s: float) -> list[tuple[PendingCommand, int]]:
        """Commands to send now as (command, confirmation); expires those out of attempts."""
        out = []
        for pc in list(self._outstanding.values()):
            if pc.state is CommandState.QUEUED:
                pc.state = CommandState.SENT
                pc.attempts = 1
                pc.last_sent_s = t_s
                out.append((pc, 0))
            elif pc.state is CommandState.SENT and t_s - pc.last_sent_s >= self.retry_interval_s:
                if pc.attempts >= self.max_attempts:
                    self._finish(pc, CommandState.TIMEOUT, t_s)
                    continue
                pc.attempts += 1
                pc.last_sent_s = t_s
                self.retries += 1
                out.append((pc, pc.attempts - 1))
            elif (
                pc.state is CommandState.IN_PROGRESS
                and t_s - pc.last_sent_s >= self.in_progress_timeout_s
            ):
                self._finish(pc, CommandState.TIMEOUT, t_s)
        return out

    def send_due(self, conn, t_s: float) -> list[PendingCommand]:
        """Send every due command on ``conn`` (a mavutil connection); return what was sent."""
        sent = []
        for pc, confirmation in self.due(t_s):
            send_command(conn.mav, self.target_system, self.target_component, pc.spec, confirmation)
            sent.append(pc)
        return sent

    def on_ack(self, msg, t_s: float) -> PendingCommand | None:
        """Handle a COMMAND_ACK; return the command it settled (or moved to IN_PROGRESS)."""
        pc = self._outstanding.get(int(msg.command))
        if pc is None or pc.state is CommandState.QUEUED:
            self.unmatched_acks += 1
            return None
        res = int(msg.result)
        pc.result = res
        if res == mavlink.MAV_RESULT_IN_PROGRESS:
            pc.state = CommandState.IN_PROGRESS
            pc.last_sent_s = t_s
            return pc
        if res == mavlink.MAV_RESULT_ACCEPTED:
            self._finish(pc, CommandState.ACCEPTED, t_s)
        else:
            self._finish(pc, CommandState.FAILED, t_s)
        return pc
