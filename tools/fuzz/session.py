"""One fuzzing session against a real ``sitl vehicle`` process (see :mod:`tools.fuzz`)."""

from __future__ import annotations

import collections
import contextlib
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as dialect

from tools.fuzz.packets import HostilePackets

REPO = Path(__file__).resolve().parents[2]
GCS = (255, 190)  # the fuzzer's own system and component (a ground station)
VEHICLE = (1, 1)

#: commands the vehicle implements (commander and server), drawn often as COMMAND_* ``command``
FOCUS_COMMANDS = (
    dialect.MAV_CMD_NAV_LAND,
    dialect.MAV_CMD_NAV_TAKEOFF,
    dialect.MAV_CMD_DO_SET_MODE,
    dialect.MAV_CMD_COMPONENT_ARM_DISARM,
    dialect.MAV_CMD_INJECT_FAILURE,
    dialect.MAV_CMD_GET_MESSAGE_INTERVAL,
    dialect.MAV_CMD_SET_MESSAGE_INTERVAL,
    dialect.MAV_CMD_REQUEST_MESSAGE,
    dialect.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
)

_PROGRESS = re.compile(r"progress t_s=([0-9.]+)")
_TRACEBACK = "Traceback (most recent call last)"


@dataclass
class FuzzConfig:
    seed: int = 0
    packets: int = 1000
    flavor: str = "px4"
    link: str = "udp"  # or "tcp"
    rate_hz: float = 2000.0  # packets per wall second
    speed: float = 10.0  # the vehicle's pace, x real time (0: as fast as it can)
    baseline_s: float = 2.0  # wall seconds measured without fuzzing first
    min_ratio: float = 0.9  # fuzzed sim/wall below this fraction of the unfuzzed one fails
    startup_timeout_s: float = 60.0


@dataclass
class FuzzReport:
    config: dict
    packets_sent: int = 0
    sent_by_type: dict = field(default_factory=dict)
    answers: dict = field(default_factory=dict)  # message type -> count
    command_results: dict = field(default_factory=dict)  # MAV_RESULT name -> count
    mission_results: dict = field(default_factory=dict)  # MAV_MISSION_RESULT name -> count
    counters: dict = field(default_factory=dict)  # the vehicle's non-zero MAVLink counters
    tracebacks: int = 0
    traceback_text: list = field(default_factory=list)  # the first few, for the report
    exit_code: int | None = None
    alive_after: bool = False  # answered a PING after the fuzzing
    unfuzzed_ratio: float = math.nan  # sim/wall
    fuzzed_ratio: float = math.nan
    fuzz_wall_s: float = 0.0
    failures: list = field(default_factory=list)

    @property
    def ratio(self) -> float:
        return self.fuzzed_ratio / self.unfuzzed_ratio

    @property
    def ok(self) -> bool:
        return not self.failures

    def as_dict(self) -> dict:
        d = asdict(self)
        d["ratio"] = self.ratio
        d["ok"] = self.ok
        return d


class _Lines(threading.Thread):
    """Reads a pipe line by line, keeping each line with its wall arrival time."""

    def __init__(self, pipe) -> None:
        super().__init__(daemon=True)
        self.pipe = pipe
        self.lines: list[tuple[float, str]] = []

    def run(self) -> None:
        for raw in iter(self.pipe.readline, b""):
            self.lines.append((time.monotonic(), raw.decode("utf-8", "replace").rstrip("\n")))


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _VehicleLink:
    """The fuzzer's end: UDP (the vehicle sends to our port) or TCP (we connect to it)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.mav = dialect.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
        self.mav.robust_parsing = True
        self.addr: tuple[str, int] | None = None
        self.port = _free_port(socket.SOCK_DGRAM if kind == "udp" else socket.SOCK_STREAM)
        self.sock: socket.socket | None = None
        if kind == "udp":
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
            self.sock.bind(("127.0.0.1", self.port))
            self.sock.setblocking(False)

    @property
    def vehicle_url(self) -> str:
        scheme = "udpout" if self.kind == "udp" else "tcpin"
        return f"{scheme}://127.0.0.1:{self.port}"

    def connect(self, deadline: float) -> None:
        """UDP: wait for the vehicle's first datagram (its address); TCP: connect."""
        while time.monotonic() < deadline:
            if self.kind == "udp":
                if select.select([self.sock], [], [], 0.1)[0]:
                    _, self.addr = self.sock.recvfrom(65535)
                    return
            else:
                s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                try:
                    s.connect(("127.0.0.1", self.port))
                except OSError:
                    s.close()
                    time.sleep(0.1)
                    continue
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                s.setblocking(False)
                self.sock = s
                return
        raise TimeoutError("the vehicle did not come up")

    def send(self, data: bytes) -> None:
        if self.kind == "udp":
            self.sock.sendto(data, self.addr)
            return
        view = memoryview(data)
        while view:  # a stream: every byte, in order
            try:
                view = view[self.sock.send(view) :]
            except BlockingIOError:
                select.select([], [self.sock], [], 0.1)

    def receive(self) -> list:
        """Every message the vehicle sent that is waiting (never blocks)."""
        out = []
        while True:
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return out
            if not data:
                return out
            out.extend(self.mav.parse_buffer(data) or ())

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()


def _focus(flavor: str) -> tuple[list[int], dict[str, list]]:
    """The message ids the vehicle's server handles and the parameter names it has."""
    from harness.autopilot.commander import Commander
    from harness.autopilot.dialects import conventions_for
    from harness.autopilot.params import ParameterTable
    from harness.mavlink.server import VehicleServer

    conventions = conventions_for(flavor)
    params = ParameterTable.px4_defaults()
    for spec in conventions.extra_params():
        params.add(spec)
    server = VehicleServer([], params, Commander(params, conventions=conventions))
    handled = sorted(server._handlers)  # the dispatch table: every handler gets fuzzed
    server.close()
    return handled, {"command": list(FOCUS_COMMANDS), "param_id": list(params)}


def _ratio(samples: list[tuple[float, float]], start: float, end: float) -> float:
    """sim/wall between the first and the last progress sample inside [start, end]."""
    inside = [(w, s) for w, s in samples if start <= w <= end]
    if len(inside) < 2 or inside[-1][0] <= inside[0][0]:
        return math.nan
    (w0, s0), (w1, s1) = inside[0], inside[-1]
    return (s1 - s0) / (w1 - w0)


def _enum_name(enum: str, value: int) -> str:
    entry = dialect.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else str(value)


def run(cfg: FuzzConfig, log=None) -> FuzzReport:
    """Start a vehicle, measure it, fuzz it, stop it; the report says what happened."""
    say = log or (lambda text: None)
    report = FuzzReport(config=asdict(cfg))
    handled, focus_values = _focus(cfg.flavor)
    gen = HostilePackets(
        np.random.default_rng(cfg.seed),
        focus_ids=handled,
        focus_values=focus_values,
        source=GCS,
        target=VEHICLE,
    )
    link = _VehicleLink(cfg.link)
    cmd = [
        sys.executable, "-m", "harness.cli", "vehicle", "--flavor", cfg.flavor,
        "--mavlink", link.vehicle_url, "--clock", "realtime", "--speed", f"{cfg.speed:g}",
        "--progress", "--seed", str(cfg.seed),
    ]  # fmt: skip
    if cfg.flavor == "ardupilot":
        cmd.append("--no-default-link")  # not tcpin 5760: fuzz sessions may run side by side
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out, err = _Lines(proc.stdout), _Lines(proc.stderr)
    out.start()
    err.start()
    answers: collections.Counter = collections.Counter()
    results: collections.Counter = collections.Counter()
    missions: collections.Counter = collections.Counter()
    sent: collections.Counter = collections.Counter()
    probe_seq = 0xF00D
    alive = False

    def take(msgs) -> None:
        nonlocal alive
        for m in msgs:
            t = m.get_type()
            answers[t] += 1
            if t == "COMMAND_ACK":
                results[_enum_name("MAV_RESULT", m.result)] += 1
            elif t == "MISSION_ACK":
                missions[_enum_name("MAV_MISSION_RESULT", m.type)] += 1
            elif t == "PING" and m.seq == probe_seq and m.target_system == GCS[0]:
                alive = True

    heartbeat = link.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(link.mav)  # a GCS, active
    next_heartbeat = 0.0

    def keep_alive(now: float) -> None:
        nonlocal next_heartbeat
        if now >= next_heartbeat:
            next_heartbeat = now + 1.0
            link.send(heartbeat)

    try:
        # every packet made while the vehicle starts up, none in the measured windows: making
        # them costs ~0.1 ms each, CPU the vehicle would lack while its pace is measured
        packets = [gen.packet() for _ in range(cfg.packets)]
        link.connect(time.monotonic() + cfg.startup_timeout_s)
        say(f"vehicle up ({cfg.flavor}, {cfg.link}, {cfg.speed:g}x real time)")
        # unfuzzed: a ground station that only sends its heartbeat
        t_base = time.monotonic() + 0.5  # after the first progress lines
        t_fuzz = t_base + cfg.baseline_s
        while (now := time.monotonic()) < t_fuzz:
            keep_alive(now)
            take(link.receive())
            time.sleep(0.005)
        answers.clear()
        # fuzzed
        batch_s = 0.005
        per_batch = max(1, round(cfg.rate_hz * batch_s))
        t_next = time.monotonic()
        while report.packets_sent < cfg.packets:
            keep_alive(time.monotonic())
            for _ in range(min(per_batch, cfg.packets - report.packets_sent)):
                msg_id, packet = packets[report.packets_sent]
                link.send(packet)
                sent[dialect.mavlink_map[msg_id].msgname] += 1
                report.packets_sent += 1
            take(link.receive())
            t_next += batch_s
            delay = t_next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if proc.poll() is not None:
                report.failures.append(f"the vehicle exited during fuzzing ({proc.returncode})")
                break
        t_end = time.monotonic()
        report.fuzz_wall_s = t_end - t_fuzz
        # still there? (PING is answered whatever the streams were set to)
        deadline = time.monotonic() + 5.0
        ping = link.mav.ping_encode(int(time.time() * 1e6), probe_seq, 0, 0).pack(link.mav)
        while proc.poll() is None and not alive and time.monotonic() < deadline:
            link.send(ping)
            end = time.monotonic() + 0.2
            while not alive and time.monotonic() < end:
                take(link.receive())
                time.sleep(0.01)
        report.alive_after = alive
    finally:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGINT)
        try:
            report.exit_code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            report.exit_code = proc.wait()
        out.join(5)
        err.join(5)
        link.close()
    samples = [(w, float(m.group(1))) for w, ln in out.lines if (m := _PROGRESS.match(ln))]
    report.unfuzzed_ratio = _ratio(samples, t_base, t_fuzz)
    report.fuzzed_ratio = _ratio(samples, t_fuzz, t_end)
    report.sent_by_type = dict(sent.most_common())
    report.answers = dict(answers.most_common())
    report.command_results = dict(results.most_common())
    report.mission_results = dict(missions.most_common())
    stderr = [ln for _, ln in err.lines]
    for i, ln in enumerate(stderr):
        if ln.startswith(_TRACEBACK):
            report.tracebacks += 1
            if len(report.traceback_text) < 5:
                report.traceback_text.append("\n".join(stderr[max(0, i - 1) : i + 20]))
        if "mavlink counters:" in ln:
            for kv in ln.split("mavlink counters:", 1)[1].split():
                k, _, v = kv.partition("=")
                report.counters[k] = int(v)
    _judge(report, cfg)
    return report


def _judge(report: FuzzReport, cfg: FuzzConfig) -> None:
    f = report.failures
    if report.tracebacks:
        f.append(f"{report.tracebacks} traceback(s) in the vehicle's output")
    if report.counters.get("handler_errors", 0):
        f.append(f"handler_errors {report.counters['handler_errors']}")
    if report.exit_code != 0:
        f.append(f"the vehicle exited with {report.exit_code}")
    if not report.alive_after:
        f.append("no answer to a PING after the fuzzing")
    if not math.isfinite(report.ratio):
        f.append("sim/wall could not be measured (no progress lines)")
    elif report.ratio < cfg.min_ratio:
        f.append(f"sim/wall fell to {report.ratio:.2f} of the unfuzzed run (< {cfg.min_ratio})")


def format_report(r: FuzzReport) -> str:
    c = r.config

    def top(d: dict, n: int = 8) -> str:
        return ", ".join(f"{k} {v}" for k, v in list(d.items())[:n]) or "none"

    lines = [
        f"fuzz: {c['flavor']} over {c['link']}, seed {c['seed']}: {r.packets_sent} packets of "
        f"{len(r.sent_by_type)} message types in {r.fuzz_wall_s:.1f} s wall",
        f"fuzz: vehicle: tracebacks {r.tracebacks}, handler_errors "
        f"{r.counters.get('handler_errors', 0)}, exit {r.exit_code}, "
        f"answers a PING after: {'yes' if r.alive_after else 'NO'}",
        f"fuzz: answers: {top(r.answers)}",
        f"fuzz: COMMAND_ACK results: {top(r.command_results)}; MISSION_ACK: "
        f"{top(r.mission_results)}",
        "fuzz: counters: " + (" ".join(f"{k}={v}" for k, v in r.counters.items()) or "none"),
        f"fuzz: sim/wall: unfuzzed {r.unfuzzed_ratio:.2f}, fuzzed {r.fuzzed_ratio:.2f} "
        f"(ratio {r.ratio:.3f})",
    ]
    lines.extend(r.traceback_text)
    lines.append("fuzz: PASS" if r.ok else "fuzz: FAIL: " + "; ".join(r.failures))
    return "\n".join(lines)
