"""Regression readouts (the third training method of the paper's Fig. 1).

Ridge regression computes W_out in one shot from a recorded batch of reservoir states and target
outputs -- e.g. imitation of a demonstration (the PID baseline's flight log: drive the reservoir
with the logged inputs, teacher-force the logged thrust as feedback, regress states -> thrust).
Recursive least squares (RLS) does the same online, one sample at a time; with forgetting factor
1 and P_0 = I / alpha it is FORCE learning (Sussillo & Abbott 2009) as in the authors' code.
"""

from __future__ import annotations

import numpy as np


def ridge_fit(
    states: np.ndarray,
    targets: np.ndarray,
    ridge: float = 1e-4,
    washout: int = 0,
    offset: np.ndarray | float | None = None,
) -> np.ndarray:
    """W_out (Y x N) minimising |S W^T - (Y - offset)|^2 + ridge |W|^2 over rows >= washout.

    ``states`` (T, N) reservoir states r_t, ``targets`` (T, Y) or (T,) desired outputs at the same
    steps; ``offset`` is subtracted first (the primitive adds ``output_offset`` back). Solved
    through the normal equations with a Cholesky-stable ``solve``; no intercept is fitted: the
    bias-driven reservoir units carry constant components, as for EH-learned readouts."""
    s = np.asarray(states, dtype=float)[washout:]
    y = np.asarray(targets, dtype=float)
    y = (y[:, None] if y.ndim == 1 else y)[washout:]
    if s.ndim != 2 or len(s) != len(y):
        raise ValueError(f"states {s.shape} and targets {y.shape} do not match")
    if offset is not None:
        y = y - np.asarray(offset, dtype=float)
    n = s.shape[1]
    gram = s.T @ s + ridge * np.eye(n)
    return np.linalg.solve(gram, s.T @ y).T


class RecursiveLeastSquares:
    """Online least squares for a linear readout y = W r (Y x N), with forgetting factor.

    P is the inverse correlation matrix of the states; per sample:
        k = P r / (lambda + r^T P r);  e = target - W r;  W += e k^T;  P = (P - k r^T P) / lambda
    lambda = 1, P_0 = I / alpha is FORCE (alpha ~ 1: fast, aggressive; larger: slower)."""

    def __init__(
        self,
        n_units: int,
        n_outputs: int,
        alpha: float = 1.0,
        forgetting: float = 1.0,
        w0: np.ndarray | None = None,
    ) -> None:
        if alpha <= 0.0 or not 0.0 < forgetting <= 1.0:
            raise ValueError("alpha must be > 0 and forgetting in (0, 1]")
        self.P = np.eye(n_units) / alpha
        self.W = np.zeros((n_outputs, n_units)) if w0 is None else np.array(w0, dtype=float)
        if self.W.shape != (n_outputs, n_units):
            raise ValueError(f"w0 must have shape {(n_outputs, n_units)}")
        self.forgetting = forgetting
        self.n_updates = 0

    def update(self, r: np.ndarray, target: np.ndarray | float) -> np.ndarray:
        """One RLS step; returns the a-priori error target - W r (Y,). Updates W in place (so a
        reservoir sharing the array sees the new weights immediately)."""
        r = np.asarray(r, dtype=float)
        pr = self.P @ r
        k = pr / (self.forgetting + r @ pr)
        err = np.atleast_1d(np.asarray(target, dtype=float)) - self.W @ r
        self.W += np.outer(err, k)
        self.P -= np.outer(k, pr)
        if self.forgetting != 1.0:
            self.P /= self.forgetting
        self.n_updates += 1
        return err


def force_learner(n_units: int, n_outputs: int, alpha: float = 1.0) -> RecursiveLeastSquares:
    """FORCE (Sussillo & Abbott 2009): RLS without forgetting, P_0 = I / alpha."""
    return RecursiveLeastSquares(n_units, n_outputs, alpha=alpha, forgetting=1.0)
