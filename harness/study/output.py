"""Each run's printed report into its own ``run.log``, also when runs share a process.

``contextlib.redirect_stdout`` swaps the one process-wide ``sys.stdout``. A Dask worker runs
several tasks at once in threads of one process, so two runs redirected there wrote into each
other's logs, and into a log the other run had already closed (``ValueError: I/O operation on
closed file`` ended the run). :func:`routed_to` instead installs, once, a ``sys.stdout`` and
``sys.stderr`` that write each thread's output where that thread asked, and everything else
where it went before.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Iterator
from typing import IO, Any

_install_lock = threading.Lock()


class ThreadRoutedStream:
    """A stand-in for ``sys.stdout``/``sys.stderr``: writes go to the calling thread's target
    (set by :func:`routed_to`), or to ``fallback``, the stream it replaced."""

    def __init__(self, fallback: IO[str]) -> None:
        self.fallback = fallback
        self._local = threading.local()

    def _current(self) -> IO[str]:
        return getattr(self._local, "target", None) or self.fallback

    def write(self, text: str) -> int:
        return self._current().write(text)

    def flush(self) -> None:
        self._current().flush()

    def __getattr__(self, name: str) -> Any:  # encoding, isatty, fileno ... of the target
        return getattr(self._current(), name)

    @contextlib.contextmanager
    def target(self, stream: IO[str]) -> Iterator[None]:
        previous = getattr(self._local, "target", None)
        self._local.target = stream
        try:
            yield
        finally:
            self._local.target = previous


def _router(name: str) -> ThreadRoutedStream:
    with _install_lock:
        current = getattr(sys, name)
        if not isinstance(current, ThreadRoutedStream):
            current = ThreadRoutedStream(current)
            setattr(sys, name, current)
        return current


@contextlib.contextmanager
def routed_to(stream: IO[str]) -> Iterator[None]:
    """This thread's ``print``s, to stdout and to stderr, go to ``stream`` inside the block;
    other threads' output is untouched."""
    out, err = _router("stdout"), _router("stderr")
    with out.target(stream), err.target(stream):
        yield
