"""The README's list of the commands the vehicle takes is true (issue 22): every MAV_CMD of the
common dialect is sent to a real ``sitl vehicle`` of each flavour, and the commands it answers
with anything but UNSUPPORTED must be exactly the README's list (less the ones it marks "PX4
flavour only" on ArduPilot). DO_REPOSITION goes as MAVSDK sends it (COMMAND_INT, CHANGE_MODE)."""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest
from mavpeer import Peer, start_vehicle
from pymavlink.dialects.v20 import common as mavlink2

ROOT = Path(__file__).resolve().parents[1]
UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED


#: MAV_DO_REPOSITION_FLAGS_CHANGE_MODE: current PX4 answers DO_REPOSITION without it UNSUPPORTED
_REPOSITION = mavlink2.MAV_CMD_DO_REPOSITION


def readme_commands(flavor: str) -> set[str]:
    """The README's command list; a command marked "(PX4 flavour only)" is not ArduPilot's."""
    text = (ROOT / "README.md").read_text()
    start = text.index("- commands (COMMAND_LONG / COMMAND_INT):")
    block = text[start : text.index("\n- also", start)]
    names = set(re.findall(r"`(MAV_CMD_[A-Z0-9_]+)`", block))
    px4_only = set(re.findall(r"`(MAV_CMD_[A-Z0-9_]+)` \(PX4 flavour only\)", block))
    return names if flavor == "px4" else names - px4_only


@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_the_commands_the_vehicle_takes_are_the_readmes(flavor):
    names = mavlink2.enums["MAV_CMD"]
    ids = sorted(k for k in names if k < 60000)  # 60000+: vendor/test ids
    peer = Peer()
    proc = start_vehicle(peer.port, "--flavor", flavor)
    try:
        peer.wait("HEARTBEAT", 20)
        for cid in ids:  # zeros in every param: what a ground station's reserved fields carry
            if cid == _REPOSITION:  # as MAVSDK sends it: COMMAND_INT with the CHANGE_MODE flag
                peer.send(peer.mav.command_int_encode(1, 1, 6, cid, 0, 0, 0, 1, 0, 0, 0, 0, 0))
                continue
            peer.send(peer.mav.command_long_encode(1, 1, cid, 0, 0, 0, 0, 0, 0, 0, 0))
        results: dict[int, int] = {}
        deadline = time.monotonic() + 10
        for msg in peer.messages(1.0):
            if msg.get_type() == "COMMAND_ACK":
                results[msg.command] = msg.result
            if len(results) == len(ids) or time.monotonic() > deadline:
                break
    finally:
        proc.terminate()
        proc.wait(10)
        peer.close()
    assert len(results) == len(ids), f"unanswered: {sorted(set(ids) - set(results))}"
    taken = {names[c].name for c, r in results.items() if r != UNSUPPORTED}
    assert taken == readme_commands(flavor)
