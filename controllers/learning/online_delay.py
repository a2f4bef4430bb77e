"""The delay T found online: cross-correlation of the exploration noise with the sensed response.

The bump (:mod:`.delay`) measures T once, before learning. The paper names "autonomous
determination of the inherent temporal delay" as future work; a delay that changes in flight
(a slower link, a loaded companion computer) leaves the EH rule crediting the wrong actions.
While the learner explores it already excites the plant with white noise nu_t that it knows
exactly and that no state feedback shaped, so the correlation of nu_t with the response
a_{t+k} (vertical acceleration) is, up to scale, the plant's impulse response at lag k: its
argmax is T, with no extra excitation and nothing else assumed.

Sliding window: exponentially weighted sums with forgetting factor lambda = 1 - 1 / window
steps (an effective sample size of (1 + lambda) / (1 - lambda)), updated in O(max_lag) per
step. Every ``every`` steps the estimate is read: the lag of the largest (signed) correlation,
as the bump's rule, adopted when that peak is significant (the bump's z / sqrt(n) test on the
effective sample size), beats the correlation at the current T by sqrt(2) times that margin
(the noise of a difference), and has been the argmax for ``confirm`` readings in a row, so
neither one noisy reading nor a near tie between two lags flips T. Steps without exploration
(washout, test, the end of a ramp) add nothing: the window holds what the last excitation
showed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OnlineDelayConfig:
    window_s: float = 20.0
    """Time constant of the sliding window [s of exploring]. 20 s at 36 Hz: ~1440 effective
    samples, a noise floor of ~3 / sqrt(1440) = 0.08 on the correlation."""
    max_lag: int = 10
    """Lags tried: 1..max_lag control steps (the bump's range)."""
    every_steps: int = 36
    """Steps between two readings of the estimate (1 s at 36 Hz)."""
    confirm: int = 3
    """Readings in a row a new argmax must win before T changes."""
    z: float = 3.0
    """Significance: the peak must exceed z / sqrt(effective samples)."""
    control_hz: float = 36.0

    def __post_init__(self) -> None:
        if not (self.window_s > 0.0 and math.isfinite(self.window_s)):
            raise ValueError(f"online delay window must be > 0 s, got {self.window_s!r}")
        if self.max_lag < 1 or self.every_steps < 1 or self.confirm < 1:
            raise ValueError("online delay: max_lag, every_steps and confirm must be >= 1")
        if not self.z >= 0.0:
            raise ValueError(f"online delay: z must be >= 0, got {self.z!r}")


class OnlineDelayEstimator:
    """Push (response_t, nu_t) once per control step; ``lag`` is the current T."""

    def __init__(self, config: OnlineDelayConfig, initial_lag: int) -> None:
        self.config = c = config
        if not 1 <= initial_lag <= c.max_lag:
            raise ValueError(f"initial delay {initial_lag} outside 1..{c.max_lag}")
        self.lag = initial_lag
        self._lambda = 1.0 - 1.0 / (c.window_s * c.control_hz)
        self._nu_past = np.zeros(c.max_lag)  # nu_{t-1} .. nu_{t-max_lag}
        self._n_past = 0  # how many of them are real
        self._s_cross = np.zeros(c.max_lag)  # sum w nu_{t-k} a_t, per lag k
        self._s_nu = np.zeros(c.max_lag)  # sum w nu_{t-k} (the pairs' own nu sums)
        self._s_nu2 = np.zeros(c.max_lag)
        self._s_a = 0.0
        self._s_a2 = 0.0
        self._s_w = 0.0
        self._s_w2 = 0.0
        self._steps = 0
        self._candidate = initial_lag
        self._wins = 0
        self.correlations = np.full(c.max_lag, np.nan)
        """The correlation at lags 1..max_lag at the last reading."""
        self.changes: list[tuple[int, int]] = []
        """(step, new T) of every change."""

    def push(self, response: float, nu: float, exploring: bool) -> bool:
        """One step: the response observed now (before this step's command), then the noise
        ``nu`` in the command sent now. Returns True when T changed at this step."""
        c = self.config
        changed = False
        if exploring and self._n_past == c.max_lag:
            lam = self._lambda
            past = self._nu_past
            self._s_cross *= lam
            self._s_cross += past * response
            self._s_nu *= lam
            self._s_nu += past
            self._s_nu2 *= lam
            self._s_nu2 += past * past
            self._s_a = lam * self._s_a + response
            self._s_a2 = lam * self._s_a2 + response * response
            self._s_w = lam * self._s_w + 1.0
            self._s_w2 = lam * lam * self._s_w2 + 1.0
            self._steps += 1
            if self._steps % c.every_steps == 0:
                changed = self._read()
        if exploring:
            self._nu_past[1:] = self._nu_past[:-1]
            self._nu_past[0] = nu
            self._n_past = min(self._n_past + 1, c.max_lag)
        else:  # a pause in the excitation: the lagged pairs would span it
            self._n_past = 0
        return changed

    @property
    def effective_samples(self) -> float:
        return self._s_w * self._s_w / self._s_w2 if self._s_w2 > 0.0 else 0.0

    def _read(self) -> bool:
        c = self.config
        w = self._s_w
        mean_nu = self._s_nu / w
        mean_a = self._s_a / w
        cov = self._s_cross / w - mean_nu * mean_a
        var_nu = self._s_nu2 / w - mean_nu * mean_nu
        var_a = self._s_a2 / w - mean_a * mean_a
        denom = np.sqrt(np.maximum(var_nu, 0.0) * max(var_a, 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = np.where(denom > 0.0, cov / denom, np.nan)
        self.correlations = corr
        if np.all(np.isnan(corr)):
            return False
        best = int(np.nanargmax(corr)) + 1
        peak = float(corr[best - 1])
        chance = c.z / math.sqrt(self.effective_samples)
        current = float(corr[self.lag - 1]) if np.isfinite(corr[self.lag - 1]) else -math.inf
        # a new T must stand out of chance, and beat the current T by as much, for a difference
        # (of two about independent estimates: sqrt(2) x the noise of one): two lags of a
        # flat-topped response (the motor lag spreads it over two steps) do not take turns
        if not peak > chance or (best != self.lag and not peak - current > math.sqrt(2) * chance):
            self._wins = 0
            return False
        if best == self.lag:
            self._candidate, self._wins = best, 0
            return False
        if best == self._candidate:
            self._wins += 1
        else:
            self._candidate, self._wins = best, 1
        if self._wins < c.confirm:
            return False
        self.lag = best
        self._wins = 0
        self.changes.append((self._steps, best))
        return True

    @property
    def peak(self) -> float:
        """The correlation at the current T at the last reading (NaN before one)."""
        return float(self.correlations[self.lag - 1])

    def profile(self) -> str:
        cells = ", ".join(f"{k + 1}:{r:+.2f}" for k, r in enumerate(self.correlations))
        return f"T = {self.lag} (r = {self.peak:+.3f}, n_eff {self.effective_samples:.0f}); {cells}"
