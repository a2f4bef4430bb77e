"""Simulation time, and how it relates to wall time.

The vehicle advances in *control ticks* of ``1 / control_hz`` seconds, each made of
``physics_hz / control_hz`` physics steps. Simulation time is ``tick * tick_s``, computed from the
integer tick count so that it never drifts. Everything in the vehicle (timestamps, stream rates,
failsafe timers) runs on it; wall time is used only here:

- ``realtime``: pace the ticks at ``speed`` times wall clock (PX4_SIM_SPEED_FACTOR, ArduPilot
  ``--speedup``); a slow tick is not caught up by bursting, the lag is reported instead.
- ``lockstep``: after publishing tick k the vehicle waits for the controller's setpoint before
  stepping to k+1 (PX4's lockstep). While no controller is engaged (before the first setpoint, or
  after a setpoint failed to arrive within ``lockstep_timeout_wall_s``) the vehicle free-runs, paced
  like ``realtime`` at ``speed`` (``speed = 0``: as fast as possible); it re-engages on the next
  setpoint. It therefore never stalls and never drifts.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import StrEnum


class ClockMode(StrEnum):
    REALTIME = "realtime"
    LOCKSTEP = "lockstep"


class LockstepStart(StrEnum):
    """What a lockstep vehicle does before the first setpoint."""

    FREE_RUN = "free-run"  # like PX4: time runs (paced) until a controller answers
    WAIT = "wait"  # hold tick 0, re-sending it every wall second: deterministic from tick 0


@dataclass(frozen=True, slots=True)
class ClockConfig:
    mode: ClockMode = ClockMode.LOCKSTEP
    speed: float = 1.0
    control_hz: float = 36.0
    physics_hz: float = 360.0
    lockstep_timeout_wall_s: float = 0.5
    lockstep_start: LockstepStart = LockstepStart.FREE_RUN
    #: lockstep: wall seconds to busy-poll for the setpoint before blocking in select. Spinning
    #: saves the wake-up latency when a CPU is idle; when every CPU has work (a sweep with as
    #: many runs as CPUs), the spin takes CPU from the other runs: 0 blocks at once.
    lockstep_spin_wall_s: float = 0.002

    def __post_init__(self) -> None:
        if self.control_hz <= 0 or self.physics_hz <= 0:
            raise ValueError(
                f"control_hz ({self.control_hz}) and physics_hz ({self.physics_hz}) must be > 0"
            )
        ratio = self.physics_hz / self.control_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"physics_hz ({self.physics_hz:g}) must be an integer multiple of control_hz "
                f"({self.control_hz:g}), e.g. 360 and 36"
            )
        if self.speed < 0:
            raise ValueError(f"speed must be >= 0 (0 = as fast as possible), got {self.speed}")
        if self.lockstep_timeout_wall_s <= 0:
            raise ValueError("lockstep_timeout_wall_s must be > 0")
        if not self.lockstep_spin_wall_s >= 0:
            raise ValueError(f"lockstep_spin_wall_s must be >= 0, got {self.lockstep_spin_wall_s}")

    @property
    def steps_per_tick(self) -> int:
        return round(self.physics_hz / self.control_hz)

    @property
    def tick_s(self) -> float:
        return 1.0 / self.control_hz


class SimClock:
    """Integer tick counter -> simulation time, plus wall-clock pacing for free-running phases."""

    def __init__(self, config: ClockConfig, wall_clock=time.monotonic, sleep=time.sleep) -> None:
        self.config = config
        self.tick = 0
        self._tick_s = config.tick_s  # the config is frozen; now_s is read many times per tick
        self._wall = wall_clock
        self._sleep = sleep
        self._pace_origin_wall_s = wall_clock()
        self._pace_origin_sim_s = 0.0
        self.max_lag_s = 0.0

    @property
    def now_s(self) -> float:
        return self.tick * self._tick_s

    def advance(self) -> float:
        self.tick += 1
        return self.now_s

    def restart_pacing(self) -> None:
        """Anchor pacing at the current instant (after lockstep disengages or a long stall)."""
        self._pace_origin_wall_s = self._wall()
        self._pace_origin_sim_s = self.now_s

    def pace(self) -> None:
        """Sleep until wall time catches up with ``now_s / speed``; record the lag if behind."""
        speed = self.config.speed
        if speed <= 0:
            return
        target = self._pace_origin_wall_s + (self.now_s - self._pace_origin_sim_s) / speed
        delay = target - self._wall()
        if delay > 0:
            self._sleep(delay)
        else:
            lag = -delay * speed
            self.max_lag_s = max(self.max_lag_s, lag)
            if lag > 1.0:  # more than a second behind: re-anchor rather than burst to catch up
                self.restart_pacing()
