"""Configuration dataclasses for the neural sensorimotor primitive (SMP).

Every number that shapes a reservoir, a learner or a learning schedule lives here, with its
default and the reason for it. The dataclasses are frozen and JSON-serialisable (only ints,
floats, strings, bools, ``None`` and tuples), so a saved primitive carries its full configuration
and a run can be reproduced from ``(config, seed)`` alone.

Sources: the paper (Berthold & Hafner, "Neural sensorimotor primitives for vision-controlled
flying robots", sections IV-V) and the authors' public code (``smp_base``), summarised in
``shared/reference/facts.md``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

Scaling = Literal["spectral", "paper"]
InputDistribution = Literal["normal", "uniform"]


@dataclass(frozen=True)
class ReservoirConfig:
    """Leaky-integrator echo-state network (paper eq. in IV.B).

    dx = lambda W_res r + W_in u + W_f z + W_bias;  x <- (1 - tau) x + tau dx;
    r = tanh(x) + nu_state;  y_i = W_out_i r  (+ W_direct_i [u; 1] if ``direct_readout``).
    """

    n_units: int = 100
    """N. The paper uses 20 and 100; 100 learns faster and more robustly (paper V.B)."""
    n_inputs: int = 3
    """U. Hover: (p, v, a) of the vertical axis."""
    n_outputs: int = 1
    """Y readout channels (hover: thrust only)."""
    connectivity: float = 0.1
    """p, probability of a recurrent connection (paper)."""
    gain: float = 1.1
    """g, target spectral radius / gain of the recurrent matrix (paper: 1.1)."""
    scaling: Scaling = "spectral"
    """How lambda is chosen. ``"spectral"`` (default): lambda = g / rho(W_res) with rho the
    measured spectral radius, as in the authors' code -- every instance then has spectral radius
    exactly g, which matters at N = 20 where the circular-law estimate rho ~ sqrt(pN) of the
    paper's ``"paper"`` scaling (lambda = g / sqrt(pN)) is far off and varies a lot between
    instances (benchmarks/bench_reservoir.py measures the spread). Reproducible dynamics per seed
    across N is worth more to us than the paper's literal formula."""
    tau: float = 0.1
    """Leak rate (the paper's tau; not stated there, 0.1-0.2 in the authors' code). 0.1 at 36 Hz
    gives a ~0.3 s integration time constant, about the quadrotor's vertical response time."""
    input_scale: float = 1.0
    """Std (normal) or half-width (uniform) of W_in. The authors' code default is 0.05, their
    configs use 1.0; we feed inputs normalised to O(1) so 1.0 makes them drive the units."""
    input_distribution: InputDistribution = "normal"
    feedback_scale: float = 0.01
    """Half-width of W_f ~ U(-s, s): a weak efference copy of the readout (authors' code)."""
    bias_scale: float = 0.5
    """W_bias = bias_scale * U(-1, 1): gives every unit a different operating point, which is
    what lets a linear readout produce a state-independent offset (authors' code: 0.5)."""
    state_noise: float = 0.1
    """Half-width of the uniform state noise nu_state (paper: 0.1; code: 0.01-0.05). It
    regularises the readout and keeps the reservoir from locking into autonomous oscillation."""
    direct_readout: bool = False
    """Also read out the inputs: y = W_out r + W_direct [u; 1] (the standard ESN readout on
    [1; u; r], Lukosevicius 2012), with u the scaled inputs. Off by default: the paper's
    y = W_out r. A policy search turns it on with W_direct = 0, i.e. starting at the EH
    primitive itself, to give the readout a path that bypasses the reservoir's leak: the
    states low-pass the inputs over 1/tau ticks, too slowly to carry a stiff position gain.
    On from the start (``fly smp --direct-readout``), EH learns W_out and W_direct together
    (its Hebbian term then reads [r; u; 1] for r): a variant, not the paper's method."""

    def __post_init__(self) -> None:
        _check(self.n_units >= 1, "n_units must be >= 1")
        _check(self.n_inputs >= 0, "n_inputs must be >= 0")
        _check(self.n_outputs >= 1, "n_outputs must be >= 1")
        _check(0.0 < self.connectivity <= 1.0, "connectivity must be in (0, 1]")
        _check(self.gain >= 0.0, "gain must be >= 0")
        _check(self.scaling in ("spectral", "paper"), "scaling must be 'spectral' or 'paper'")
        _check(0.0 < self.tau <= 1.0, "tau must be in (0, 1]")
        _check(self.input_distribution in ("normal", "uniform"), "bad input_distribution")
        for name in ("input_scale", "feedback_scale", "bias_scale", "state_noise"):
            _check(getattr(self, name) >= 0.0, f"{name} must be >= 0")


@dataclass(frozen=True)
class HebbianConfig:
    """Exploratory Hebbian (reward-modulated) readout learning (Hoerzer, Legenstein & Maass 2012).

    y_noisy = y + nu, nu ~ N(mu, sigma); ybar <- alpha ybar + (1 - alpha) y_noisy;
    M_t = [P_t > Pbar]; dW_i = eta (y_noisy_{t-T} - ybar_{t-T}) M_t r_{t-T}; Pbar <- alpha Pbar +
    (1 - alpha) P_t.
    """

    eta: float = 5e-4
    """Learning rate eta_0 (authors' code: constant 1e-4 .. 1e-3)."""
    exploration_sigma: float = 0.15
    """sigma of the exploration noise on the readout, in output units (paper: 0.1-0.2). A prior
    of the method: large enough to bump the vehicle off the ground, small enough not to crash."""
    exploration_mu: float = 0.0
    """mu of the exploration noise (paper: nu ~ N(mu, sigma)); 0 keeps the search unbiased."""
    alpha: float = 0.8
    """Low-pass coefficient for Pbar and ybar: 0.8 old / 0.2 new (paper and code)."""
    delay_steps: int = 1
    """T >= 1, delay between an action and its sensed consequence, in control steps (1: the
    observation right after the action shows it).
    Estimate it with ``controllers.learning.delay.estimate_delay`` ("bump" the system)."""
    eligibility_lags: tuple[int, ...] | None = None
    """If given, the update averages the Hebbian term over these lags instead of the single lag
    T (an eligibility window, authors' code option: lags 1..win-1). ``None``: lag T only."""
    anneal_steps: float | None = None
    """If given, eta_t = eta_0 / (1 + t / anneal_steps), t counted from the start of learning.
    ``None`` (default): constant eta, as in the paper's hover experiment."""
    weight_norm_bound: float | None = None
    """If given, eta is shrunk by (1 - |W_i| / bound) clipped to [0, 1], so readout norms cannot
    run away (authors' code option). ``None``: unbounded."""

    def __post_init__(self) -> None:
        _check(self.eta >= 0.0, "eta must be >= 0")
        _check(self.exploration_sigma >= 0.0, "exploration_sigma must be >= 0")
        _check(0.0 <= self.alpha < 1.0, "alpha must be in [0, 1)")
        _check(self.delay_steps >= 1, "delay_steps must be >= 1")
        if self.eligibility_lags is not None:
            _check(len(self.eligibility_lags) > 0, "eligibility_lags must not be empty")
            _check(all(int(k) >= 1 for k in self.eligibility_lags), "lags must be >= 1")
        if self.anneal_steps is not None:
            _check(self.anneal_steps > 0.0, "anneal_steps must be > 0")
        if self.weight_norm_bound is not None:
            _check(self.weight_norm_bound > 0.0, "weight_norm_bound must be > 0")

    @property
    def lags(self) -> tuple[int, ...]:
        """The lags the update uses (the eligibility window, or just (T,))."""
        if self.eligibility_lags is None:
            return (self.delay_steps,)
        return tuple(int(k) for k in self.eligibility_lags)


@dataclass(frozen=True)
class ScheduleConfig:
    """Phases of a bootstrap run: washout -> learning -> testing (paper V.A).

    During washout the reservoir is driven and its readout is applied (with W_out = 0 at the start
    that is just the thrust offset) but neither exploration noise nor learning is on: washout only
    lets the reservoir forget its initial state. Learning adds exploration and updates W_out.
    Testing clamps learning (eta = 0) and, by default, switches exploration off, so the test
    measures the primitive itself; state noise stays on (the paper's "internal system noise").
    """

    control_hz: float = 36.0
    """Control rate of the paper's setup (and of our lockstep loop)."""
    washout_steps: int = 300
    """300 steps = 8.3 s at 36 Hz (paper: learning starts at t = 8.3 s)."""
    learning_s: float = 547.0
    """Learning phase duration; washout + learning ends at ~555 s as in the paper's Fig. 2."""
    testing_s: float | None = 120.0
    """Testing phase duration; ``None``: the test never ends."""
    explore_in_washout: bool = False
    explore_in_testing: bool = False
    exploration_ramp_s: float = 0.0
    """Over the last this many seconds of learning (at most all of it) the exploration sigma
    ramps linearly down to 0 while learning goes on. The readout learnt under exploration holds
    the setpoint only on average over the noise: frozen and noise-free it settles elsewhere
    (hover: 0.3 m off on some seeds). Learning through the ramp adapts it to the noise-free
    loop it is tested in. 0 (default): exploration stops when learning does, as in the paper."""

    def __post_init__(self) -> None:
        _check(self.control_hz > 0.0, "control_hz must be > 0")
        _check(self.washout_steps >= 0, "washout_steps must be >= 0")
        _check(self.learning_s >= 0.0, "learning_s must be >= 0")
        _check(self.exploration_ramp_s >= 0.0, "exploration_ramp_s must be >= 0")
        if self.testing_s is not None:
            _check(self.testing_s >= 0.0, "testing_s must be >= 0")

    @property
    def learning_steps(self) -> int:
        return round(self.learning_s * self.control_hz)

    @property
    def exploration_ramp_steps(self) -> int:
        """The ramp in steps, at most the whole learning phase."""
        return min(round(self.exploration_ramp_s * self.control_hz), self.learning_steps)

    @property
    def testing_steps(self) -> int | None:
        return None if self.testing_s is None else round(self.testing_s * self.control_hz)


@dataclass(frozen=True)
class PrimitiveConfig:
    """A complete sensorimotor primitive: reservoir + EH learner + schedule + I/O conventions.

    command = clip(output_offset + y_noisy, output_min, output_max); the reservoir sees
    inputs / input_scales. The offset is the paper's one structural prior: a thrust offset that
    bridges the dead band (the vehicle is unresponsive below it).
    """

    reservoir: ReservoirConfig = field(default_factory=ReservoirConfig)
    hebbian: HebbianConfig = field(default_factory=HebbianConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    output_offset: tuple[float, ...] = (0.5,)
    """Added to each readout; hover: thrust offset bridging the dead band (prior)."""
    output_min: tuple[float, ...] = (0.0,)
    output_max: tuple[float, ...] = (1.0,)
    input_scales: tuple[float, ...] = (1.0, 1.0, 1.0)
    """Divisors bringing the raw inputs to O(1) (hover: metres, m/s, m/s^2 -> ~1)."""

    def __post_init__(self) -> None:
        y, u = self.reservoir.n_outputs, self.reservoir.n_inputs
        _check(len(self.output_offset) == y, "output_offset needs one value per output")
        _check(len(self.output_min) == y, "output_min needs one value per output")
        _check(len(self.output_max) == y, "output_max needs one value per output")
        _check(len(self.input_scales) == u, "input_scales needs one value per input")
        _check(all(s > 0 and math.isfinite(s) for s in self.input_scales), "input_scales > 0")
        _check(
            all(lo <= hi for lo, hi in zip(self.output_min, self.output_max, strict=True)),
            "output_min must be <= output_max",
        )


@dataclass(frozen=True)
class PiBBConfig:
    """PI^BB episodic policy search (Stulp & Sigaud): black-box path integral updates."""

    population: int = 15
    """K perturbed parameter vectors per update (10-20 typical)."""
    sigma0: float = 0.1
    """Initial exploration std, in parameter units (0.1-0.3 of the weight scale)."""
    sigma_decay: float = 0.95
    """Multiplicative decay of the exploration std per update ("decaying noise")."""
    sigma_min: float = 1e-4
    h: float = 10.0
    """Eliteness: P_k = exp(-h (J_k - Jmin) / (Jmax - Jmin)) (paper's PI^BB: h = 10)."""

    def __post_init__(self) -> None:
        _check(self.population >= 2, "population must be >= 2")
        _check(self.sigma0 > 0.0, "sigma0 must be > 0")
        _check(0.0 < self.sigma_decay <= 1.0, "sigma_decay must be in (0, 1]")
        _check(self.h > 0.0, "h must be > 0")


@dataclass(frozen=True)
class CmaConfig:
    """Diagonal (separable) CMA-ES via the ``cma`` package, for n ~ 100 readout weights."""

    sigma0: float = 0.2
    """Initial step size, in parameter units (0.1-0.3 of the weight scale)."""
    population: int | None = None
    """``None``: cma's default 4 + floor(3 ln n)."""
    diagonal: bool = True
    """Separable CMA (diagonal covariance): O(n) per sample, learns per-weight scales; the full
    covariance of n = 100 weights would need far more episodes than we can afford."""


T = TypeVar("T")


def to_dict(config: Any) -> dict[str, Any]:
    """A nested plain dict of a config dataclass (tuples become lists)."""
    return dataclasses.asdict(config)


def to_json(config: Any) -> str:
    return json.dumps(to_dict(config), sort_keys=True)


def from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Rebuild a (nested) config dataclass; unknown keys are an error, missing keys get defaults."""
    if not isinstance(data, dict):
        raise TypeError(f"{cls.__name__}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown field(s) {unknown}")
    kwargs: dict[str, Any] = {}
    nested = {"reservoir": ReservoirConfig, "hebbian": HebbianConfig, "schedule": ScheduleConfig}
    for name, value in data.items():
        if name in nested and cls is PrimitiveConfig:
            kwargs[name] = from_dict(nested[name], value)
        elif isinstance(value, list):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    return cls(**kwargs)


def from_json(cls: type[T], text: str) -> T:
    return from_dict(cls, json.loads(text))


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)
