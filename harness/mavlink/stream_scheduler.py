"""Which telemetry streams are due when: the fixed burst order (LOCAL_POSITION_NED, the lockstep
clock, last), the default intervals and :class:`StreamScheduler` (per-message intervals on
simulation time, SET_MESSAGE_INTERVAL semantics, one-shot requests).

Split off :mod:`harness.mavlink.telemetry` (see its docstring for the rate rules): the
scheduler decides what goes out, the encoders only how.
"""

from __future__ import annotations

from harness.mavlink.message_ids import (
    ALTITUDE,
    ATTITUDE,
    ATTITUDE_QUATERNION,
    AUTOPILOT_VERSION,
    BATTERY_STATUS,
    DISTANCE_SENSOR,
    EXTENDED_SYS_STATE,
    GLOBAL_POSITION_INT,
    GPS_RAW_INT,
    HEARTBEAT,
    HIGHRES_IMU,
    HOME_POSITION,
    LOCAL_POSITION_NED,
    ORBIT_EXECUTION_STATUS,
    POSITION_TARGET_GLOBAL_INT,
    POSITION_TARGET_LOCAL_NED,
    SYS_STATUS,
    SYSTEM_TIME,
    VFR_HUD,
)

#: Fixed order of a burst; LOCAL_POSITION_NED is the controller's clock message and goes last.
BURST_ORDER: tuple[int, ...] = (
    HEARTBEAT,
    AUTOPILOT_VERSION,
    SYS_STATUS,
    EXTENDED_SYS_STATE,
    HOME_POSITION,
    SYSTEM_TIME,
    BATTERY_STATUS,
    GPS_RAW_INT,
    GLOBAL_POSITION_INT,
    ALTITUDE,
    VFR_HUD,
    POSITION_TARGET_LOCAL_NED,
    POSITION_TARGET_GLOBAL_INT,
    ORBIT_EXECUTION_STATUS,
    DISTANCE_SENSOR,
    HIGHRES_IMU,
    ATTITUDE_QUATERNION,
    ATTITUDE,
    LOCAL_POSITION_NED,
)

EVERY_TICK = 0.0  # interval meaning "every control tick"

#: Default intervals [s] (None = not streamed, only on request).
DEFAULT_INTERVALS_S: dict[int, float | None] = {
    HEARTBEAT: 1.0,
    AUTOPILOT_VERSION: None,
    SYS_STATUS: 1 / 5,
    EXTENDED_SYS_STATE: 1 / 5,
    HOME_POSITION: 1 / 0.5,
    SYSTEM_TIME: 1.0,
    BATTERY_STATUS: 1 / 0.5,
    GPS_RAW_INT: 1 / 5,
    GLOBAL_POSITION_INT: 1 / 10,
    ALTITUDE: 1 / 10,
    # PX4 onboard rates; the position targets and the orbit status go out only while flown
    VFR_HUD: 1 / 10,
    POSITION_TARGET_LOCAL_NED: 1 / 10,
    POSITION_TARGET_GLOBAL_INT: 1 / 10,
    ORBIT_EXECUTION_STATUS: 1 / 5,
    DISTANCE_SENSOR: 1 / 10,
    HIGHRES_IMU: EVERY_TICK,
    ATTITUDE_QUATERNION: 1 / 10,
    ATTITUDE: EVERY_TICK,
    LOCAL_POSITION_NED: EVERY_TICK,
}
# Only three streams run at the control rate by default: every message per tick costs the
# vehicle ~5 us to encode and every client ~10-15 us to parse with pymavlink, which is most of
# the lockstep budget. Clients ask for more with SET_MESSAGE_INTERVAL, as with PX4.

#: The longest interval MESSAGE_INTERVAL can report (its interval_us is an int32), ~35.8 min
MAX_INTERVAL_US = 2**31 - 1


class StreamScheduler:
    """Per-message intervals on simulation time, plus one-shot requests."""

    def __init__(self, defaults: dict[int, float | None] | None = None) -> None:
        self.defaults = dict(DEFAULT_INTERVALS_S if defaults is None else defaults)
        self.intervals: dict[int, float | None] = dict(self.defaults)
        self._next_due: dict[int, float] = {}
        self._oneshot: set[int] = set()
        self.order = tuple(m for m in BURST_ORDER if m in self.defaults)

    def set_interval_us(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics; False for messages we cannot stream and
        intervals that are not a number in [-1, MAX_INTERVAL_US] (-1 disables, 0 default)."""
        if msg_id not in self.defaults or not (-1.0 <= interval_us <= MAX_INTERVAL_US):
            return False  # (NaN fails the comparison too)
        if interval_us < 0:
            self.intervals[msg_id] = None
        elif interval_us == 0:
            self.intervals[msg_id] = self.defaults[msg_id]
        else:
            self.intervals[msg_id] = interval_us * 1e-6
        self._next_due.pop(msg_id, None)  # due at the next tick
        return True

    def interval_us(self, msg_id: int) -> int:
        """For MESSAGE_INTERVAL: -1 disabled, 0 unsupported, else the interval in us."""
        if msg_id not in self.defaults:
            return 0
        iv = self.intervals[msg_id]
        if iv is None:
            return -1
        return min(max(1, round(iv * 1e6)), MAX_INTERVAL_US)

    def request_once(self, msg_id: int) -> bool:
        if msg_id not in self.defaults:
            return False
        self._oneshot.add(msg_id)
        return True

    def force(self, msg_id: int) -> None:
        """Send ``msg_id`` in the next burst (e.g. HEARTBEAT on arm/mode change)."""
        self._oneshot.add(msg_id)

    def due(self, now_s: float) -> list[int]:
        """Message ids to send at ``now_s``, in burst order (advances the timers)."""
        out = []
        nd = self._next_due
        intervals = self.intervals
        t_lim = now_s + 1e-9
        for m in self.order:
            iv = intervals[m]
            if iv is None:
                continue
            if iv <= 0.0:
                out.append(m)
                continue
            t = nd.get(m)
            if t is None:
                nd[m] = now_s + iv
                out.append(m)
            elif t_lim >= t:
                t += iv
                nd[m] = t if t > now_s else now_s + iv  # fell behind: no catch-up burst
                out.append(m)
        if self._oneshot:
            wanted = set(out) | self._oneshot
            out = [m for m in self.order if m in wanted]
            self._oneshot.clear()
        return out
