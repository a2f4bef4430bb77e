"""The hover task: where the vehicle should be (the scenario's setpoints) and the reward.

The target is what ``sitl run``'s metrics measure against (:attr:`Scenario.metric_setpoints`:
the ``[[setpoints]]`` plus ``setpoint_offset`` events), its height read as the scenario's
``alt_reference`` says (``agl``: height above ground; ``origin``: up from the start point).

Reward per step, from the observation (what the agent sees), in [0, 1] while flying::

    hover_error_m = |target - position|          (3-D distance to the hover point)
    reward        = 1 - min(hover_error_m / hover_scale_m, 1)

and ``-termination_penalty`` on the step that terminates the episode (a crash, or fly's safety
envelope taking over). Staying alive is never worse than ending the episode, so an agent gains
nothing by crashing early; on the ground 2 m below the target it earns about 0.
"""

from __future__ import annotations

import bisect
import math

from harness.scenario.schema import Scenario

#: the slack of :meth:`SetpointSchedule._index`: a change lands on the tick it was meant for
_T_SLACK_S = 1e-6


class HoverTask:
    """Target lookup and reward of one scenario (see the module docstring)."""

    def __init__(
        self, scenario: Scenario, hover_scale_m: float = 2.0, termination_penalty: float = 10.0
    ) -> None:
        if not (math.isfinite(hover_scale_m) and hover_scale_m > 0):
            raise ValueError(f"hover_scale_m must be a finite number > 0, got {hover_scale_m!r}")
        if not (math.isfinite(termination_penalty) and termination_penalty >= 0):
            raise ValueError(
                f"termination_penalty must be a finite number >= 0, got {termination_penalty!r}"
            )
        sp = scenario.metric_setpoints
        self._t_s = sp.t_s.tolist()
        self._rows = list(zip(sp.alt_m.tolist(), sp.north_m.tolist(), sp.east_m.tolist(),
                              strict=True))  # fmt: skip
        self.agl = scenario.alt_reference == "agl"
        self.hover_scale_m = float(hover_scale_m)
        self.termination_penalty = float(termination_penalty)

    def target(self, t_s: float) -> tuple[float, float, float]:
        """(alt_m, north_m, east_m) in force at ``t_s``."""
        i = bisect.bisect_right(self._t_s, t_s + _T_SLACK_S) - 1
        return self._rows[max(i, 0)]

    def errors(self, estimate, t_s: float) -> tuple[float, float, float]:
        """(err_up_m, err_n_m, err_e_m): target minus the estimate's position."""
        alt_m, north_m, east_m = self.target(t_s)
        pos = estimate.pos_ned_m
        height = estimate.agl_m if self.agl else -float(pos[2])
        return alt_m - height, north_m - float(pos[0]), east_m - float(pos[1])

    def reward(self, errors: tuple[float, float, float], terminated: bool) -> float:
        if terminated:
            return -self.termination_penalty
        return 1.0 - min(math.hypot(*errors) / self.hover_scale_m, 1.0)
