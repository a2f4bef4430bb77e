"""``sitl gcs``: a ground station with a centred virtual joystick, the controller of scenarios
whose flight the vehicle's autopilot flies (issue 19): take-off, goto, orbit, RTL, scripted
position setpoints (``[[events]]`` of the mission types, executed by the vehicle).

It does what QGroundControl with a joystick does when nobody touches the sticks: it answers
every LOCAL_POSITION_NED (the lockstep clock) with one neutral MANUAL_CONTROL, which keeps a
lockstep run going and deterministic and has no effect in the autonomous modes, asks an
ArduPilot for the streams it needs (ArduCopter sends nothing unasked) and a PX4 to stop the
every-tick HIGHRES_IMU and ATTITUDE it does not read, and logs what a GCS sees
per tick (``--log``: vehicle time, position, velocity, mode, armed, landed state, the
autopilot's STATUSTEXTs as events). It ends at the vehicle's POWEROFF HEARTBEAT, after
``--duration`` seconds of vehicle time, or on Ctrl-C (exit 0); no HEARTBEAT for
``--link-timeout`` wall seconds is a lost link (exit 1).

Deliberately not ``fly``: ``fly`` is the companion-computer controller that flies attitude
setpoints itself; this is the operator's station watching the autopilot fly.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import signal
import sys
import time
from pathlib import Path

from link_protocol.modes import ARDUCOPTER_MODE_NAMES, PX4_AUTO_SUB_NAMES, PX4_MAIN_NAMES
from link_protocol.urls import UrlError, parse_url

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
_POWEROFF = 7
_ARDUPILOT = 3
#: ArduCopter streams nothing until asked: the lockstep clock every tick, the rest at PX4's rates
_ARDUPILOT_STREAMS_US = {32: 1, 33: 100_000, 245: 200_000, 242: 1_000_000, 30: 100_000}
#: PX4's every-tick sensor and attitude streams, which this GCS does not read (half its work)
_PX4_OFF = {105: -1, 30: -1}
LOG_FIELDS = ("time_s", "north_m", "east_m", "down_m", "vn_mps", "ve_mps", "vd_mps", "mode",
              "armed", "landed_state", "event")  # fmt: skip


def mode_name(autopilot: int, custom_mode: int) -> str:
    if autopilot == _ARDUPILOT:
        return ARDUCOPTER_MODE_NAMES.get(custom_mode, str(custom_mode))
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    name = PX4_MAIN_NAMES.get(main, str(main))
    if name == "AUTO":
        return f"AUTO.{PX4_AUTO_SUB_NAMES.get(sub, sub)}"
    return name + (".ORBIT" if name == "POSCTL" and sub == 1 else "")


def _mavutil_url(url: str) -> str:
    spec = parse_url(url)
    if spec.scheme == "serial":
        return f"{spec.device},{spec.baud}" if spec.baud else spec.device
    scheme = {"udpin": "udpin", "udpout": "udpout", "tcpout": "tcp", "tcpin": "tcpin"}
    return f"{scheme[spec.scheme]}:{spec.host}:{spec.port}"


class GroundStation:
    """The loop (see the module docstring)."""

    def __init__(self, url: str, log: Path | None, duration_s: float | None,
                 link_timeout_wall_s: float, system_id: int) -> None:  # fmt: skip
        self.conn = mavutil.mavlink_connection(
            _mavutil_url(url), source_system=system_id, source_component=190
        )
        self.duration_s = duration_s
        self.link_timeout_wall_s = link_timeout_wall_s
        self.log_file = open(log, "w", newline="") if log else None  # noqa: SIM115
        self.writer = csv.writer(self.log_file) if self.log_file else None
        if self.writer:
            self.writer.writerow(LOG_FIELDS)
        self.autopilot = 0
        self.mode = ""
        self.armed = 0
        self.landed_state = 0
        self.events: list[str] = []
        self.stop = False
        self.rows = 0

    def run(self) -> int:
        last_hb = time.monotonic()
        asked = False
        try:
            while not self.stop:
                m = self.conn.recv_match(blocking=True, timeout=0.5)
                now = time.monotonic()
                if m is None:
                    if now - last_hb > self.link_timeout_wall_s:
                        print(f"sitl gcs: no HEARTBEAT for {self.link_timeout_wall_s:g} s: "
                              "link lost", file=sys.stderr)  # fmt: skip
                        return EXIT_FAILED
                    continue
                kind = m.get_type()
                if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                    last_hb = now
                    self.autopilot = m.autopilot
                    self.mode = mode_name(m.autopilot, m.custom_mode)
                    self.armed = int(bool(m.base_mode & 128))
                    if not asked:
                        streams = _ARDUPILOT_STREAMS_US if m.autopilot == _ARDUPILOT else _PX4_OFF
                        for mid, us in streams.items():
                            self.conn.mav.command_long_send(1, 1, 511, 0, mid, us, 0, 0, 0, 0, 0)
                    asked = True
                    if m.system_status == _POWEROFF:
                        return EXIT_OK
                elif kind == "EXTENDED_SYS_STATE":
                    self.landed_state = m.landed_state
                elif kind == "STATUSTEXT":
                    self.events.append(str(m.text).replace(",", " ").replace(";", " "))
                elif kind == "LOCAL_POSITION_NED":
                    self._tick(m)
                    t = m.time_boot_ms / 1000.0
                    if self.duration_s is not None and t >= self.duration_s:
                        return EXIT_OK
        finally:
            if self.log_file:
                self.log_file.close()
        return EXIT_OK

    def _tick(self, m) -> None:
        """Answer the lockstep clock with centred sticks, log the tick."""
        self.conn.mav.manual_control_send(1, 0, 0, 500, 0, 0)
        if self.writer is None:
            return
        self.writer.writerow((
            f"{m.time_boot_ms / 1000.0:.3f}", repr(m.x), repr(m.y), repr(m.z), repr(m.vx),
            repr(m.vy), repr(m.vz), self.mode, self.armed, self.landed_state,
            ";".join(self.events),
        ))  # fmt: skip
        self.events.clear()
        self.rows += 1
        if self.rows % 36 == 0:
            self.log_file.flush()


def add_gcs_parser(sub) -> None:
    p = sub.add_parser(
        "gcs",
        help="a ground station with centred sticks: the controller of autopilot-flown scenarios",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "--connect",
        default="udpin://0.0.0.0:14550",
        metavar="URL",
        help="vehicle link, MAVSDK syntax (default udpin://0.0.0.0:14550)",
    )
    p.add_argument("--log", type=Path, metavar="FILE.csv", help="one CSV row per tick")
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="end after this much vehicle time (default: the vehicle's end)",
    )
    p.add_argument(
        "--link-timeout",
        type=float,
        default=10.0,
        metavar="WALL_S",
        help="no HEARTBEAT for this long = link lost, exit 1 (default 10)",
    )
    p.add_argument("--system-id", type=int, default=255, metavar="ID",
                   help="our MAVLink system id (default 255, a GCS)")  # fmt: skip
    p.set_defaults(func=gcs_command)


def gcs_command(args: argparse.Namespace) -> int:
    try:
        parse_url(args.connect)
    except UrlError as exc:
        print(f"sitl gcs: --connect: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        print(f"sitl gcs: --duration must be > 0, got {args.duration}", file=sys.stderr)
        return EXIT_USAGE
    gcs = GroundStation(args.connect, args.log, args.duration, args.link_timeout, args.system_id)

    def stop(signum, frame) -> None:
        gcs.stop = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    return gcs.run()
