"""Clock: tick arithmetic never drifts, pacing follows the speed factor, bad configs are refused."""

import pytest

from harness.clock import ClockConfig, SimClock


class FakeWall:
    """A settable wall clock: the real one cannot be made to jump deterministically."""

    def __init__(self) -> None:
        self.t = 100.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.slept.append(dt)
        self.t += dt


def test_sim_time_is_exact_after_many_ticks():
    clock = SimClock(ClockConfig(control_hz=36.0))
    for _ in range(36 * 3600):
        clock.advance()
    assert clock.now_s == 3600.0


def test_pacing_sleeps_at_speed_factor():
    wall = FakeWall()
    clock = SimClock(ClockConfig(speed=4.0), wall_clock=wall, sleep=wall.sleep)
    for _ in range(36):
        clock.advance()
        clock.pace()
    assert wall.t - 100.0 == pytest.approx(1.0 / 4.0)


def test_pacing_does_not_burst_after_a_stall():
    wall = FakeWall()
    clock = SimClock(ClockConfig(speed=1.0), wall_clock=wall, sleep=wall.sleep)
    clock.advance()
    wall.t += 5.0  # a 5 s stall
    clock.pace()
    assert clock.max_lag_s == pytest.approx(5.0 - 1 / 36)
    clock.advance()
    clock.pace()
    assert wall.slept and wall.slept[-1] == pytest.approx(1 / 36)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"physics_hz": 100.0, "control_hz": 36.0}, "integer multiple"),
        ({"control_hz": 0.0}, "must be > 0"),
        ({"speed": -1.0}, "speed"),
    ],
)
def test_bad_clock_config_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ClockConfig(**kwargs)
