"""Valid-CRC packets with hostile field values against a real vehicle (issue 17, item 8).

Packets that pass framing and CRC but carry NaN, 1e30, -1, ids beyond their field or
out-of-range enums must never raise in the vehicle; each is refused, counted and answered the
way MAVLink answers it (COMMAND_ACK DENIED/UNSUPPORTED, the PARAM_VALUE echo of the kept value,
MISSION_ACK with an error). The random version of this is tests/test_fuzz_tool.py.
"""

from __future__ import annotations

import math
import time

import pytest
from mavpeer import Peer, start_vehicle, stop_vehicle_counters

NAN, INF = math.nan, math.inf
ACCEPTED, DENIED, UNSUPPORTED = 0, 2, 3
GET_INTERVAL, SET_INTERVAL, REQUEST_MESSAGE = 510, 511, 512
ARM, DO_SET_MODE = 400, 176
LOCAL_POSITION_NED = 32

#: (command, param1..param7, the COMMAND_ACK result)
HOSTILE_COMMANDS = [
    (GET_INTERVAL, (LOCAL_POSITION_NED, 0, 0, 0, 0, 0, 0), ACCEPTED),  # before
    *((GET_INTERVAL, (mid, 0, 0, 0, 0, 0, 0), DENIED) for mid in (70000, -1, 1e30, NAN, INF, 32.5)),
    (SET_INTERVAL, (LOCAL_POSITION_NED, 1e30, 0, 0, 0, 0, 0), DENIED),
    (SET_INTERVAL, (LOCAL_POSITION_NED, NAN, 0, 0, 0, 0, 0), DENIED),
    (SET_INTERVAL, (LOCAL_POSITION_NED, -2, 0, 0, 0, 0, 0), DENIED),
    (SET_INTERVAL, (70000, 1000, 0, 0, 0, 0, 0), DENIED),
    (SET_INTERVAL, (-1, 1000, 0, 0, 0, 0, 0), DENIED),
    (SET_INTERVAL, (NAN, 1000, 0, 0, 0, 0, 0), DENIED),
    (REQUEST_MESSAGE, (2**24, 0, 0, 0, 0, 0, 0), DENIED),
    (REQUEST_MESSAGE, (-INF, 0, 0, 0, 0, 0, 0), DENIED),
    (ARM, (7, 0, 0, 0, 0, 0, 0), DENIED),  # param1 is 0 or 1
    (DO_SET_MODE, (1, 1e30, 1e30, 0, 0, 0, 0), DENIED),  # no such PX4 mode
    (65535, (0, 0, 0, 0, 0, 0, 0), UNSUPPORTED),  # not a MAV_CMD
    # still served after all that
    (GET_INTERVAL, (LOCAL_POSITION_NED, 0, 0, 0, 0, 0, 0), ACCEPTED),
    (SET_INTERVAL, (LOCAL_POSITION_NED, 100_000, 0, 0, 0, 0, 0), ACCEPTED),
]


def _ack(peer: Peer, command: int, seen: list | None = None):
    """The COMMAND_ACK for ``command``; what came before it (e.g. its MESSAGE_INTERVAL, queued
    ahead of the ACK in the same burst) goes into ``seen``."""
    deadline = time.monotonic() + 5.0
    for msg in peer.messages(5.0):
        if msg.get_type() == "COMMAND_ACK" and msg.command == command:
            return msg
        if seen is not None:
            seen.append(msg)
        if time.monotonic() > deadline:
            break
    raise AssertionError(f"no COMMAND_ACK for {command} within 5 s")


def test_hostile_field_values_are_refused_counted_and_answered():
    peer = Peer()
    proc = start_vehicle(peer.port, "--speed", "4")
    try:
        peer.wait("HEARTBEAT", timeout_s=60)
        mav = peer.mav
        reported = []  # LOCAL_POSITION_NED's interval, before and after the hostile commands
        for command, params, expected in HOSTILE_COMMANDS:
            peer.send(mav.command_long_encode(1, 1, command, 0, *params))
            seen: list = []
            ack = _ack(peer, command, seen)
            assert ack.result == expected, (command, params, ack.result)
            intervals = [m for m in seen if m.get_type() == "MESSAGE_INTERVAL"]
            if command == GET_INTERVAL and expected == ACCEPTED:
                assert [m.message_id for m in intervals] == [LOCAL_POSITION_NED]
                reported.append(intervals[0].interval_us)
            else:
                assert not intervals
        assert len(reported) == 2 and reported[0] == reported[1]  # the hostile SETs did nothing
        # COMMAND_INT: the same check of param1, whatever the frame does to x and y
        peer.send(
            mav.command_int_encode(1, 1, 0, GET_INTERVAL, 0, 0, 70000, 0, 0, 0, 2**31 - 1, 0, NAN)
        )
        assert _ack(peer, GET_INTERVAL).result == DENIED
        # PARAM_SET of NaN, 1e30, a bytewise INT32 NaN: refused, the kept value echoed
        for name, value, ptype, kept in (
            (b"MPC_XY_P", NAN, 9, 0.95),
            (b"MPC_XY_P", 1e30, 9, 0.95),
            (b"MPC_XY_P", -INF, 9, 0.95),
        ):
            peer.send(mav.param_set_encode(1, 1, name, value, ptype))
            echo = peer.wait("PARAM_VALUE", cond=lambda m, n=name: m.param_id == n.decode())
            assert echo.param_value == pytest.approx(kept)
        # missions: the vehicle stores none
        peer.send(mav.mission_request_list_encode(1, 1, 0))
        assert peer.wait("MISSION_COUNT").count == 0
        for msg, result in (
            (mav.mission_count_encode(1, 1, 65535, 0), 4),  # MAV_MISSION_NO_SPACE
            (mav.mission_count_encode(1, 1, 3, 200), 3),  # no mission type 200: UNSUPPORTED
            (
                mav.mission_item_int_encode(
                    1, 1, 65535, 255, 65535, 2, 1, NAN, INF, -INF, 1e30, 2**31 - 1, -(2**31), NAN
                ),
                13,  # MAV_MISSION_INVALID_SEQUENCE: no upload in progress
            ),
            (mav.mission_request_int_encode(1, 1, 65535, 0), 13),
            (mav.mission_clear_all_encode(1, 1, 255), 0),
        ):
            peer.send(msg)
            assert peer.wait("MISSION_ACK").type == result, msg
        # alive and answering
        peer.send(mav.ping_encode(123, 77, 0, 0))
        peer.wait("PING", cond=lambda m: m.seq == 77)
    finally:
        text, counters = stop_vehicle_counters(proc)
        peer.close()
    assert "Traceback" not in text, text
    assert "handler_errors" not in counters
    assert counters["commands_denied"] >= sum(e == DENIED for *_, e in HOSTILE_COMMANDS) + 1
    assert counters["commands_unsupported"] >= 1
    assert counters["params_rejected"] >= 3
    assert counters["mission_refused"] >= 4
