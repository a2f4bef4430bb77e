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
from collections.abc import Callable, Mapping, Sequence
from typing import Protocol

import numpy as np

from .config import CmaConfig, PiBBConfig
from .regression import ridge_fit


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


class ReadoutSubspace:
    """Readout weights ``theta0 + c @ basis``: a search over a few named directions of W_out
    (``c`` of a handful of numbers) instead of all of its entries.

    Why: an isotropic step in all ~100 weights mostly moves the thrust along directions the
    reservoir states hardly span, or destabilises the hover, so a noisy episode cost hides the
    few directions that matter. An EH-learned hover primitive's test error is mostly a steady
    offset and a slow recovery after halts, i.e. a thrust bias and too little position and
    velocity gain. :meth:`from_states` makes directions with those meanings out of recorded
    reservoir states, so ``c`` is in physical units (thrust per metre, ...), the warm start is
    ``c = 0`` and the result is an ordinary W_out.
    """

    def __init__(
        self, theta0: np.ndarray, basis: np.ndarray, names: Sequence[str] | None = None
    ) -> None:
        theta0 = np.array(theta0, dtype=float).ravel()
        basis = np.atleast_2d(np.array(basis, dtype=float))
        if basis.shape[1] != theta0.size:
            raise ValueError(
                f"basis rows must have theta0's {theta0.size} entries, got shape {basis.shape}"
            )
        if not (np.all(np.isfinite(theta0)) and np.all(np.isfinite(basis))):
            raise ValueError("theta0 and basis must be finite")
        names = tuple(names) if names is not None else tuple(f"d{i}" for i in range(len(basis)))
        if len(names) != len(basis):
            raise ValueError(f"{len(names)} names for {len(basis)} directions")
        self.theta0, self.basis, self.names = theta0, basis, names

    @property
    def dim(self) -> int:
        return len(self.basis)

    def theta(self, c: np.ndarray | Sequence[float]) -> np.ndarray:
        c = np.asarray(c, dtype=float).ravel()
        if c.size != self.dim:
            names = ", ".join(self.names)
            raise ValueError(f"expected {self.dim} coordinates ({names}), got {c.size}")
        return self.theta0 + c @ self.basis

    @classmethod
    def from_states(
        cls,
        theta0: np.ndarray,
        states: np.ndarray,
        targets: Mapping[str, np.ndarray],
        scales: Mapping[str, float],
        ridge: float = 1e-2,
        n_outputs: int = 1,
        output: int = 0,
    ) -> ReadoutSubspace:
        """Directions for readout ``output`` of a (n_outputs x N) W_out, from states r (T, N):

        - ``"bias"`` (in ``scales``, not in ``targets``): ``r_mean / |r_mean|^2``, so that
          ``c = 1`` raises that output by ``scales["bias"]`` at the mean state;
        - every name in ``targets`` (T,): the ridge decoder of the target's deviation from its
          mean, so that ``c = 1`` adds ``scales[name]`` x (the decoded deviation) to the output:
          e.g. altitude error [m] -> thrust per metre.
        """
        r = np.asarray(states, dtype=float)
        if r.ndim != 2 or len(r) < 2:
            raise ValueError(f"states must be (T >= 2, N), got shape {r.shape}")
        n = r.shape[1]
        theta0 = np.array(theta0, dtype=float).ravel()
        if theta0.size != n_outputs * n or not 0 <= output < n_outputs:
            raise ValueError(
                f"theta0 has {theta0.size} entries, expected {n_outputs} x {n}; output {output}"
            )
        rows, names = [], []
        for name, scale in scales.items():
            if name == "bias" and name not in targets:
                mean = r.mean(axis=0)
                d = mean / float(mean @ mean)
            elif name in targets:
                y = np.asarray(targets[name], dtype=float).ravel()
                if y.size != len(r):
                    raise ValueError(f"target {name!r} has {y.size} rows, states {len(r)}")
                d = ridge_fit(r, y - y.mean(), ridge=ridge * len(r)).ravel()
            else:
                raise ValueError(f"no target for direction {name!r} (and it is not 'bias')")
            row = np.zeros(theta0.size)
            row[output * n : (output + 1) * n] = float(scale) * d
            rows.append(row)
            names.append(name)
        return cls(theta0, np.array(rows), names)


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
