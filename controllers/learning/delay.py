"""Estimating the temporal delay T between a motor command and its sensed consequence.

The paper (V.A): "we bumped the system and determined the temporal delay with cross-correlation
of the recorded responses". Procedure: apply a short random excitation around an operating
command (``bump_sequence``), record the command and the response (e.g. vertical acceleration) at
the control rate, and take the lag in 1..10 (lag 0 excluded: nothing acts within the same step)
that maximises the Pearson correlation between command_t and response_{t+lag}
(``estimate_delay``). The result feeds ``HebbianConfig.delay_steps``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DelayEstimate:
    lag: int
    """argmax lag T (control steps)."""
    lags: np.ndarray
    """The lags tried (1..max_lag)."""
    correlations: np.ndarray
    """Pearson correlation at each lag (NaN where undefined, e.g. a constant segment)."""
    sign: float
    """Sign of the correlation at T: +1 if more command gives more response (a by-product: the
    method itself does not assume it)."""
    n_samples: int = 0
    """Command/response pairs the correlations were computed from."""

    @property
    def peak(self) -> float:
        return float(self.correlations[self.lags == self.lag][0])

    def significant(self, z: float = 3.0) -> bool:
        """Whether the peak stands out of what chance gives. With no relation between command
        and response the sample correlation of n pairs is about N(0, 1/n), so a peak above
        z / sqrt(n) is unlikely to be noise (z = 3: about 1 % over 10 lags). A bump spent mostly
        sitting on the ground correlates weakly at every lag and its argmax is a coin toss."""
        return self.n_samples > 0 and abs(self.peak) > z / np.sqrt(self.n_samples)

    def profile(self) -> str:
        """A one-line report of the correlation profile, e.g. for logs."""
        cells = ", ".join(
            f"{k}:{c:+.2f}" for k, c in zip(self.lags, self.correlations, strict=True)
        )
        return f"T = {self.lag} (r = {self.peak:+.3f}); lag:corr {cells}"


def bump_sequence(
    n_steps: int,
    rng: np.random.Generator,
    base: float = 0.0,
    amplitude: float = 0.1,
    hold_steps: int = 1,
    low: float | None = None,
    high: float | None = None,
) -> np.ndarray:
    """A short random excitation: base + U(-amplitude, amplitude), each value held for
    ``hold_steps`` steps (1 = white, which gives the sharpest correlation peak), optionally
    clipped to [low, high]. Around hover thrust this "bumps" the vehicle without leaving the
    responsive range."""
    if n_steps < 0 or hold_steps < 1:
        raise ValueError("n_steps must be >= 0 and hold_steps >= 1")
    n_values = -(-n_steps // hold_steps)
    values = base + rng.uniform(-amplitude, amplitude, n_values)
    seq = np.repeat(values, hold_steps)[:n_steps]
    if low is not None or high is not None:
        seq = np.clip(seq, low, high)
    return seq


def lagged_correlations(command: np.ndarray, response: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """Pearson correlation between command[t] and response[t + lag] for each lag."""
    command = np.asarray(command, dtype=float).ravel()
    response = np.asarray(response, dtype=float).ravel()
    if command.shape != response.shape:
        raise ValueError(f"command {command.shape} and response {response.shape} differ")
    out = np.full(len(lags), np.nan)
    n = len(command)
    for i, lag in enumerate(lags):
        if lag >= n - 2:
            continue
        a = command[: n - lag]
        b = response[lag:]
        a = a - a.mean()
        b = b - b.mean()
        denom = np.sqrt(np.dot(a, a) * np.dot(b, b))
        if denom > 0.0:
            out[i] = np.dot(a, b) / denom
    return out


def estimate_delay(
    command: np.ndarray,
    response: np.ndarray,
    max_lag: int = 10,
    absolute: bool = True,
) -> DelayEstimate:
    """T = argmax over lags 1..max_lag of the Pearson correlation command -> response.

    ``absolute=True`` (default) maximises |corr|: it finds the delay without assuming the sign of
    the motor effect (in the bootstrapping spirit: no prior on the direction); the sign is
    reported. ``absolute=False`` is the literal argmax of the signed correlation."""
    if max_lag < 1:
        raise ValueError("max_lag must be >= 1")
    lags = np.arange(1, max_lag + 1)
    corr = lagged_correlations(command, response, lags)
    if np.all(np.isnan(corr)):
        raise ValueError("correlation undefined at every lag (constant or too short signals)")
    score = np.abs(corr) if absolute else corr
    best = int(np.nanargmax(score))
    return DelayEstimate(
        lag=int(lags[best]),
        lags=lags,
        correlations=corr,
        sign=float(np.sign(corr[best]) or 1.0),
        n_samples=len(np.ravel(command)),
    )
