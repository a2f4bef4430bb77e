"""An in-memory datagram wire between the vehicle and the controller in one process.

``sitl run --in-process`` and ``sitl sweep`` run both ends of the MAVLink link in one process:
each end hands the other whole datagrams, the same MAVLink 2 bytes a UDP link carries, through
the two queues here. The ends are :class:`harness.mavlink.memory_link.MemoryLink` (the vehicle's,
a :class:`~harness.mavlink.links.Link` like ``udpout://``) and
:class:`controllers.link.memory.MemoryConnection` (the controller's, a pymavlink connection like
``udpin://``); everything above them is the code of the two-process run.

Neither end blocks on the wire. The process's scheduler (:mod:`harness.runner.inprocess`) sets
the two hooks: the vehicle's end calls :attr:`MemoryWire.resume_controller` before it reads (the
controller then handles what it was sent and answers, as the lockstep hand-off orders it), and
the controller's end calls :attr:`MemoryWire.block_controller` where a socket read would wait.
Without a scheduler both hooks do nothing (tests drive the two ends by hand).

Plain Python and the standard library only: both ends import it (see docs/architecture.md).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable


def _nothing() -> None:
    return None


class MemoryWire:
    """Two datagram queues and the scheduler's two hooks (see the module docstring).

    ``wake_at_s``: while the controller waits for input, the ``time.monotonic()`` at which its
    wait would time out on a socket (its wall-clock timeouts still run: link loss after the
    vehicle has gone silent); ``None`` while it runs. ``controller_open``/``vehicle_open``: an
    end that has closed takes nothing more (its datagrams are dropped and counted, as UDP drops
    datagrams to a closed port).
    """

    __slots__ = (
        "block_controller",
        "controller_open",
        "dropped",
        "resume_controller",
        "to_controller",
        "to_vehicle",
        "vehicle_open",
        "wake_at_s",
    )

    def __init__(self) -> None:
        self.to_controller: deque[bytes] = deque()
        self.to_vehicle: deque[bytes] = deque()
        self.controller_open = True
        self.vehicle_open = True
        self.wake_at_s: float | None = None
        self.dropped = 0
        #: called by the vehicle's end before it reads: run the controller on its input
        self.resume_controller: Callable[[], None] = _nothing
        #: called by the controller's end instead of waiting: run the other end meanwhile
        self.block_controller: Callable[[], None] = _nothing

    def controller_due(self) -> bool:
        """Whether the controller has input to handle, or a wait that has timed out."""
        if self.to_controller:
            return True
        wake = self.wake_at_s
        return wake is not None and time.monotonic() >= wake

    def send_to_controller(self, datagram: bytes) -> None:
        if self.controller_open:
            self.to_controller.append(datagram)
        else:
            self.dropped += 1

    def send_to_vehicle(self, datagram: bytes) -> None:
        if self.vehicle_open:
            self.to_vehicle.append(datagram)
        else:
            self.dropped += 1
