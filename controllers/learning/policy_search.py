"""Episodic policy search over readout weights: PI^BB and diagonal CMA-ES, ask/tell.

After EH has bootstrapped a primitive, its readout weights theta (flattened W_out) are refined
episode by episode: ``ask()`` returns the K parameter vectors to fly next, the episode runner flies
one episode (20-30 s, with perturbations) per vector and computes a cost J_k, ``tell(costs)``
updates the search distribution. Nothing here knows about episodes or simulators, so the same
optimiser runs against the point mass, a quadratic, or `sitl` episodes over MAVLink.

Episodic search needs no delay estimate: the cost integrates all consequences of the weights
(paper VI: "using episodic policy search, the temporal delay issue is of no concern").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np

from .config import CmaConfig, PiBBConfig


class AskTell(Protocol):
    def ask(self) -> list[np.ndarray]: ...
    def tell(self, costs: list[float] | np.ndarray) -> None: ...
    @property
    def mean(self) -> np.ndarray: ...


class PiBB:
    """PI^BB (Stulp & Sigaud 2012): black-box policy improvement with path integrals.

    Sample theta_k = mean + sigma eps_k (k = 1..K), fly, weight
    P_k = exp(-h (J_k - Jmin) / (Jmax - Jmin)) normalised, mean <- sum_k P_k theta_k, and decay
    sigma each update (no covariance adaptation: robust and cheap for n ~ 100 weights)."""

    def __init__(self, theta0: np.ndarray, config: PiBBConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self._mean = np.array(theta0, dtype=float).ravel()
        self.sigma = config.sigma0
        self._samples: np.ndarray | None = None
        self.n_updates = 0
        self.best_cost = math.inf
        self.best_theta = self._mean.copy()
        self.history: list[dict[str, float]] = []

    @property
    def mean(self) -> np.ndarray:
        return self._mean

    def ask(self) -> list[np.ndarray]:
        if self._samples is not None:
            raise RuntimeError("ask() called twice without tell()")
        k, n = self.config.population, self._mean.size
        eps = self.rng.standard_normal((k, n))
        self._samples = self._mean + self.sigma * eps
        return [s.copy() for s in self._samples]

    def tell(self, costs: list[float] | np.ndarray) -> None:
        if self._samples is None:
            raise RuntimeError("tell() without ask()")
        j = np.asarray(costs, dtype=float)
        if j.shape != (len(self._samples),):
            raise ValueError(f"expected {len(self._samples)} costs, got shape {j.shape}")
        j = np.where(np.isfinite(j), j, np.nanmax(np.where(np.isfinite(j), j, -np.inf)) * 10 + 1)
        weights = self.weights(j, self.config.h)
        self._mean = weights @ self._samples
        best = int(np.argmin(j))
        if j[best] < self.best_cost:
            self.best_cost = float(j[best])
            self.best_theta = self._samples[best].copy()
        self.history.append(
            {
                "update": self.n_updates,
                "sigma": self.sigma,
                "min": float(j.min()),
                "mean": float(j.mean()),
            }
        )
        self.sigma = max(self.config.sigma_min, self.sigma * self.config.sigma_decay)
        self._samples = None
        self.n_updates += 1

    @staticmethod
    def weights(costs: np.ndarray, h: float = 10.0) -> np.ndarray:
        """Normalised P_k = exp(-h (J_k - Jmin) / (Jmax - Jmin)); equal weights if all J equal."""
        j = np.asarray(costs, dtype=float)
        span = j.max() - j.min()
        if span <= 0.0:
            return np.full(len(j), 1.0 / len(j))
        p = np.exp(-h * (j - j.min()) / span)
        return p / p.sum()


class DiagonalCma:
    """Separable CMA-ES from the ``cma`` package (``pip install cma``), same ask/tell shape.

    Population 4 + floor(3 ln n) by default; sigma0 in parameter units. Import is lazy so the
    rest of the package works without ``cma``."""

    def __init__(self, theta0: np.ndarray, config: CmaConfig, rng: np.random.Generator) -> None:
        try:
            import cma
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("DiagonalCma needs the 'cma' package: pip install cma") from exc
        self.config = config
        theta0 = np.array(theta0, dtype=float).ravel()
        opts: dict[str, object] = {
            "seed": int(rng.integers(1, 2**31 - 1)),
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
        }
        if config.population is not None:
            opts["popsize"] = config.population
        if config.diagonal:
            opts["CMA_diagonal"] = True
        self.es = cma.CMAEvolutionStrategy(theta0, config.sigma0, opts)
        self._asked: list[np.ndarray] | None = None

    @property
    def population(self) -> int:
        return int(self.es.popsize)

    @property
    def mean(self) -> np.ndarray:
        return np.asarray(self.es.mean, dtype=float)

    @property
    def best_theta(self) -> np.ndarray:
        return np.asarray(self.es.result.xbest, dtype=float)

    @property
    def best_cost(self) -> float:
        return float(self.es.result.fbest)

    def ask(self) -> list[np.ndarray]:
        if self._asked is not None:
            raise RuntimeError("ask() called twice without tell()")
        self._asked = [np.asarray(x, dtype=float) for x in self.es.ask()]
        return [x.copy() for x in self._asked]

    def tell(self, costs: list[float] | np.ndarray) -> None:
        if self._asked is None:
            raise RuntimeError("tell() without ask()")
        j = [float(c) if math.isfinite(float(c)) else 1e12 for c in costs]
        if len(j) != len(self._asked):
            raise ValueError(f"expected {len(self._asked)} costs, got {len(j)}")
        self.es.tell(self._asked, j)
        self._asked = None


def optimise(
    optimiser: AskTell,
    cost: Callable[[np.ndarray], float],
    n_updates: int,
    evaluate_mean: bool = True,
) -> list[float]:
    """Run ``n_updates`` ask/tell rounds with a cost function (one episode per vector). Returns
    the cost of the mean after each update when ``evaluate_mean`` (one extra episode each)."""
    trace: list[float] = []
    for _ in range(n_updates):
        candidates = optimiser.ask()
        optimiser.tell([cost(theta) for theta in candidates])
        if evaluate_mean:
            trace.append(float(cost(optimiser.mean)))
    return trace
