"""Link faults between the vehicle and the controller: latency, jitter, loss, burst outage.

:class:`FaultyLink` wraps one of the vehicle server's links. Everything runs on *simulation*
time and draws from a seeded Generator, so a lockstep run with link faults is deterministic:

- to the vehicle (controller -> vehicle): a datagram that arrives is dropped (loss, outage) or
  held until ``arrival + latency + U(0, jitter)`` sim seconds (release times never decrease, so
  the order is kept). The lockstep wait is told that the controller answered (a datagram that
  carries SET_ATTITUDE_TARGET was seen), so the vehicle keeps stepping instead of timing out.
- to the controller (vehicle -> controller): a datagram is dropped (loss, outage); when it held
  the clock message (LOCAL_POSITION_NED) the controller cannot answer, so the lockstep wait is
  told not to wait for it. Latency is modelled on the return path only (to_vehicle): in a
  lockstep loop a delayed telemetry burst and a delayed setpoint give the controller the same
  round-trip delay.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from harness.mavlink.links import Link

MSG_SET_ATTITUDE_TARGET = 82
MSG_MANUAL_CONTROL = 69
MSG_LOCAL_POSITION_NED = 32


def frame_msg_ids(data: bytes) -> list[int]:
    """Message ids of the MAVLink v1/v2 frames packed back to back in one datagram."""
    ids = []
    i, n = 0, len(data)
    while i + 8 <= n:
        magic = data[i]
        if magic == 0xFD:
            length = data[i + 1]
            if i + 10 > n:
                break
            ids.append(data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16)
            signed = data[i + 2] & 1
            i += 10 + length + 2 + (13 if signed else 0)
        elif magic == 0xFE:
            length = data[i + 1]
            ids.append(data[i + 5])
            i += 6 + length + 2
        else:
            break
    return ids


class LinkFaultState:
    """The fault settings of one direction; the engine changes them when events start/end."""

    __slots__ = ("jitter_s", "latency_s", "loss", "outage")

    def __init__(self) -> None:
        self.latency_s = 0.0
        self.jitter_s = 0.0
        self.loss = 0.0
        self.outage = 0

    @property
    def active(self) -> bool:
        return bool(self.outage) or self.loss > 0 or self.latency_s > 0 or self.jitter_s > 0


class FaultyLink(Link):
    """Wraps a :class:`Link`; pass-through while no fault is active."""

    def __init__(
        self,
        inner: Link,
        now_s: Callable[[], float],
        rng: np.random.Generator,
        on_answer_withheld: Callable[[], None] | None = None,
    ) -> None:
        self.inner = inner
        self.url = inner.url
        self.kind = inner.kind
        self._now = now_s
        self._rng = rng
        self._on_answer = on_answer_withheld or (lambda: None)
        self.to_vehicle = LinkFaultState()
        self.to_controller = LinkFaultState()
        self._held: deque[tuple[float, bytes]] = deque()
        self._last_release_s = -1.0
        #: message ids whose datagrams never reach the vehicle (an RC signal failure)
        self.drop_msg_ids: frozenset[int] = frozenset()
        self.stats = {"dropped_in": 0, "dropped_out": 0, "delayed_in": 0, "dropped_rc": 0}

    # -- Link interface -----------------------------------------------------------------------
    def fileno(self) -> int:
        return self.inner.fileno()

    def filenos(self) -> list[int]:
        return self.inner.filenos()

    @property
    def local_address(self):
        return getattr(self.inner, "local_address", None)

    def recv(self) -> list[bytes]:
        chunks = self.inner.recv()
        if self.drop_msg_ids and chunks:
            chunks = self._drop_ids(chunks)
        f = self.to_vehicle
        if not f.active and not self._held:
            return chunks
        now = self._now()
        out: list[bytes] = []
        for chunk in chunks:
            ids = frame_msg_ids(chunk)
            answer = MSG_SET_ATTITUDE_TARGET in ids or MSG_MANUAL_CONTROL in ids
            if f.outage or (f.loss > 0 and self._rng.random() < f.loss):
                self.stats["dropped_in"] += 1
                if answer:
                    self._on_answer()
                continue
            delay = f.latency_s + (self._rng.uniform(0.0, f.jitter_s) if f.jitter_s > 0 else 0.0)
            if delay > 0 or self._held:
                release = max(now + delay, self._last_release_s)
                self._last_release_s = release
                self._held.append((release, chunk))
                self.stats["delayed_in"] += 1
                if answer:
                    self._on_answer()
            else:
                out.append(chunk)
        while self._held and self._held[0][0] <= now + 1e-9:
            out.append(self._held.popleft()[1])
        return out

    def _drop_ids(self, chunks: list[bytes]) -> list[bytes]:
        kept = []
        for chunk in chunks:
            ids = frame_msg_ids(chunk)
            if self.drop_msg_ids.isdisjoint(ids):
                kept.append(chunk)
                continue
            self.stats["dropped_rc"] += 1
            if MSG_SET_ATTITUDE_TARGET in ids or MSG_MANUAL_CONTROL in ids:
                self._on_answer()
        return kept

    def send(self, data: bytes) -> None:
        f = self.to_controller
        if f.outage or (f.loss > 0 and self._rng.random() < f.loss):
            self.stats["dropped_out"] += 1
            if MSG_LOCAL_POSITION_NED in frame_msg_ids(data):
                self._on_answer()
            return
        self.inner.send(data)

    def close(self) -> None:
        self.inner.close()

    def counters(self) -> dict[str, int]:
        return self.inner.counters()

    @property
    def description(self) -> str:
        return self.inner.description
