"""The vehicle's end of the in-memory link (``sitl run --in-process``): a :class:`Link` that
sends and receives whole datagrams through a :class:`~link_protocol.memory_wire.MemoryWire`.

It stands where ``udpout://127.0.0.1:PORT`` stands in a two-process run, with the same
semantics for the one peer it has: every datagram sent goes to the controller, everything the
controller sent is read as datagrams (the server decodes them as UDP datagrams). Reading first
lets the controller handle what it was sent (:attr:`MemoryWire.resume_controller`): that is the
lockstep hand-off, so a poll of this link returns the controller's answer to the burst just sent.
"""

from __future__ import annotations

from harness.mavlink.links import Link
from link_protocol.memory_wire import MemoryWire


class MemoryLink(Link):
    kind = "memory"

    def __init__(self, wire: MemoryWire, url: str = "memory://controller") -> None:
        self.url = url
        self.wire = wire
        self._to_vehicle = wire.to_vehicle

    def fileno(self) -> int:
        """No descriptor: the in-process vehicle never waits in ``select`` (its lockstep waits
        are single polls, :attr:`harness.vehicle.VehicleConfig.synchronous_link`)."""
        return -1

    def filenos(self) -> list[int]:
        return []

    def recv(self) -> list[bytes]:
        wire = self.wire
        if wire.to_controller or (wire.wake_at_s is not None and wire.controller_due()):
            wire.resume_controller()
        q = self._to_vehicle
        if not q:
            return []
        out = list(q)
        q.clear()
        return out

    def send(self, data: bytes) -> None:
        self.wire.send_to_controller(data)

    def close(self) -> None:
        self.wire.vehicle_open = False

    @property
    def description(self) -> str:
        return f"{self.url} (in-process)"
