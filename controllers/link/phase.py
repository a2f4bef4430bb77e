"""The session's phases, exit codes and the errors that end a session early.

Shared by :mod:`.session` and its mixins (:mod:`.receive`, :mod:`.lifecycle`), which all switch
on the phase; kept apart so that none of them imports another for these names.
"""

from __future__ import annotations

from enum import Enum

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


class Phase(Enum):
    CONNECTING = "connecting"
    STARTING = "starting"
    ARMING = "arming"
    OFFBOARD = "offboard"
    FLYING = "flying"
    LANDING = "landing"
    DISARMING = "disarming"
    DONE = "done"


class LinkLostError(RuntimeError):
    pass


class _NoVehicleError(RuntimeError):
    """Start-up failure (no heartbeat / no samples): exit 1 with the message."""


class _AbortError(RuntimeError):
    """Interrupted before any vehicle time existed."""


#: phases in which a POWEROFF HEARTBEAT is not acted on: before the session has a vehicle (a
#: stale one may still be saying goodbye) and after it has ended
_NO_POWEROFF = (Phase.CONNECTING, Phase.DONE)
