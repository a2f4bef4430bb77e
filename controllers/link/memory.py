"""The controller's end of the in-memory link (``sitl run --in-process``): a pymavlink
connection that reads and writes whole datagrams through a
:class:`~link_protocol.memory_wire.MemoryWire` instead of a UDP socket.

It stands where ``udpin://127.0.0.1:PORT`` stands in a two-process run and keeps its semantics:
nothing is sent before the vehicle has been heard from (a udpin socket knows no peer yet), every
datagram the vehicle sent is read whole, in order. :meth:`MemoryConnection.pending` replaces the
socket's ``poll``: where the session would block for input it hands over to the other end
(:attr:`MemoryWire.block_controller`) and returns once it has input or its wait has timed out.

Everything above it (pymavlink's MAVLink object, signing, the datagram decoder, the session) is
the code of the two-process run: :func:`controllers.link.connection.open_connection` sets it up
as it sets up a socket.
"""

from __future__ import annotations

import time

from pymavlink import mavutil

from link_protocol.memory_wire import MemoryWire


class MemoryConnection(mavutil.mavfile):
    """pymavlink connection over a :class:`MemoryWire` (see the module docstring)."""

    def __init__(self, wire: MemoryWire, source_system: int, source_component: int) -> None:
        self.wire = wire
        self._queue = wire.to_controller
        self._heard = False  # udpin: no peer to answer until a datagram came
        mavutil.mavfile.__init__(
            self, None, "memory", source_system=source_system, source_component=source_component
        )

    def pending(self, timeout_ms: float) -> bool:
        """Like ``poll`` on a socket: whether a datagram is waiting, after waiting up to
        ``timeout_ms`` for one (the other end runs meanwhile)."""
        if self._queue:
            return True
        if timeout_ms <= 0:
            return False
        wire = self.wire
        wire.wake_at_s = time.monotonic() + timeout_ms * 1e-3
        try:
            wire.block_controller()
        finally:
            wire.wake_at_s = None
        return bool(self._queue)

    def recv(self, n=None) -> bytes:
        q = self._queue
        if not q:
            return b""
        self._heard = True
        return q.popleft()

    def write(self, buf) -> None:
        if self._heard:
            self.wire.send_to_vehicle(bytes(buf))

    def close(self) -> None:
        self.wire.controller_open = False


class MemoryTransport:
    """What :class:`~controllers.link.session.SessionConfig` ``transport`` takes: opens the
    controller's end of ``wire`` (instead of the ``--connect`` URL)."""

    #: the session decodes whole datagrams, as on UDP
    datagrams = True

    def __init__(self, wire: MemoryWire) -> None:
        self.wire = wire

    def open(self, source_system: int, source_component: int) -> MemoryConnection:
        return MemoryConnection(self.wire, source_system, source_component)

    def __str__(self) -> str:
        return "the in-process vehicle (in-memory MAVLink link)"
