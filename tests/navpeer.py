"""A pymavlink ground station that flies a real ``sitl vehicle`` in lockstep through its
position-controlled modes (issue 19): it answers every LOCAL_POSITION_NED (the lockstep clock)
with one setpoint, a SET_POSITION_TARGET_* in OFFBOARD or a neutral MANUAL_CONTROL otherwise
(what a joystick-less GCS sends; it keeps the lockstep and does nothing in the auto modes), and
sends its queued commands just before that answer, as ``fly`` does. So a flight is a function of
the script and the seed, and runs as fast as the two processes can go.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from mavpeer import Peer, start_vehicle
from pymavlink.dialects.v20 import common as mavlink2

from harness.autopilot.geo import global_to_local, local_to_global

NAN = math.nan
INT32_MAX = 2**31 - 1
#: SET_POSITION_TARGET type masks as MAVSDK sends them
MASK_POSITION = 8 | 16 | 32 | 64 | 128 | 256 | 2048  # x, y, z, yaw
MASK_VELOCITY = 1 | 2 | 4 | 64 | 128 | 256 | 2048  # vx, vy, vz, yaw
MASK_VELOCITY_YAWRATE = 1 | 2 | 4 | 64 | 128 | 256 | 1024  # vx, vy, vz, yaw rate
MASK_POS_VEL = 64 | 128 | 256 | 2048
FRAME_LOCAL_NED, FRAME_BODY_NED, FRAME_GLOBAL_INT, FRAME_GLOBAL_REL = 1, 8, 5, 6


def px4_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


PX4_OFFBOARD = px4_mode(6)
PX4_HOLD = px4_mode(4, 3)
PX4_TAKEOFF = px4_mode(4, 2)
PX4_LAND = px4_mode(4, 6)
PX4_RTL = px4_mode(4, 5)
PX4_ORBIT = px4_mode(3, 1)


class NavPeer(Peer):
    """Peer + lockstep answering, queued commands, the latest message of each type."""

    def __init__(self) -> None:
        super().__init__()
        self.last: dict[str, object] = {}
        self.acks: list[tuple[float, int, int]] = []  # (sim time, command, result)
        self.texts: list[tuple[float, str]] = []
        self.modes: list[tuple[float, int]] = []  # (sim time, custom_mode) on every change
        self.landed_states: list[tuple[float, int]] = []
        self.t_s = 0.0
        self.queue: list = []
        self.setpoint: Callable[[NavPeer, object], object] | None = None
        self.proc = None

    # -- the vehicle --------------------------------------------------------------------------
    def start(self, duration_s: float, *extra: str) -> None:
        self.proc = start_vehicle(
            self.port, "--clock", "lockstep", "--lockstep-start", "wait", "--speed", "0",
            "--noise-free", "--duration", f"{duration_s:g}", *extra,
        )  # fmt: skip

    def stop(self) -> str:
        assert self.proc is not None
        try:
            self.proc.terminate()
            self.proc.wait(timeout=30)
        finally:
            self.close()
        return self.proc.stderr.read().decode()

    # -- sending ------------------------------------------------------------------------------
    def command(self, cid: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.queue.append(self.mav.command_long_encode(1, 1, cid, 0, *p))

    def command_int(self, cid: int, frame: int, p1, p2, p3, p4, x: int, y: int, z: float) -> None:
        self.queue.append(self.mav.command_int_encode(1, 1, frame, cid, 0, 0, p1, p2, p3, p4,
                                                      x, y, z))  # fmt: skip

    def local_target(self, x, y, z, vx=0.0, vy=0.0, vz=0.0, yaw=0.0, yaw_rate=0.0,
                     mask=MASK_POSITION, frame=FRAME_LOCAL_NED):  # fmt: skip
        return self.mav.set_position_target_local_ned_encode(
            int(self.t_s * 1000), 1, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0, yaw, yaw_rate
        )

    def global_target(self, lat, lon, alt, yaw=0.0, frame=FRAME_GLOBAL_INT, mask=MASK_POSITION):
        return self.mav.set_position_target_global_int_encode(
            int(self.t_s * 1000), 1, 1, frame, mask, round(lat * 1e7), round(lon * 1e7),
            alt, 0, 0, 0, 0, 0, 0, yaw, 0,
        )  # fmt: skip

    def neutral_sticks(self):
        return self.mav.manual_control_encode(1, 0, 0, 500, 0, 0)

    # -- running ------------------------------------------------------------------------------
    def run_until(self, done: Callable[[NavPeer], bool], max_sim_s: float, wall_s: float = 120.0):
        """Answer every tick until ``done(self)`` or ``max_sim_s`` more seconds of sim time;
        returns whether ``done`` came true."""
        end = self.t_s + max_sim_s
        deadline = time.monotonic() + wall_s
        for msg in self.messages(timeout_s=10.0):
            kind = msg.get_type()
            self.last[kind] = msg
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                if not self.modes or self.modes[-1][1] != msg.custom_mode:
                    self.modes.append((self.t_s, msg.custom_mode))
            elif kind == "COMMAND_ACK":
                self.acks.append((self.t_s, msg.command, msg.result))
            elif kind == "STATUSTEXT":
                self.texts.append((self.t_s, msg.text))
            elif kind == "EXTENDED_SYS_STATE" and (
                not self.landed_states or self.landed_states[-1][1] != msg.landed_state
            ):
                self.landed_states.append((self.t_s, msg.landed_state))
            if kind != "LOCAL_POSITION_NED":
                continue
            self.t_s = msg.time_boot_ms / 1000.0
            for c in self.queue:
                self.send(c)
            self.queue = []
            sp = self.setpoint(self, msg) if self.setpoint is not None else None
            self.send(sp if sp is not None else self.neutral_sticks())  # answers this tick
            if done(self):
                return True
            if self.t_s >= end or time.monotonic() > deadline:
                return False
        return False

    # -- reading ------------------------------------------------------------------------------
    @property
    def pos(self) -> tuple[float, float, float]:
        m = self.last["LOCAL_POSITION_NED"]
        return m.x, m.y, m.z

    @property
    def mode(self) -> int | None:
        hb = self.last.get("HEARTBEAT")
        return None if hb is None else hb.custom_mode

    @property
    def armed(self) -> bool:
        hb = self.last.get("HEARTBEAT")
        return bool(hb is not None and hb.base_mode & 128)

    def new_ack(self, cid: int, max_sim_s: float = 1.0) -> int | None:
        """Fly on until a COMMAND_ACK for ``cid`` newer than now arrives; its result."""
        n = len(self.acks)
        self.run_until(lambda p: any(c == cid for _, c, _ in p.acks[n:]), max_sim_s)
        return next((r for _, c, r in self.acks[n:] if c == cid), None)

    def ack(self, cid: int) -> int | None:
        """The result of the last COMMAND_ACK for ``cid``."""
        for _, c, r in reversed(self.acks):
            if c == cid:
                return r
        return None

    def here_global(self) -> tuple[float, float, float]:
        g = self.last["GLOBAL_POSITION_INT"]
        return g.lat * 1e-7, g.lon * 1e-7, g.alt * 1e-3

    def global_of(self, north_m: float, east_m: float) -> tuple[float, float]:
        """lat/lon of a local position, from the last GLOBAL_POSITION_INT / LOCAL_POSITION_NED."""
        lat, lon, alt = self.here_global()
        n, e, _ = self.pos
        return local_to_global(north_m, east_m, lat, lon, n, e, alt)

    def local_of(self, lat: float, lon: float) -> tuple[float, float]:
        la, lo, alt = self.here_global()
        n, e, _ = self.pos
        return global_to_local(lat, lon, la, lo, n, e, alt)


MAV_RESULT = {v.name: k for k, v in mavlink2.enums["MAV_RESULT"].items()}
