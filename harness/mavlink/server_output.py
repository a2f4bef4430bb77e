"""Output side of :class:`~harness.mavlink.server.VehicleServer`: queued replies, the
per-tick burst (HEARTBEAT on a change, every due stream, LOCAL_POSITION_NED last) packed into
datagrams, the periodic drop report, and the lockstep wait for the setpoint that answers a
burst (busy-poll, then select).

A mixin of ``VehicleServer``; split off so that what goes out, and when the vehicle waits for
the answer, reads in one place.
"""

from __future__ import annotations

import logging
import os
import select
import time

from harness.dynamics.state import VehicleState
from harness.mavlink import telemetry as tm
from harness.mavlink.server_constants import (
    DROP_COUNTERS,
    MAX_DATAGRAM,
    PARAMS_PER_BURST,
    SEV_NOTICE,
)
from harness.sensors.readings import SensorReadings

#: the server's logger (the name it had before the split)
log = logging.getLogger("harness.mavlink.server")


def _split_datagrams(frames: list[bytes]) -> list[bytes]:
    """Frames packed in order into datagrams of at most MAX_DATAGRAM bytes (a frame is never
    split; one bigger than that goes alone)."""
    datagrams = []
    cur: list[bytes] = []
    size = 0
    for f in frames:
        if size + len(f) > MAX_DATAGRAM and cur:
            datagrams.append(b"".join(cur))
            cur, size = [], 0
        cur.append(f)
        size += len(f)
    if cur:
        datagrams.append(b"".join(cur))
    return datagrams


class OutputAndLockstep:
    """Replies, bursts, drop reports and the lockstep wait (mixin of
    :class:`~harness.mavlink.server.VehicleServer`)."""

    # ------------------------------------------------------------------ output
    def _text(self, severity: int, text: str) -> None:
        self._replies.append(self.telemetry.statustext(severity, text))

    def _send(self, frames: list[bytes]) -> None:
        if not frames:
            return
        st = self.stats
        st["tx_packets"] += len(frames)
        if self.tap is not None:
            for f in frames:
                self.tap(f)
        datagram = b"".join(frames)
        # the usual burst fits one datagram; a bigger one is split between frames
        datagrams = [datagram] if len(datagram) <= MAX_DATAGRAM else _split_datagrams(frames)
        for d in datagrams:
            st["tx_bytes"] += len(d)
            for link in self.links:
                link.send(d)

    def _take_replies(self) -> list[bytes]:
        """Queued replies plus the next PARAM_VALUEs of a running parameter list (emptied)."""
        frames = self._replies
        self._replies = []
        for _ in range(min(PARAMS_PER_BURST, len(self._param_queue))):
            frames.append(self._param_value_frame(self._param_queue.popleft()))
        return frames

    def flush(self) -> None:
        """Send queued replies now (outside the tick loop)."""
        self._send(self._take_replies())

    def publish(
        self,
        now_s: float,
        state: VehicleState,
        readings: SensorReadings | None = None,
        crashed: bool = False,
        resend: bool = False,
    ) -> None:
        """Send queued replies, then HEARTBEAT (if due or on a change) and every due stream.

        ``resend=True`` (lockstep start, waiting for a late controller): send queued replies and
        the previous burst's telemetry again, byte for byte, without advancing the schedule.
        """
        self._now_s = now_s
        if resend:
            frames = self._replies
            self._replies = []
            self._send(frames + self._last_burst)
            return
        self._last_state = state
        c = self.commander
        if c.statustexts:
            for sev, text in c.pop_statustexts():
                self._text(sev, text)
        if c.change_seq != self._seen_change_seq:
            self._seen_change_seq = c.change_seq
            self.scheduler.force(tm.HEARTBEAT)
        if now_s >= self._next_report_s:
            self._next_report_s = now_s + self.report_interval_s
            self._report_drops()
        self.telemetry.update_readings(now_s, readings)
        frames = self._take_replies()
        due = self.scheduler.due(now_s)
        burst = self.telemetry.encode(due, now_s, state)
        self._last_burst = burst
        frames.extend(burst)
        self._last_burst_had_clock = bool(due) and due[-1] == tm.LOCAL_POSITION_NED
        if self._last_burst_had_clock:
            self._burst_tb_ms = int(now_s * 1000.0 + 0.5) & 0xFFFFFFFF
            self._answered = False
        self._send(frames)

    def announce_power_off(self) -> None:
        """Send queued replies and a HEARTBEAT now (the run's last frames): after
        :meth:`Commander.power_off` it says MAV_STATE_POWEROFF. Nothing before the first burst."""
        if self._last_state is None or not self.links:
            return
        self._seen_change_seq = self.commander.change_seq
        heartbeat = self.telemetry.encode([tm.HEARTBEAT], self._now_s, self._last_state)
        self._send(self._take_replies() + heartbeat)

    def _report_drops(self) -> None:
        total = sum(self.stats[k] for k in DROP_COUNTERS)
        if total == self._reported_drops:
            return
        self._reported_drops = total
        parts = [f"{k} {self.stats[k]}" for k in DROP_COUNTERS if self.stats[k]]
        line = "mavlink rx dropped: " + ", ".join(parts)
        log.info(line)
        self._text(SEV_NOTICE, line[:50])

    # ------------------------------------------------------------------ lockstep
    def wait_for_setpoint(self, now_s: float, timeout_wall_s: float) -> bool:
        """Block (in select) until a setpoint answers the last burst, or the wall timeout.

        A setpoint answers the burst when its time_boot_ms echoes the burst's; until the peer has
        been seen echoing, any accepted setpoint counts (e.g. MAVSDK). Other input is dispatched
        while waiting. Returns False on timeout.
        """
        self.poll(now_s)
        if self._answered:
            return True
        # Busy-poll first: the answer usually comes within a few hundred microseconds, and
        # blocking would let this CPU halt. On a VM a halted vCPU is slow to wake and comes back
        # with cold caches: spinning measured 1.5-1.8x faster lockstep here. sched_yield keeps
        # the spin harmless when the controller shares our CPU.
        spin_until = time.monotonic() + min(self.spin_wall_s, timeout_wall_s)
        while time.monotonic() < spin_until:
            self.poll(now_s)
            if self._answered:
                return True
            os.sched_yield()
        deadline = time.monotonic() + timeout_wall_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return False
            fds = [fd for link in self.links for fd in link.filenos()]
            try:
                ready, _, _ = select.select(fds, [], [], remaining)
            except (OSError, ValueError):
                ready = fds
                time.sleep(min(remaining, 0.001))
            if ready:
                self.poll(now_s)
                if self._answered:
                    return True

    def mark_answered(self) -> None:
        """Lockstep: count the last burst as answered (a simulated link fault withheld or
        dropped the exchange, so no answer can come)."""
        self._answered = True

    def clock_stream_pending(self) -> bool:
        """LOCAL_POSITION_NED (the lockstep clock) is now scheduled but was not in the last
        burst: an autopilot that streams only on request (ArduPilot) was just asked for it."""
        return (
            not self._last_burst_had_clock
            and self.scheduler.intervals.get(tm.LOCAL_POSITION_NED) is not None
        )

    def setpoints_received(self) -> int:
        """Accepted setpoints (SET_ATTITUDE_TARGET + MANUAL_CONTROL) since start."""
        return self.stats["setpoints"]
