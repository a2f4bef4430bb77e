"""Byte links for the MAVLink endpoint: UDP, TCP and serial on raw non-blocking file descriptors.

Every link has ``fileno()`` (for ``select``), ``recv() -> list[bytes]`` (all pending input, never
blocks), ``send(data)`` (best effort, never blocks, never raises for a missing peer) and
``close()``. Semantics follow MAVSDK/PX4:

- ``UdpOutLink`` (``udpout://host:port``): sends to host:port from an ephemeral local port, accepts
  whatever arrives at that socket and also answers every distinct sender it has heard from (that
  is how MAVSDK / MAVProxy reply to PX4 SITL).
- ``UdpInLink`` (``udpin://host:port``): binds host:port, answers every sender it has heard from.

  Peers of both UDP links (the table the answers go to): a sender whose datagram began with a
  valid MAVLink frame (dialect message, good CRC; :func:`~harness.mavlink.wire.starts_with_frame`)
  is a *client*; up to ``MAX_PEERS`` clients are kept, and one is replaced by a new client only
  after ``STALE_PEER_S`` wall seconds of silence. Other senders (junk) go to a separate table of
  ``MAX_JUNK_PEERS``, oldest out first, so a flood of junk from many source ports can never push
  a client out. Counters: ``junk_datagrams`` (from senders that are not clients),
  ``junk_peers_evicted`` (junk table full), ``peers_refused`` (a new client while every client
  slot is held by an active one), ``peers_replaced`` (a silent client's slot reused);
  :meth:`Link.counters` returns them.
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

from harness.mavlink.wire import starts_with_frame

MAX_PEERS = 8  # clients (senders of valid MAVLink) answered at once
MAX_JUNK_PEERS = 8  # other senders answered at once, oldest out first
STALE_PEER_S = 5.0  # wall seconds of silence after which a client's slot may go to a new one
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

    def counters(self) -> dict[str, int]:
        """The link's own event counters (e.g. junk senders of a UDP link); none by default."""
        return {}

    @property
    def description(self) -> str:
        return self.url

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.description}>"


class _UdpLink(Link):
    def __init__(self, url: str, reuse_addr: bool = True) -> None:
        self.url = url
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if reuse_addr:  # (off: a second socket cannot bind the port, as PX4's are bound)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        with contextlib.suppress(OSError):
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.setblocking(False)
        #: every address we answer: pinned, clients, then junk senders (rebuilt on changes)
        self.peers: list[tuple[str, int]] = []
        self._pinned: tuple[tuple[str, int], ...] = ()  # the udpout target: always answered
        self._clients: dict[tuple[str, int], float] = {}  # -> wall time last heard
        self._junk: dict[tuple[str, int], None] = {}  # insertion order = age
        self._counters = {
            "junk_datagrams": 0,
            "junk_peers_evicted": 0,
            "peers_refused": 0,
            "peers_replaced": 0,
        }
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
        clients = self._clients
        now = 0.0
        while True:
            if pending is not None and not pending(0):
                return out
            try:
                data, addr = recvfrom(_RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:  # ICMP port unreachable and friends
                return out
            if not now:
                now = time.monotonic()
            if addr in clients:
                clients[addr] = now
            elif addr not in self._pinned:
                self._heard_from_stranger(addr, data, now)
            out.append(data)

    def _heard_from_stranger(self, addr: tuple[str, int], data: bytes, now: float) -> None:
        """A datagram from an address that is not a client (yet): admit it as a client if it
        is MAVLink and a slot is free (or silent for STALE_PEER_S), else keep it as junk."""
        clients, junk, counters = self._clients, self._junk, self._counters
        if starts_with_frame(data):
            if len(clients) >= MAX_PEERS:
                oldest = min(clients, key=clients.__getitem__)
                if now - clients[oldest] < STALE_PEER_S:
                    counters["peers_refused"] += 1
                    self._add_junk(addr)  # still answered, as any other sender
                    return
                del clients[oldest]
                counters["peers_replaced"] += 1
            clients[addr] = now
            junk.pop(addr, None)
            self._rebuild_peers()
            return
        counters["junk_datagrams"] += 1
        if addr not in junk:
            self._add_junk(addr)

    def _add_junk(self, addr: tuple[str, int]) -> None:
        junk = self._junk
        if addr in junk:
            return
        if len(junk) >= MAX_JUNK_PEERS:
            del junk[next(iter(junk))]
            self._counters["junk_peers_evicted"] += 1
        junk[addr] = None
        self._rebuild_peers()

    def _rebuild_peers(self) -> None:
        self.peers = [*self._pinned, *self._clients, *self._junk]

    def counters(self) -> dict[str, int]:
        return dict(self._counters)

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

    def __init__(
        self, host: str, port: int, url: str = "", bind_port: int = 0, exclusive: bool = False
    ) -> None:
        """``bind_port``: the local port (0: any); ``exclusive``: no other socket may share it."""
        super().__init__(url or f"udpout://{host}:{port}", reuse_addr=not exclusive)
        if host in ("255.255.255.255",) or host.endswith(".255"):
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        self.sock.bind(("0.0.0.0", bind_port))
        self.target = (socket.gethostbyname(host), port)
        self._pinned = (self.target,)
        self._rebuild_peers()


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
