"""Reading autopilot parameters on vehicle time: PARAM_REQUEST_READ out, PARAM_VALUE in.

Never awaited, like commands (``commands.py``): :meth:`ParamReader.requests` says which names to
ask for at vehicle time ``t_s`` (first ask, then a retry every ``retry_s``), and
:meth:`ParamReader.on_param_value` records the answers. An autopilot says nothing for a name it
does not have (PX4, ArduPilot), so a name is *given up* after ``attempts`` unanswered requests:
required names make the flavour refuse to fly, optional ones fall back to a default.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable

PARAM_RETRY_S = 1.0  # vehicle seconds between PARAM_REQUEST_READ attempts for one name
PARAM_ATTEMPTS = 5

_F32 = struct.Struct("<f")
_I32 = struct.Struct("<i")
_INT_TYPES = frozenset(range(1, 9))  # MAV_PARAM_TYPE_UINT8 .. INT64


def param_name(raw) -> str:
    """PARAM_VALUE.param_id as text (pymavlink may leave it as NUL-padded bytes)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def param_float(msg, bytewise: bool) -> float:
    """PARAM_VALUE.param_value as a number: PX4 packs integer types bytewise into the float
    (the int's four bytes), ArduPilot sends them C-cast."""
    v = float(msg.param_value)
    if bytewise and int(msg.param_type) in _INT_TYPES:
        return float(_I32.unpack(_F32.pack(v))[0])
    return v


class ParamReader:
    """The parameters one flavour reads before arming (see the module docstring)."""

    def __init__(
        self,
        names: Iterable[str],
        bytewise: bool = False,
        retry_s: float = PARAM_RETRY_S,
        attempts: int = PARAM_ATTEMPTS,
    ) -> None:
        self.names = tuple(names)
        self.bytewise = bytewise
        self.retry_s = retry_s
        self.attempts = attempts
        self.values: dict[str, float] = {}
        self._asked: dict[str, tuple[int, float]] = {}  # name -> (requests sent, last t_s)
        self._given_up: set[str] = set()

    def requests(self, t_s: float) -> list[str]:
        """Names to send a PARAM_REQUEST_READ for now (and the names to give up on)."""
        out = []
        for name in self.names:
            if name in self.values or name in self._given_up:
                continue
            n, last = self._asked.get(name, (0, -math.inf))
            if t_s - last < self.retry_s:
                continue
            if n >= self.attempts:  # the last request had its retry interval to be answered
                self._given_up.add(name)
            else:
                self._asked[name] = (n + 1, t_s)
                out.append(name)
        return out

    def request_messages(self, t_s: float, target_system: int, target_component: int) -> list:
        """:meth:`requests` as ``(pymavlink send method, args)`` pairs (for ``outgoing``)."""
        return [
            ("param_request_read_send", (target_system, target_component, name.encode(), -1))
            for name in self.requests(t_s)
        ]

    def on_param_value(self, msg) -> tuple[str, float, bool] | None:
        """Record a PARAM_VALUE of one of our names: ``(name, value, first)``, else None."""
        name = param_name(msg.param_id)
        if name not in self.names:
            return None
        value = param_float(msg, self.bytewise)
        if not math.isfinite(value):
            return None
        first = name not in self.values
        self.values[name] = value
        return name, value, first

    def given_up(self, name: str) -> bool:
        """No answer for ``name`` after every attempt (the autopilot does not have it)."""
        return name in self._given_up and name not in self.values

    def attempts_made(self, name: str) -> int:
        return self._asked.get(name, (0, 0.0))[0]

    def pending(self) -> list[str]:
        """Names neither answered nor given up yet."""
        return [n for n in self.names if n not in self.values and not self.given_up(n)]
