"""A fork server for a run's two processes: ``python -m harness.cli ...`` and
``python -m controllers.cli ...`` started without paying their imports again for every run.

Why: each run of a sweep starts two Python processes, the vehicle and ``fly``, and each imports
numpy, pymavlink's dialect, JSBSim and our packages before its first tick: ~0.38 s + ~0.26 s
of CPU, about 5 % of a 12 s ``hover_bootstrap`` run. The server imports those modules once and
forks every process from that warm image. Measured side by side
(``benchmarks/bench_study.py --compare-spawn``), a forked run took 17 % less wall time than an
exec'd one: more than the imports, likely because the two processes, which take turns on one
CPU every tick, then share the pages of the modules both use. A forked process is the process
``sitl run`` would exec: the same argv reaches the same ``main()``, in its own session, with
its own environment, working directory and stdio; it talks MAVLink over UDP exactly as before.
Nothing is shared between runs: every child is forked from the server, which itself never runs
anything.

Protocol, over one ``AF_UNIX``/``SOCK_SEQPACKET`` socket pair per server: the client sends one
JSON request ``{"argv": [...], "env": {...}, "cwd": "..."}`` with four file descriptors (the
child's stdin, stdout, stderr, and the write end of a status pipe); the server forks, answers
``{"pid": N}`` (or ``{"error": "..."}``), and once it has reaped the child writes its exit code
to the status pipe (``subprocess.Popen``'s convention: ``-N`` for death by signal N) and closes
it. The server exits when its socket closes, i.e. with the process that started it.

Only argv of the form ``[python, "-m", module, ...]`` with ``module`` in :data:`ENTRY_POINTS`
and the server's own ``python`` can be forked (:meth:`ForkServer.accepts`); the launcher execs
anything else as before.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, Any, NoReturn

#: modules whose ``main(argv) -> int`` a forked process runs, as ``python -m MODULE`` would
ENTRY_POINTS = ("harness.cli", "controllers.cli")
#: what the server imports before it forks: the entry points and what their run paths import
#: lazily (the vehicle's loop and JSBSim; fly's session, policies and learners)
#: (``controllers.link`` first: it sets ``MAVLINK20`` before pymavlink's ``mavutil`` is imported,
#: which reads it once; the vehicle does not use ``mavutil``)
PRELOAD = (
    "controllers.cli",
    "controllers.link.session",
    "controllers.policies",
    "controllers.policies.pid",
    "controllers.policies.smp",
    "controllers.learning.primitive",
    "harness.cli",
    "harness.vehicle",
    "harness.dynamics.fdm",
    "harness.mavlink.server",
    "harness.events.engine",
    "harness.autopilot.ardupilot",
    "aircraft",
    "jsbsim",
    "numpy",
    "numpy.random",  # numpy imports it on first use
    "encodings.idna",  # the UDP links' host names
    "secrets",
)
_MAX_REQUEST = 1 << 20  # bytes: argv and environment of one request


def child_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a run's processes (and of the server that forks them): ``base``
    (default ``os.environ``) with unbuffered output, so that the vehicle's progress lines reach
    the launcher at once, and this checkout first on ``PYTHONPATH``, so that ``-m harness.cli``
    and ``-m controllers.cli`` import from a source checkout too."""
    env = dict(os.environ if base is None else base)
    env["PYTHONUNBUFFERED"] = "1"
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


class ForkServerError(OSError):
    """The server could not be started or could not start a process (an ``OSError``, as
    ``Popen``'s failures are, so that callers handle both alike)."""


class ForkedProcess:
    """The part of :class:`subprocess.Popen`'s interface the launcher uses, for a process forked
    by a :class:`ForkServer` (not our child: its exit code comes through the status pipe).

    ``send_signal`` polls first, as ``Popen`` does, so a process known to have exited is never
    signalled; the server writes the status as soon as it has reaped the child. If the server
    dies first, the status pipe closes empty and the process counts as killed (``-SIGKILL``):
    its real end is then unknowable here.
    """

    def __init__(self, args: list[str], pid: int, status_fd: int, stdout: IO | None) -> None:
        self.args = args
        self.pid = pid
        self.stdout = stdout
        self.returncode: int | None = None
        self._status = status_fd

    def _collect(self) -> None:
        data = b""
        with contextlib.suppress(OSError):
            while chunk := os.read(self._status, 64):
                data += chunk
        os.close(self._status)
        self._status = -1
        try:
            self.returncode = int(data)
        except ValueError:  # the server died before it could reap the child
            self.returncode = -signal.SIGKILL

    def poll(self) -> int | None:
        if self.returncode is None and select.select([self._status], [], [], 0)[0]:
            self._collect()
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            if not select.select([self._status], [], [], timeout)[0]:
                raise subprocess.TimeoutExpired(self.args, timeout)
            self._collect()
        assert self.returncode is not None
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def __del__(self) -> None:
        if getattr(self, "_status", -1) >= 0:
            with contextlib.suppress(OSError):
                os.close(self._status)
        if getattr(self, "stdout", None) is not None:
            with contextlib.suppress(OSError):
                self.stdout.close()


def _fd_of(stream: Any, default: int) -> tuple[int, bool]:
    """(descriptor, whether we opened it) for a Popen-style stdio argument."""
    if stream is None:
        return default, False
    if isinstance(stream, int) and stream < 0 and stream != subprocess.DEVNULL:
        raise ValueError("ForkServer.spawn: PIPE only for stdout, STDOUT only for stderr")
    if stream == subprocess.DEVNULL:
        return os.open(os.devnull, os.O_RDWR), True
    if isinstance(stream, int):
        return stream, False
    return stream.fileno(), False


class ForkServer:
    """Client end: starts the server (``python -m harness.runner.forkserver``) and asks it for
    processes. One per worker process; :func:`shared` hands out this process's own."""

    def __init__(self, python: str = sys.executable, env: dict[str, str] | None = None) -> None:
        self.python = python
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            self._proc = subprocess.Popen(
                [python, "-m", "harness.runner.forkserver", str(theirs.fileno())],
                pass_fds=[theirs.fileno()], stdin=subprocess.DEVNULL, env=child_env(env),
                start_new_session=True,
            )  # fmt: skip
        finally:
            theirs.close()
        self._sock = ours
        self._lock = threading.Lock()  # one request at a time (a Dask worker runs tasks in threads)
        hello = self._receive(timeout_s=60.0)
        if not hello.get("ready"):
            self.close()
            raise ForkServerError(f"fork server did not start: {hello.get('error', hello)}")

    def _receive(self, timeout_s: float) -> dict:
        if not select.select([self._sock], [], [], timeout_s)[0]:
            raise ForkServerError(f"fork server did not answer within {timeout_s:g} s")
        data = self._sock.recv(_MAX_REQUEST)
        if not data:
            raise ForkServerError(f"fork server exited (code {self._proc.poll()})")
        return json.loads(data)

    def accepts(self, argv: list[str]) -> bool:
        """Whether ``argv`` is a ``python -m ENTRY_POINT ...`` this server can fork."""
        return (
            self._proc.poll() is None
            and len(argv) >= 3
            and argv[0] == self.python
            and argv[1] == "-m"
            and argv[2] in ENTRY_POINTS
        )

    def spawn(
        self,
        argv: list[str],
        *,
        env: dict[str, str],
        stdin: Any = subprocess.DEVNULL,
        stdout: Any = None,
        stderr: Any = None,
        text: bool = False,
        cwd: str | None = None,
    ) -> ForkedProcess:
        """Fork ``argv`` (see :meth:`accepts`), with Popen's stdio arguments: ``None``
        (this process's own), ``DEVNULL``, a file or descriptor, ``PIPE`` for stdout (read it
        from ``.stdout``; text with ``text``), ``STDOUT`` for stderr."""
        if not self.accepts(argv):
            raise ForkServerError(f"cannot fork {argv[:3]}: not python -m one of {ENTRY_POINTS}")
        opened: list[int] = []
        pipe_r = status_r = None
        try:
            in_fd, mine = _fd_of(stdin, 0)
            opened += [in_fd] if mine else []
            if stdout == subprocess.PIPE:
                pipe_r, out_fd = os.pipe()
                opened.append(out_fd)
            else:
                out_fd, mine = _fd_of(stdout, 1)
                opened += [out_fd] if mine else []
            if stderr == subprocess.STDOUT:
                err_fd = out_fd
            else:
                err_fd, mine = _fd_of(stderr, 2)
                opened += [err_fd] if mine else []
            status_r, status_w = os.pipe()
            opened.append(status_w)
            request = {"argv": argv, "env": env, "cwd": cwd or os.getcwd()}
            with self._lock:
                socket.send_fds(
                    self._sock, [json.dumps(request).encode()], [in_fd, out_fd, err_fd, status_w]
                )
                reply = self._receive(timeout_s=30.0)
            if "pid" not in reply:
                raise ForkServerError(
                    f"fork server could not start {argv[2]}: {reply.get('error')}"
                )
        except BaseException:
            for fd in (pipe_r, status_r):
                if fd is not None:
                    os.close(fd)
            raise
        finally:
            for fd in opened:
                os.close(fd)
        out = None
        if pipe_r is not None:
            out = (
                open(pipe_r, encoding="utf-8", errors="replace", buffering=1)  # noqa: SIM115
                if text
                else open(pipe_r, "rb")  # noqa: SIM115
            )
        return ForkedProcess(argv, reply["pid"], status_r, out)

    def close(self) -> None:
        """Stop the server (its running children are not touched)."""
        with contextlib.suppress(OSError):
            self._sock.close()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._proc.wait(5.0)
        if self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()


_shared: tuple[int, ForkServer] | None = None
_shared_lock = threading.Lock()


def shared(python: str = sys.executable) -> ForkServer:
    """This process's fork server, started on first use (a process forked from this one, e.g.
    a pool worker, starts its own: a server answers only the process that started it)."""
    global _shared
    with _shared_lock:
        if (
            _shared is None
            or _shared[0] != os.getpid()
            or not _shared[1].accepts([python, "-m", ENTRY_POINTS[0]])
        ):
            if _shared is not None and _shared[0] == os.getpid():
                _shared[1].close()  # dead, or for another python
            _shared = (os.getpid(), ForkServer(python))
        return _shared[1]


# -- server side -------------------------------------------------------------------------------


_PROGRAM_NAMES = {"harness.cli": "sitl", "controllers.cli": "fly"}


def _name_process(argv: list[str]) -> None:
    """Best effort: name the process after its program (``fly smp``, ``sitl vehicle``) for top
    and ``ps -o comm``; its command line (``ps aux``) stays the server's."""
    name = " ".join([_PROGRAM_NAMES.get(argv[2], argv[2]), *argv[3:4]])[:15]
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(15, name.encode(), 0, 0, 0)  # PR_SET_NAME


def _run_child(request: dict, fds: list[int]) -> NoReturn:
    """In the forked child: become the process ``python -m MODULE ARGS`` would be, then run it.

    Its end is the interpreter's own: ``main``'s return value leaves as ``SystemExit`` through
    the server's frames (none of which catches it), so the exit status, an uncaught exception's
    traceback and status 1, death by SIGINT after an unhandled ``KeyboardInterrupt``, atexit
    handlers and the flushing of files still open are those of an exec'd ``python -m``.
    """
    signal.set_wakeup_fd(-1)
    for sig in (signal.SIGCHLD, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    os.setsid()
    for target, fd in enumerate(fds[:3]):
        os.dup2(fd, target)
    for fd in set(fds):
        if fd > 2:
            os.close(fd)
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    argv = request["argv"]
    _name_process(argv)
    module = importlib.import_module(argv[2])
    sys.argv = [module.__file__ or argv[2], *argv[3:]]
    raise SystemExit(module.main(argv[3:]))


def serve(sock: socket.socket) -> int:
    """The server loop (see the module docstring); returns when the client has gone."""
    try:
        for name in PRELOAD:
            importlib.import_module(name)
    except Exception as exc:
        _send(sock, {"ready": False, "error": f"{type(exc).__name__}: {exc}"})
        return 1
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_r, False)
    os.set_blocking(wake_w, False)
    signal.signal(signal.SIGCHLD, lambda *_: None)  # a handler, so that the wakeup fd fires
    signal.set_wakeup_fd(wake_w)
    status: dict[int, int] = {}  # pid -> write end of its status pipe
    _send(sock, {"ready": True, "pid": os.getpid()})
    while True:
        try:
            ready = select.select([sock, wake_r], [], [])[0]
        except InterruptedError:
            continue
        if wake_r in ready:
            with contextlib.suppress(BlockingIOError):
                os.read(wake_r, 4096)
        _reap(status)
        if sock not in ready:
            continue
        try:
            msg, fds, _, _ = socket.recv_fds(sock, _MAX_REQUEST, 4)
        except OSError:
            break
        if not msg:
            break
        if len(fds) != 4:
            for fd in fds:
                os.close(fd)
            _send(sock, {"error": f"expected 4 descriptors, got {len(fds)}"})
            continue
        request = json.loads(msg)
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        try:
            pid = os.fork()
        except OSError as exc:  # e.g. EAGAIN: out of processes
            for fd in fds:
                os.close(fd)
            _send(sock, {"error": f"fork failed: {exc}"})
            continue
        if pid == 0:
            sock.close()
            os.close(wake_r)
            os.close(wake_w)
            for fd in status.values():
                os.close(fd)
            _run_child(request, fds)  # raises SystemExit (or what main raised): never returns
        for fd in fds[:3]:
            os.close(fd)
        status[pid] = fds[3]
        _send(sock, {"pid": pid})
    return 0


def _send(sock: socket.socket, reply: dict) -> None:
    sock.send(json.dumps(reply).encode())


def _reap(status: dict[int, int]) -> None:
    while status:
        try:
            pid, wait_status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        fd = status.pop(pid, None)
        if fd is not None:
            with contextlib.suppress(OSError):
                os.write(fd, str(os.waitstatus_to_exitcode(wait_status)).encode())
            os.close(fd)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not args[0].isdigit():
        print("usage: python -m harness.runner.forkserver SOCKET_FD (started by ForkServer)",
              file=sys.stderr)  # fmt: skip
        return 2
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the client's Ctrl-C is the client's business
    sock = socket.socket(fileno=int(args[0]))
    try:
        return serve(sock)
    finally:
        sock.close()


if __name__ == "__main__":
    sys.exit(main())
