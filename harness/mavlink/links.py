"""Byte links for the MAVLink endpoint: UDP, TCP and serial on raw non-blocking file descriptors.

Every link has ``fileno()`` (for ``select``), ``recv() -> list[bytes]`` (all pending input, never
blocks), ``send(data)`` (best effort, never blocks, never raises for a missing peer) and
``close()``. Semantics follow MAVSDK/PX4:

- ``UdpOutLink`` (``udpout://host:port``): sends to host:port from an ephemeral local port, accepts
  whatever arrives at that socket and also answers every distinct sender it has heard from (that
  is how MAVSDK / MAVProxy reply to PX4 SITL).
- ``UdpInLink`` (``udpin://host:port``): binds host:port, answers every sender it has heard from.
- ``TcpInLink`` (``tcpin://host:port``): a server; every accepted client gets everything.
- ``TcpOutLink`` (``tcpout://host:port``): a client that (re)connects in the background.
- ``SerialLink`` (``serial:///dev/ttyX:baud``): raw termios, no pyserial needed.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import socket
import time

_MAX_PEERS = 8
_RECV_SIZE = 65535


class Link:
    url: str = ""
    kind: str = ""

    def fileno(self) -> int:  # pragma: no cover - interface
        raise NotImplementedError

    def filenos(self) -> list[int]:
        return [self.fileno()]

    def recv(self) -> list[bytes]:  # pragma: no cover - interface
        raise NotImplementedError

    def send(self, data: bytes) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    @property
    def description(self) -> str:
        return self.url

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.description}>"


class _UdpLink(Link):
    def __init__(self, url: str) -> None:
        self.url = url
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        with contextlib.suppress(OSError):
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.setblocking(False)
        self.peers: list[tuple[str, int]] = []
        self.send_errors = 0
        self._recvfrom = self.sock.recvfrom
        self._sendto = self.sock.sendto
        # poll(0) before recvfrom: an empty socket then costs ~1 us instead of a raised
        # BlockingIOError (~4 us here), which matters in the lockstep busy-poll
        try:
            poller = select.poll()
            poller.register(self.sock.fileno(), select.POLLIN)
            self._pending = poller.poll
        except (AttributeError, OSError):  # no poll(2) on this platform
            self._pending = None

    def fileno(self) -> int:
        return self.sock.fileno()

    def recv(self) -> list[bytes]:
        out = []
        recvfrom = self._recvfrom
        pending = self._pending
        while True:
            if pending is not None and not pending(0):
                return out
            try:
                data, addr = recvfrom(_RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:  # ICMP port unreachable and friends
                return out
            if addr not in self.peers:
                self._add_peer(addr)
            out.append(data)

    def _add_peer(self, addr: tuple[str, int]) -> None:
        if len(self.peers) >= _MAX_PEERS:
            self.peers.pop(0 if not isinstance(self, UdpOutLink) else 1)
        self.peers.append(addr)

    def send(self, data: bytes) -> None:
        sendto = self._sendto
        for addr in self.peers:
            try:
                sendto(data, addr)
            except OSError:
                self.send_errors += 1

    def close(self) -> None:
        self.sock.close()

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()


class UdpInLink(_UdpLink):
    kind = "udpin"

    def __init__(self, host: str, port: int, url: str = "") -> None:
        super().__init__(url or f"udpin://{host}:{port}")
        self.sock.bind((host, port))


class UdpOutLink(_UdpLink):
    kind = "udpout"

    def __init__(self, host: str, port: int, url: str = "", bind_port: int = 0) -> None:
        super().__init__(url or f"udpout://{host}:{port}")
        if host in ("255.255.255.255",) or host.endswith(".255"):
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        self.sock.bind(("0.0.0.0", bind_port))
        self.target = (socket.gethostbyname(host), port)
        self.peers.append(self.target)


class TcpInLink(Link):
    kind = "tcpin"

    def __init__(self, host: str, port: int, url: str = "") -> None:
        self.url = url or f"tcpin://{host}:{port}"
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, port))
        self.server.listen(4)
        self.server.setblocking(False)
        self.clients: list[socket.socket] = []
        self.send_errors = 0

    def fileno(self) -> int:
        return self.server.fileno()

    def filenos(self) -> list[int]:
        return [self.server.fileno()] + [c.fileno() for c in self.clients]

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.server.accept()
            except (BlockingIOError, InterruptedError, OSError):
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.clients.append(conn)

    def recv(self) -> list[bytes]:
        self._accept()
        out = []
        for c in list(self.clients):
            while True:
                try:
                    data = c.recv(_RECV_SIZE)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    data = b""
                if not data:
                    self._drop(c)
                    break
                out.append(data)
        return out

    def _drop(self, c: socket.socket) -> None:
        with contextlib.suppress(ValueError):
            self.clients.remove(c)
        c.close()

    def send(self, data: bytes) -> None:
        for c in list(self.clients):
            try:
                c.send(data)  # partial sends drop the rest: a slow TCP client loses frames
            except (BlockingIOError, InterruptedError):
                self.send_errors += 1
            except OSError:
                self._drop(c)

    def close(self) -> None:
        for c in self.clients:
            c.close()
        self.clients = []
        self.server.close()

    @property
    def local_address(self) -> tuple[str, int]:
        return self.server.getsockname()


class TcpOutLink(Link):
    kind = "tcpout"
    RETRY_S = 1.0  # wall time between connection attempts

    def __init__(self, host: str, port: int, url: str = "") -> None:
        self.url = url or f"tcpout://{host}:{port}"
        self.addr = (host, port)
        self.sock: socket.socket | None = None
        self.connected = False
        self._next_try = 0.0
        self.send_errors = 0
        self._placeholder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # stable fileno
        self._try_connect()

    def _try_connect(self) -> None:
        now = time.monotonic()
        if now < self._next_try:
            return
        self._next_try = now + self.RETRY_S
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setblocking(False)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        rc = s.connect_ex(self.addr)
        if rc not in (0, errno.EINPROGRESS, errno.EWOULDBLOCK):
            s.close()
            return
        self.sock = s
        self.connected = rc == 0

    def fileno(self) -> int:
        return self.sock.fileno() if self.sock is not None else self._placeholder.fileno()

    def _check(self) -> bool:
        if self.sock is None:
            self._try_connect()
            return False
        if not self.connected:
            err = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err == 0:
                try:
                    self.sock.getpeername()
                    self.connected = True
                except OSError:
                    return False
            else:
                self._reset()
                return False
        return True

    def _reset(self) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock = None
        self.connected = False

    def recv(self) -> list[bytes]:
        if not self._check():
            return []
        out = []
        while True:
            try:
                data = self.sock.recv(_RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                data = b""
            if not data:
                self._reset()
                return out
            out.append(data)

    def send(self, data: bytes) -> None:
        if not self._check():
            return
        try:
            self.sock.send(data)
        except (BlockingIOError, InterruptedError):
            self.send_errors += 1
        except OSError:
            self._reset()

    def close(self) -> None:
        self._reset()
        self._placeholder.close()


class SerialLink(Link):
    kind = "serial"

    def __init__(self, path: str, baud: int = 57600, url: str = "") -> None:
        import termios
        import tty

        self.url = url or f"serial://{path}:{baud}"
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            tty.setraw(self.fd)
            attrs = termios.tcgetattr(self.fd)
            speed = getattr(termios, f"B{baud}", None)
            if speed is None:
                raise ValueError(f"unsupported baud rate {baud}")
            attrs[4] = attrs[5] = speed
            termios.tcsetattr(self.fd, termios.TCSANOW, attrs)
        except Exception:
            os.close(self.fd)
            raise
        self.send_errors = 0

    def fileno(self) -> int:
        return self.fd

    def recv(self) -> list[bytes]:
        out = []
        while True:
            try:
                data = os.read(self.fd, 4096)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out
            if not data:
                return out
            out.append(data)

    def send(self, data: bytes) -> None:
        try:
            os.write(self.fd, data)
        except OSError:
            self.send_errors += 1

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)
