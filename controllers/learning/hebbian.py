"""Exploratory Hebbian (EH) readout learning, reward-modulated (Hoerzer, Legenstein & Maass 2012).

Per control step, for each readout channel i:

    y_noisy_t = y_t + nu_t,                 nu_t ~ N(mu, sigma)       (explore)
    ybar_t    = alpha ybar_{t-1} + (1 - alpha) y_noisy_t
    M_t       = 1 if P_t > Pbar_{t-1} else 0                          (learn)
    dW_t      = eta_t (y_noisy_{t-T} - ybar_{t-T}) M_t r_{t-T}
    Pbar_t    = alpha Pbar_{t-1} + (1 - alpha) P_t

Why it works: y_noisy - ybar is (mostly) the exploration noise; the reward rising above its recent
average means that noise was good, so the readout is moved toward it, in the direction of the
reservoir state that produced it. This is a stochastic policy gradient with a binary baseline-
corrected reward. The delay T matters because the reward observed now (e.g. an acceleration)
reflects the action sent T steps ago; a ring buffer keeps (r, y_noisy, ybar) of past steps.

Ordering follows the authors' code (``smp_base`` ``learnEH``): ybar already includes the current
sample when the difference is taken, and M compares P_t with the low-pass value from *before* P_t
is mixed in. The paper's notation (Pbar_t = alpha P_{t-1} + (1 - alpha) P_t) is ambiguous; the
code's version is what was run.

Use (one control step; ``reward`` is the reward computed from the observation of this step):

    eta = schedule.eta(step)
    learner.learn(reward, reservoir.W_out, eta)   # uses buffered step t-T; no-op while t < T
    y = reservoir.step(u)
    y_noisy = learner.explore(y, reservoir.r)     # pushes (r, y_noisy, ybar) for step t
    reservoir.set_feedback(y_noisy)               # efference copy of what is actually sent
"""

from __future__ import annotations

import numpy as np

from .config import HebbianConfig


class ExploratoryHebbian:
    """EH learner state: exploration noise, low-pass filters, ring buffer, modulator history."""

    def __init__(
        self,
        config: HebbianConfig,
        n_units: int,
        n_outputs: int,
        rng: np.random.Generator,
        capacity: int | None = None,
    ) -> None:
        self.config = config
        self.rng = rng
        self.n_units = n_units
        self.n_outputs = n_outputs
        self.lags = config.lags
        self._len = max(max(self.lags) + 1, capacity or 0)
        """Ring buffer length: the largest lag + 1, or ``capacity`` steps (room for a delay
        that :meth:`set_config` may lengthen later)."""
        self._min_lag = min(self.lags)
        self._r = np.zeros((self._len, n_units))
        self._y = np.zeros((self._len, n_outputs))
        self._ybar_buf = np.zeros((self._len, n_outputs))
        self.ybar = np.zeros(n_outputs)
        self.pbar = np.zeros(n_outputs)
        self.modulator = np.zeros(n_outputs)
        self.n_pushed = 0
        """Steps pushed into the buffer (the index t of the next ``explore``)."""
        self.n_updates = 0
        """Learning steps taken (counts eta annealing time)."""
        self._dw_norm: float | None = 0.0
        self._zeros = np.zeros(n_outputs)
        self._nu: np.ndarray | None = self._zeros
        self._nu_scalar = 0.0
        self._noisy = False
        # Y = 1: python floats instead of numpy calls on 1-element arrays, bit for bit the same
        # numbers as the vectorised path (tests/test_hebbian.py compares them)
        self._scalar = n_outputs == 1
        self._set_paths()
        self._last = (0.0, 0)

    def _set_paths(self) -> None:
        c = self.config
        self._simple = (
            len(self.lags) == 1 and c.anneal_steps is None and c.weight_norm_bound is None
        )
        self._scalar_learn = (
            self.n_outputs == 1 and len(self.lags) == 1 and c.weight_norm_bound is None
        )

    def set_config(self, config: HebbianConfig) -> None:
        """Learn from now on with ``config``'s delay and eligibility lags (the delay found
        online, :mod:`.online_delay`); the buffered past steps stay, so the new lags read the
        same history. The ring buffer must already hold the longest new lag."""
        lags = config.lags
        if max(lags) >= self._len:
            raise ValueError(
                f"lag {max(lags)} does not fit the trace of {self._len} steps (build the learner "
                f"with capacity >= {max(lags) + 1})"
            )
        self.config = config
        self.lags = lags
        self._min_lag = min(lags)
        self._set_paths()

    def explore(
        self, y: np.ndarray, r: np.ndarray, noise: bool = True, sigma_scale: float = 1.0
    ) -> np.ndarray:
        """Add exploration noise to the readout y (Y,) and remember (r, y_noisy, ybar).

        ``noise=False`` (washout, testing) passes y through but keeps the filters and buffer
        running, so learning can start without a transient. ``sigma_scale`` multiplies the
        exploration sigma (the schedule's ramp at the end of learning). Returns a new array."""
        if self._scalar:
            return np.array([self.explore_scalar(float(y[0]), r, noise, sigma_scale)])
        c = self.config
        sigma = c.exploration_sigma * sigma_scale
        if noise and c.exploration_sigma > 0.0:
            self._nu = self.rng.normal(c.exploration_mu, sigma, self.n_outputs)
            y_noisy = y + self._nu
        else:
            self._nu = self._zeros
            y_noisy = np.array(y, dtype=float)
        ybar = self.ybar
        ybar *= c.alpha
        ybar += (1.0 - c.alpha) * y_noisy
        k = self.n_pushed % self._len
        self._r[k] = r
        self._y[k] = y_noisy
        self._ybar_buf[k] = ybar
        self.n_pushed += 1
        return y_noisy

    def explore_scalar(
        self, y: float, r: np.ndarray, noise: bool = True, sigma_scale: float = 1.0
    ) -> float:
        """:meth:`explore` of a single readout (Y = 1) in python floats: returns y_noisy.

        The same draws (one ``normal`` per step, scalar instead of size 1: the same number) and
        the same float operations as the vectorised path; without noise y passes unchanged."""
        c = self.config
        if noise and c.exploration_sigma > 0.0:
            nu = self.rng.normal(c.exploration_mu, c.exploration_sigma * sigma_scale)
            self._nu = None  # the array is built only if last_noise is read
            self._nu_scalar = nu
            self._noisy = True
            yn = y + nu
        else:
            self._nu = self._zeros
            self._noisy = False
            yn = y
        yb = c.alpha * float(self.ybar[0]) + (1.0 - c.alpha) * yn
        self.ybar[0] = yb
        k = self.n_pushed % self._len
        self._r[k] = r
        self._y[k, 0] = yn
        self._ybar_buf[k, 0] = yb
        self.n_pushed += 1
        return yn

    def current_eta(self, eta: float | None = None, w_out: np.ndarray | None = None) -> np.ndarray:
        """Per-channel learning rate after annealing and the weight-norm bound."""
        c = self.config
        base = c.eta if eta is None else eta
        if c.anneal_steps is not None:
            base = base / (1.0 + self.n_updates / c.anneal_steps)
        etas = np.full(self.n_outputs, base, dtype=float)
        if c.weight_norm_bound is not None and w_out is not None:
            norms = np.linalg.norm(w_out, axis=1)
            etas *= np.clip(1.0 - norms / c.weight_norm_bound, 0.0, 1.0)
        return etas

    def learn(
        self, reward: float | np.ndarray, w_out: np.ndarray, eta: float | None = None
    ) -> np.ndarray:
        """One EH update of ``w_out`` (Y x N, modified in place) from the reward P_t.

        ``reward``: scalar (shared by all channels) or (Y,). ``eta``: the scheduled rate (``None``
        = config.eta; 0 = clamped: filters still update, weights do not). The lagged entries are
        those pushed T steps before the *next* push, i.e. the action whose consequence the
        current observation shows. Returns the modulator M_t (Y,)."""
        if self._scalar_learn:
            return self._learn_scalar(reward, w_out, eta)
        c = self.config
        if isinstance(reward, float | int):
            p = np.full(self.n_outputs, float(reward))
        else:
            p = np.asarray(reward, dtype=float).reshape(-1)
            if p.shape[0] != self.n_outputs:
                p = (
                    np.full(self.n_outputs, float(p[0]))
                    if p.size == 1
                    else p.reshape(self.n_outputs)
                )
        modulator = p > self.pbar
        self.modulator = modulator.astype(float)
        self._dw_norm = 0.0
        if eta != 0.0 and self.n_pushed >= self._min_lag and modulator.any():
            if self._simple:  # one lag, constant eta: the paper's rule, fast path
                j = (self.n_pushed - self.lags[0]) % self._len
                base = c.eta if eta is None else eta
                r = self._r[j]
                dy = self._y[j] - self._ybar_buf[j]
                r_norm = float(np.sqrt(r @ r))
                dw_sq = 0.0
                for i in np.flatnonzero(modulator):
                    coef = base * float(dy[i])
                    w_out[i] += coef * r
                    dw_sq += coef * coef
                self._dw_norm = float(np.sqrt(dw_sq)) * r_norm
            else:
                etas = self.current_eta(eta, w_out) * self.modulator
                usable = [k for k in self.lags if k <= self.n_pushed]
                dw = np.zeros_like(w_out)
                for lag in usable:
                    j = (self.n_pushed - lag) % self._len
                    dw += np.multiply.outer(etas * (self._y[j] - self._ybar_buf[j]), self._r[j])
                dw /= len(usable)
                w_out += dw
                self._dw_norm = float(np.linalg.norm(dw))
        if eta != 0.0:
            self.n_updates += 1
        pbar = self.pbar
        pbar *= c.alpha
        pbar += (1.0 - c.alpha) * p
        return self.modulator

    def _learn_scalar(
        self, reward: float | np.ndarray, w_out: np.ndarray, eta: float | None
    ) -> np.ndarray:
        """``learn`` for one channel, one lag, no weight-norm bound: the paper's rule in floats.

        Annealing as in :meth:`current_eta`; the update ``w += coef r`` is the vectorised path's
        ``w += 0 + coef r / 1`` without its exact no-op steps, so the weights are the same bits."""
        c = self.config
        p = float(reward) if isinstance(reward, float | int) else float(np.ravel(reward)[0])
        pbar = float(self.pbar[0])
        m = p > pbar
        self.modulator[0] = 1.0 if m else 0.0
        self._dw_norm = 0.0
        if eta != 0.0:
            lag = self.lags[0]
            if m and self.n_pushed >= lag:
                j = (self.n_pushed - lag) % self._len
                base = c.eta if eta is None else eta
                if c.anneal_steps is not None:
                    base = base / (1.0 + self.n_updates / c.anneal_steps)
                coef = base * float(self._y[j, 0] - self._ybar_buf[j, 0])
                row = w_out[0]
                row += coef * self._r[j]
                self._last = (coef, j)
                self._dw_norm = None  # computed on demand by the property
            self.n_updates += 1
        self.pbar[0] = c.alpha * pbar + (1.0 - c.alpha) * p
        return self.modulator

    @property
    def last_dw_norm(self) -> float:
        """|dW| of the last ``learn`` call (read it before the next ``explore``)."""
        if self._dw_norm is None:
            coef, j = self._last
            if self._simple:
                self._dw_norm = abs(coef) * float(np.sqrt(self._r[j] @ self._r[j]))
            else:  # as the vectorised path computes it
                self._dw_norm = float(np.linalg.norm(coef * self._r[j]))
        return self._dw_norm

    def last_noise_scalar(self) -> float | None:
        """The noise of the last :meth:`explore_scalar`, ``None`` if it added none."""
        return self._nu_scalar if self._noisy else None

    @property
    def last_noise(self) -> np.ndarray:
        """The exploration noise nu added at the last ``explore``."""
        if self._nu is None:
            self._nu = np.array([self._nu_scalar])
        return self._nu
