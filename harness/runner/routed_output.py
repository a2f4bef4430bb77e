"""Each end of an in-process run prints into its own log, as its process would.

In a two-process run the vehicle's stderr is ``vehicle.log`` and ``fly``'s is
``controller.log``. In one process both ends share ``sys.stdout``/``sys.stderr``; they run as
greenlets, each with its own :mod:`contextvars` context, so a context variable says where the
running end's output goes. :func:`routed_streams` installs, for the run, a ``sys.stdout`` and
``sys.stderr`` that write to the current context's target, or where they wrote before (for
``sitl sweep`` that is its per-thread router, :mod:`harness.study.output`).
"""

from __future__ import annotations

import contextlib
import contextvars
import sys
import threading
from collections.abc import Iterator
from typing import IO, Any

_TARGET: contextvars.ContextVar[IO[str] | None] = contextvars.ContextVar(
    "sitl_output_target", default=None
)


class ContextRoutedStream:
    """A stand-in for ``sys.stdout``/``sys.stderr``: writes go to the current context's target
    (:func:`route_to`), or to ``fallback``, the stream it replaced."""

    def __init__(self, fallback: IO[str]) -> None:
        self.fallback = fallback

    def _current(self) -> IO[str]:
        return _TARGET.get() or self.fallback

    def write(self, text: str) -> int:
        return self._current().write(text)

    def flush(self) -> None:
        self._current().flush()

    def __getattr__(self, name: str) -> Any:  # encoding, isatty, fileno ... of the target
        return getattr(self._current(), name)


def route_to(stream: IO[str] | None) -> None:
    """From now on in this context (this greenlet), ``print`` goes to ``stream``."""
    _TARGET.set(stream)


_LOCK = threading.Lock()
_users = 0  # runs inside routed_streams() now
_saved: tuple[Any, Any] | None = None  # the streams before the first of them


@contextlib.contextmanager
def routed_streams() -> Iterator[None]:
    """While the block runs, ``sys.stdout`` and ``sys.stderr`` follow :func:`route_to`.

    Runs may overlap in one process and end in any order (two Gymnasium envs in a
    ``SyncVectorEnv``, say): the first one in installs the routing streams, the last one out puts
    back what was there before, so no run's output leaks out while another is still open."""
    global _users, _saved
    with _LOCK:
        if _users == 0:
            _saved = sys.stdout, sys.stderr
            if not isinstance(sys.stdout, ContextRoutedStream):
                sys.stdout = ContextRoutedStream(sys.stdout)
            if not isinstance(sys.stderr, ContextRoutedStream):
                sys.stderr = ContextRoutedStream(sys.stderr)
        _users += 1
    try:
        yield
    finally:
        with _LOCK:
            _users -= 1
            if _users == 0 and _saved is not None:
                sys.stdout, sys.stderr = _saved
                _saved = None
