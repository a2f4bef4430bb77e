"""Learning re-enabled after the bootstrap: ``fly smp --relearn T_S[:DUR_S]`` windows.

Why: the paper's closing claim is that "the same process can be applied to post-bootstrapping
adaptation of the acquired primitives to changes in the environment". A companion computer does
not see the simulator's events, so when learning comes back is fly's own schedule: a window on
the clock of its learning schedule and ``--halt`` (seconds since fly took control, on the
vehicle's time; in ``sitl run`` ~0.2 s after the scenario's start), open-ended or not. A change
that comes while a window is open (a payload picked up, a weaker motor) is learned through like
the bootstrap's own learning; the controller is never told when it happens.

In a window the primitive explores and learns at ``eta`` with the eta annealing restarted at the
window's start (eta / (1 + t / anneal_steps), t counted from it), so a change does not meet the
bootstrap's ~6x annealed-down rate. A window with an end ramps the exploration down to 0 over
its last ``ramp_s`` seconds while learning goes on (the bootstrap's ramp), then the primitive
flies as its schedule says (clamped after the bootstrap's test has begun).
"""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass

from ..learning.primitive import SensorimotorPrimitive


@dataclass(frozen=True, order=True)
class RelearnWindow:
    start_s: float
    duration_s: float = math.inf

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


def parse_window(text: str) -> tuple[float, float]:
    """``T_S`` (to the end of the flight) or ``T_S:DUR_S`` -> (t_s, duration_s)."""
    t0, sep, dur = str(text).partition(":")
    try:
        start, duration = float(t0), (float(dur) if sep else math.inf)
    except ValueError:
        raise ValueError(f"--relearn {text!r}: expected T_S or T_S:DUR_S (seconds)") from None
    if not (math.isfinite(start) and start >= 0.0 and duration > 0.0):
        raise ValueError(f"--relearn {text!r}: T_S must be >= 0 and DUR_S > 0")
    return start, duration


def check_windows(windows: tuple[tuple[float, float], ...]) -> tuple[RelearnWindow, ...]:
    """The windows in time order; overlapping ones are an error (neither could rule)."""
    out = tuple(sorted(RelearnWindow(float(t), float(d)) for t, d in windows))
    for w in out:
        if not (math.isfinite(w.start_s) and w.start_s >= 0.0 and w.duration_s > 0.0):
            raise ValueError(
                f"relearn window {w.start_s:g}:{w.duration_s:g}: need t_s >= 0 and duration_s > 0"
            )
    for a, b in itertools.pairwise(out):
        if b.start_s < a.end_s:
            raise ValueError(
                f"relearn windows overlap ({a.start_s:g} s + {a.duration_s:g} s and "
                f"{b.start_s:g} s); give them one after the other"
            )
    return out


class Relearning:
    """Sets the primitive's ``adaptation`` override while a window is open, each tick."""

    def __init__(
        self,
        windows: tuple[tuple[float, float], ...],
        eta: float,
        sigma_scale: float,
        ramp_s: float,
    ) -> None:
        self.windows = check_windows(windows)
        self.eta = eta
        self.sigma_scale = sigma_scale
        self.ramp_s = ramp_s
        self._current: RelearnWindow | None = None

    def apply(self, prim: SensorimotorPrimitive, t_s: float) -> None:
        window = next((w for w in self.windows if w.start_s <= t_s < w.end_s), None)
        if window is None:
            if self._current is not None:
                _say(f"[t={t_s:.1f} s] relearning ends: |W_out| = {_norm(prim)}")
                self._current = None
            prim.adaptation = None
            return
        if window is not self._current:
            self._current = window
            prim.learner.n_updates = 0  # the annealing restarts with the window
            _say(f"[t={t_s:.1f} s] relearning (eta {self.eta:.3g}): |W_out| = {_norm(prim)}")
        scale = self.sigma_scale
        ramp_s = min(self.ramp_s, window.duration_s)
        left_s = window.end_s - t_s
        if ramp_s > 0.0 and left_s < ramp_s:
            scale *= left_s / ramp_s
        prim.adaptation = (self.eta, scale)


def _norm(prim: SensorimotorPrimitive) -> str:
    return f"{float((prim.W_out**2).sum()) ** 0.5:.4f}"


def _say(text: str) -> None:
    print(f"fly smp: {text}", file=sys.stderr, flush=True)
