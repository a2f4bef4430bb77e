"""The vehicle process in lockstep against a real pymavlink controller over UDP.

A tiny altitude P controller (in this test) answers each LOCAL_POSITION_NED; the vehicle must
wait for each answer, so the trajectory is a function of the seed alone.
"""

from __future__ import annotations

import re

import pytest
from mavpeer import Peer, start_vehicle

from harness.vehicle import FREE_RUN_PATIENCE_WALL_S


def fly_climb(
    tmp_path, name: str, seed: int, duration_s: float = 12.0, noise: bool = False,
    silent_after_s: float | None = None, extra: tuple[str, ...] = (),
):  # fmt: skip
    """Arm, offboard, climb towards 1.5 m with a P loop; returns the truth CSV bytes, the
    LOCAL_POSITION_NED samples seen and the vehicle's stderr. ``silent_after_s``: stop
    answering (and reading) after that sim time, as a controller that went away."""
    peer = Peer()
    truth = tmp_path / f"{name}.csv"
    args = ["--clock", "lockstep", "--lockstep-start", "wait", "--seed", str(seed),
            "--duration", str(duration_s), "--truth-csv", str(truth), *extra]  # fmt: skip
    if not noise:
        args.append("--noise-free")
    proc = start_vehicle(peer.port, *args)
    samples = 0
    try:
        for msg in peer.messages(timeout_s=15.0):
            if msg.get_type() != "LOCAL_POSITION_NED":
                continue
            samples += 1
            if msg.time_boot_ms >= duration_s * 1000:
                break  # the last tick: the vehicle stops without waiting for an answer
            peer.answer_climb(msg, samples, target_alt_m=1.5)
            if silent_after_s is not None and msg.time_boot_ms >= silent_after_s * 1000:
                break
    finally:
        proc.wait(timeout=60)
        peer.close()
    err = proc.stderr.read().decode()
    assert proc.returncode == 0, err
    return truth.read_bytes(), samples, err


def altitude_column(csv_bytes: bytes) -> list[float]:
    lines = csv_bytes.decode().splitlines()
    col = lines[0].split(",").index("alt_m")
    return [float(line.split(",")[col]) for line in lines[1:]]


def test_lockstep_answers_every_tick_and_climbs(tmp_path):
    data, samples, _ = fly_climb(tmp_path, "a", seed=1)
    alt = altitude_column(data)
    assert samples == len(alt) == 12 * 36 + 1  # one LOCAL_POSITION_NED per tick, none skipped
    assert max(alt[-36:]) > 1.0  # it flew


def test_same_seed_same_bits_different_seed_differs(tmp_path):
    a, _, _ = fly_climb(tmp_path, "a", seed=3, noise=True)
    b, _, _ = fly_climb(tmp_path, "b", seed=3, noise=True)
    c, _, _ = fly_climb(tmp_path, "c", seed=4, noise=True)
    assert a == b
    assert a != c


@pytest.mark.parametrize("clock", ["lockstep"])
def test_vehicle_never_stalls_without_controller(tmp_path, clock):
    """No controller at all: lockstep free-runs (paced by --speed) and ends on time."""
    peer = Peer()
    truth = tmp_path / "t.csv"
    proc = start_vehicle(peer.port, "--clock", clock, "--speed", "0", "--duration", "3",
                         "--truth-csv", str(truth))  # fmt: skip
    try:
        proc.wait(timeout=30)
    finally:
        peer.close()
    assert proc.returncode == 0
    assert len(truth.read_text().splitlines()) == 3 * 36 + 2


def test_silent_controller_costs_at_most_a_second_of_free_run_waits(tmp_path):
    """The controller answers 2 s of sim, then goes away (as `fly` does after a crash). The
    vehicle times out once, waits up to 1 ms per tick for FREE_RUN_PATIENCE_WALL_S, then only
    polls: the remaining ~4200 ticks must not each wait for it. All truth rows are still written."""
    duration_s = 120.0
    truth, _, err = fly_climb(
        tmp_path, "t", seed=0, duration_s=duration_s, silent_after_s=2.0, extra=("--speed", "0")
    )
    assert len(truth.decode().splitlines()) == round(duration_s * 36) + 2
    m = re.search(r"lockstep timeouts (\d+), free-run waits (\d+)", err)
    assert m, err
    timeouts, waits = int(m.group(1)), int(m.group(2))
    assert timeouts == 1
    # each wait lasts up to 1 ms, so the patience allows at most ~1000 of them
    assert 0 < waits <= FREE_RUN_PATIENCE_WALL_S / 0.001 + 50, waits
