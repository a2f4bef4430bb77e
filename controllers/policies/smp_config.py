"""``fly smp``'s options as one frozen :class:`SmpConfig` (defaults: the paper's hover bootstrap,
N = 100) and the learning-rate and eligibility rules derived from them.

Why a module of its own: the configuration is what the CLI builds, the policy flies and the
in-process tools (:mod:`tuning`) vary field by field; none of them needs the others' code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..learning.config import HebbianConfig, ReservoirConfig
from ..learning.online_delay import OnlineDelayConfig
from .smp_relearn import check_windows


def eligibility_lags(delay_steps: int, window: int) -> tuple[int, ...] | None:
    """The lags T - window + 1 .. T (clipped at 1); ``None`` for the single lag T."""
    lags = tuple(range(max(1, delay_steps - window + 1), delay_steps + 1))
    return None if len(lags) <= 1 else lags


HOVER_ETA_AT_100 = 2e-4
"""The hover readout's eta_0 at N = 100 (scaled by 100 / N; docs/learning.md)."""
LATERAL_ETA_AT_100 = 4e-4
"""The lateral readouts' eta_0 at N = 100 (scaled by 100 / N)."""


def _eta(eta: float | None, n_units: int, at_100: float = HOVER_ETA_AT_100) -> float:
    """eta_0 as given, else ``at_100`` x 100 / N: the readout's summed drive grows with N."""
    return at_100 * 100.0 / n_units if eta is None else eta


@dataclass(frozen=True)
class SmpConfig:
    """Options of ``fly smp`` (defaults: the paper's hover bootstrap, N = 100)."""

    alt_sp_m: float = 2.0
    n_units: int = 100
    seed: int = 0
    thrust_offset: float = 0.6
    """The structural prior: bridges the dead band (0.40) yet stays below lift-off in ground
    effect (0.612) and hover (0.627), so the vehicle sits on the ground until it learns."""
    delay_steps: int | None = 2
    """T; ``None``: estimate it with a bump at the start (``bump_steps`` of random thrust)."""
    bump_steps: int = 180
    bump_amplitude: float = 0.15
    bump_base_delta: float = 0.0
    """The bump excites thrust_offset + bump_base_delta +- bump_amplitude (white, clipped)."""
    bump_rounds_max: int = 4
    """Bump again (another ``bump_steps``) while the correlation peak is not significant
    (:meth:`DelayEstimate.significant`), up to this many rounds; then take the best lag found.
    The extra rounds come out of the learning phase, so the test starts when it would have."""
    washout_steps: int = 300
    learning_s: float = 547.0
    testing_s: float | None = None
    """``None``: keep testing until the flight ends."""
    annealed: bool = True
    eta: float | None = None
    """eta_0; ``None``: 2e-4 x 100 / N (tuned on the JSBSim quadrotor: docs/results.md)."""
    sigma: float | None = 0.03
    """Exploration sigma on thrust (the exploration-amplitude prior). 0.03: the quadrotor's
    thrust gain is ~45 m/s^2 per unit of command, so this is ~1.3 m/s^2 of exploration;
    ``None``: :func:`hover_config`'s point-mass default (0.15)."""
    input_scales: tuple[float, float, float] | None = (3.0, 1.0, 5.0)
    """Divisors of (p [m], v [m/s], a [m/s^2]). 3 m for p keeps the units unsaturated up to
    ~6 m, so states above and below the setpoint stay distinguishable; ``None``:
    :func:`hover_config`'s point-mass default (0.3, 1, 5)."""
    tau: float = 0.02
    """Hover reservoir leak rate (a prior of the method): 0.02 = 1.4 s at 36 Hz. Crashes on the
    first climb fall with tau (the screens: docs/results.md, "Tuning history")."""
    gain: float = ReservoirConfig.gain
    """Reservoir g (both primitives; the defaults of this group are
    :class:`ReservoirConfig`'s, which documents each)."""
    scaling: str = ReservoirConfig.scaling
    """``"spectral"`` (lambda = g / measured spectral radius) or ``"paper"`` (g / sqrt(pN))."""
    connectivity: float = ReservoirConfig.connectivity
    """p, probability of a recurrent connection."""
    input_weight_scale: float = ReservoirConfig.input_scale
    """Std of W_in ~ N(0, s) (``ReservoirConfig.input_scale``; not the input divisors above)."""
    feedback_scale: float = ReservoirConfig.feedback_scale
    """Half-width of W_f ~ U(-s, s), the efference copy of the readout."""
    bias_scale: float = ReservoirConfig.bias_scale
    """W_bias = s U(-1, 1)."""
    state_noise: float = ReservoirConfig.state_noise
    """Half-width of the uniform state noise (paper 0.1; authors' code 0.01-0.05)."""
    anneal_steps: float | None = None
    """Annealing time constant [steps]; ``None``: :func:`hover_config`'s default."""
    weight_norm_bound: float | None = None
    """Bound on the hover readout's |W_out| (``HebbianConfig.weight_norm_bound``: eta shrinks as
    the norm nears it, and is 0 beyond); ``None``: unbounded, the paper's rule. The lateral
    primitive is never bounded."""
    direct_readout: bool = False
    """Hover readout on [r; u; 1] instead of r (``ReservoirConfig.direct_readout``), EH
    learning W_out and W_direct together: a variant with a direct path from the inputs, not the
    paper's readout. The lateral primitive keeps y = W_out r."""
    exploration_ramp_s: float = 150.0
    """Ramp the exploration sigma down to 0 over the last this many seconds of learning
    (:attr:`ScheduleConfig.exploration_ramp_s`) while learning goes on, so the readout ends
    tuned to the noise-free loop it is tested in; 0: stop exploring abruptly at the test."""
    eligibility_window: int = 2
    """Lags the EH update credits: T - window + 1 .. T (at least 1), averaged (an eligibility
    window, the authors' code option); 2 credits lags 1 and 2 when the bump finds T = 2. 1: the
    paper's single lag T."""
    halts: tuple[tuple[float, float], ...] = ()
    """(t_s, duration_s) windows in which the controller is "halted": the primitive does not
    step and the last command is held (the paper's test perturbation), then it resumes."""
    relearn: tuple[tuple[float, float], ...] = ()
    """(t_s, duration_s) windows (duration ``inf``: to the end of the flight) in which learning
    is re-enabled after the bootstrap, or on a loaded primitive (:mod:`.smp_relearn`): fly's own
    schedule, since a companion computer does not see what changed or when."""
    relearn_eta: float | None = None
    """eta_0 in a relearning window (annealing restarted at its start); ``None``: the
    bootstrap's eta_0."""
    relearn_sigma: float | None = None
    """Exploration sigma in a relearning window; ``None``: ``sigma``."""
    online_delay: bool = False
    """Keep estimating T in flight from the exploration noise and the vertical acceleration
    (:mod:`controllers.learning.online_delay`, a sliding-window cross-correlation) and credit
    the EH update with the latest T; the bump (or ``delay_steps``) gives the first T."""
    online_delay_window_s: float = 20.0
    """The online estimate's sliding window (time constant, seconds of exploring)."""
    states_path: str | None = None
    """Write the reservoir states r (learning: every ``states_every`` steps; testing: every
    step) and the phase per row to this ``.npz`` at ``close()`` (paper Fig. 4)."""
    states_every: int = 9
    thrust_max: float = 1.0
    load_path: str | None = None
    save_path: str | None = None
    lateral: str = "pid"
    """``"pid"``: roll/pitch from the PID lateral hold (thrust learned); ``"smp"``: roll/pitch
    learned by a second primitive (inputs north/east position, velocity, acceleration; rewards
    P_i = a_i sgn(e_i) of the axis each channel acts on) while thrust comes from the PID
    altitude hold (``scenarios/lateral_bootstrap.toml``)."""
    lateral_sigma: float = 0.02
    """Exploration sigma on roll/pitch [rad] (~0.2 m/s^2 of lateral acceleration)."""
    lateral_eta: float | None = None
    """``None``: 4e-4 x 100 / N."""
    lateral_tau: float = 0.05
    """Leak rate of the lateral primitive's reservoir (``scenarios/lateral_bootstrap.toml``)."""
    tilt_max_rad: float = 0.2

    #: the reservoir settings: SmpConfig field -> :class:`ReservoirConfig` field
    RESERVOIR_FIELDS: ClassVar[dict[str, str]] = {
        "gain": "gain", "scaling": "scaling", "connectivity": "connectivity",
        "input_weight_scale": "input_scale", "feedback_scale": "feedback_scale",
        "bias_scale": "bias_scale", "state_noise": "state_noise",
    }  # fmt: skip

    def __post_init__(self) -> None:
        # the reservoir's and the learner's own checks, so a bad value fails before any flight
        ReservoirConfig(n_units=self.n_units, **self.reservoir_options())
        HebbianConfig(weight_norm_bound=self.weight_norm_bound)
        check_windows(self.relearn)
        OnlineDelayConfig(window_s=self.online_delay_window_s)
        if self.lateral == "smp" and (self.relearn or self.online_delay):
            raise ValueError(
                "--relearn and --online-delay act on the hover (thrust) primitive; with "
                "--lateral smp thrust comes from the PID: leave them out"
            )
        for name in ("relearn_eta", "relearn_sigma"):
            value = getattr(self, name)
            if value is not None and not value >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {value!r}")

    def reservoir_options(self) -> dict[str, object]:
        """The :class:`ReservoirConfig` fields this configuration sets (both primitives)."""
        return {res: getattr(self, own) for own, res in self.RESERVOIR_FIELDS.items()}
