"""Ground-truth and MAVLink recordings written by the vehicle process.

Both are flushed at least once per second of simulation time, so a run that is killed loses at
most the last second.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import IO

from harness.dynamics.state import InnerLoopCommand, VehicleState

TRUTH_COLUMNS = (
    "time_s",
    "north_m", "east_m", "down_m", "alt_m",
    "vn_mps", "ve_mps", "vd_mps",
    "an_mps2", "ae_mps2", "ad_mps2",
    "roll_rad", "pitch_rad", "yaw_rad",
    "p_radps", "q_radps", "r_radps",
    "thrust_cmd_norm", "roll_cmd_rad", "pitch_cmd_rad", "yaw_cmd_rad", "yaw_rate_cmd_radps",
    "motor1_norm", "motor2_norm", "motor3_norm", "motor4_norm",
    "thrust_n", "ground_effect_gain", "agl_m", "on_ground",
    "armed", "mode", "offboard_signal", "crashed", "event",
)  # fmt: skip


class _BufferedFile:
    """An open file plus a list of pending pieces, written in one go by :meth:`flush`."""

    _file: IO
    _pending: list
    _empty: str | bytes  # what joins the pieces ("" or b"")

    def flush(self) -> None:
        if self._pending:
            self._file.write(self._empty.join(self._pending))
            self._pending.clear()
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()


#: One truth row: ``time_s`` as repr (exact: event windows compare against it), the other 28
#: numbers to 9 significant digits (nanometres at metres; repr's 17 digits cost 3.5x the time
#: of the whole row and 40 % more bytes), then the flags, mode and events.
_TRUTH_ROW = "%r," + ",".join(["%.9g"] * 28) + ",%d,%d,%s,%d,%d,%s\n"


class TruthRecorder(_BufferedFile):
    """``truth.csv``: one row per control tick, the state *before* the tick's command is applied.

    Rows are buffered and written once per ``flush_every`` ticks (one sim second by default):
    formatting a row costs ~10 us, so the recorder stays off the lockstep loop's critical path.
    """

    def __init__(self, path: Path, flush_every: int = 36) -> None:
        self.path = Path(path)
        self._file: IO[str] = self.path.open("w", encoding="utf-8", newline="")
        self._file.write(",".join(TRUTH_COLUMNS) + "\n")
        self._pending: list[str] = []  # formatted rows
        self._empty = ""
        self._flush_every = max(1, flush_every)
        self._pending_events: list[str] = []

    def mark_event(self, text: str) -> None:
        """Attach an event label (e.g. ``failsafe:land``) to the next recorded row."""
        self._pending_events.append(text.replace(",", ";").replace("\n", " "))

    def record(
        self,
        state: VehicleState,
        command: InnerLoopCommand,
        armed: bool,
        mode: str,
        offboard_signal: bool,
        crashed: bool,
    ) -> None:
        # One .tolist() per vector instead of a numpy scalar per element (this runs every tick)
        p = state.pos_ned_m.tolist()
        event = "|".join(self._pending_events)
        self._pending_events.clear()
        self._pending.append(_TRUTH_ROW % (
            float(state.time_s),
            *p, -p[2],
            *state.vel_ned_mps.tolist(),
            *state.accel_ned_mps2.tolist(),
            *state.euler_rad.tolist(),
            *state.rates_frd_radps.tolist(),
            command.thrust_norm, command.roll_rad, command.pitch_rad,
            command.yaw_rad, command.yaw_rate_radps,
            *state.motor_cmd_norm.tolist(),
            float(state.thrust_n), float(state.ground_effect_gain), float(state.agl_m),
            int(state.on_ground), int(armed), mode, int(offboard_signal), int(crashed), event,
        ))  # fmt: skip
        if len(self._pending) >= self._flush_every:
            self.flush()


class TlogWriter(_BufferedFile):
    """MAVLink telemetry log in the ``.tlog`` format read by pymavlink's ``mavlogdump.py``.

    Each packet is preceded by its timestamp as a big-endian uint64 in microseconds. We stamp with
    *simulation* time so that a lockstep run's tlog is reproducible bit for bit.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._file = self.path.open("wb")
        self._pending: list[bytes] = []  # timestamp, packet, timestamp, packet, ...
        self._empty = b""
        self._pack = struct.Struct(">Q").pack
        # a burst's packets share one timestamp: pack it once per distinct now_s
        self._stamp_s: float | None = None
        self._stamp = b""

    def write(self, now_s: float, packet: bytes) -> None:
        if now_s != self._stamp_s:
            self._stamp_s = now_s
            self._stamp = self._pack(round(now_s * 1e6))
        self._pending.append(self._stamp)
        self._pending.append(packet)
