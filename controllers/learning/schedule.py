"""Phases of a bootstrap run and the learning rate over time (paper V.A).

washout (300 steps: reservoir runs, readout applied, no exploration, no learning) ->
learning (~547 s, exploration on, eta constant or annealed by the learner; optionally the
exploration ramping down over its last part) ->
testing (eta = 0, "learning clamped"; exploration off by default).
"""

from __future__ import annotations

import enum

from .config import HebbianConfig, ScheduleConfig


class LearningPhase(enum.Enum):
    WASHOUT = "washout"
    LEARNING = "learning"
    TESTING = "testing"
    DONE = "done"


class Schedule:
    """Maps a control-step index to a phase, an exploration switch and a learning rate."""

    def __init__(self, config: ScheduleConfig, hebbian: HebbianConfig | None = None) -> None:
        self.config = config
        self.hebbian = hebbian or HebbianConfig()
        self.learn_start = config.washout_steps
        self.test_start = config.washout_steps + config.learning_steps
        testing = config.testing_steps
        self.end = None if testing is None else self.test_start + testing

    def phase(self, step: int) -> LearningPhase:
        if step < self.learn_start:
            return LearningPhase.WASHOUT
        if step < self.test_start:
            return LearningPhase.LEARNING
        if self.end is None or step < self.end:
            return LearningPhase.TESTING
        return LearningPhase.DONE

    def explore(self, step: int) -> bool:
        """Is exploration noise added to the readout at this step?"""
        phase = self.phase(step)
        if phase is LearningPhase.LEARNING:
            return True
        if phase is LearningPhase.WASHOUT:
            return self.config.explore_in_washout
        return self.config.explore_in_testing

    def exploration_scale(self, step: int) -> float:
        """Factor on the exploration sigma at this step: 1 while exploring, falling linearly to
        0 over the last ``exploration_ramp_s`` of learning, 0 when not exploring."""
        if not self.explore(step):
            return 0.0
        ramp = self.config.exploration_ramp_steps
        if ramp == 0 or self.phase(step) is not LearningPhase.LEARNING:
            return 1.0
        left = self.test_start - step  # 1 .. learning steps
        return min(1.0, left / ramp)

    def eta(self, step: int) -> float:
        """The base learning rate eta_0 during learning, 0 (clamped) otherwise. Annealing
        (eta_0 / (1 + t/anneal)) and the weight-norm bound are applied by the learner, which
        counts its own learning steps t, so there is one time base for them."""
        return self.hebbian.eta if self.phase(step) is LearningPhase.LEARNING else 0.0
