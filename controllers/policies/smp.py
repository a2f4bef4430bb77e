"""``fly smp``: the neural sensorimotor primitive (reservoir + exploratory Hebbian learning) on
the thrust channel, as a :class:`~controllers.policies.base.Policy`.

Vertical axis (the paper's hover experiment V.A): reservoir inputs (p, v, a) = (height above
ground [m], climb rate [m/s], vertical acceleration up [m/s^2], gravity removed), one readout on
thrust, ``thrust = clip(thrust_offset + y_noisy)``, W_out = 0 at the start, reward
P = a sgn(alt_sp - p). Schedule: optional delay "bump" -> washout (300 steps) -> learning
(~547 s) -> testing (learning clamped). Roll / pitch / yaw come from the PID baseline's lateral
position hold (the paper: "the other controls are ... driven by e.g. a PID controller").

A learned primitive is saved at ``close()`` (``--save``) and can be flown later without learning
(``--load``: frozen, washout only).

Registration: importing this module registers the ``smp`` subcommand; it is picked up when
``"controllers.policies.smp"`` is listed in ``controllers.policies.BUILTIN_MODULES``.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import ClassVar

import numpy as np

from ..learning.config import HebbianConfig, PrimitiveConfig, ReservoirConfig, ScheduleConfig
from ..learning.delay import DelayEstimate, bump_sequence, estimate_delay
from ..learning.primitive import SensorimotorPrimitive, hover_config
from ..learning.reservoir import Reservoir
from ..learning.rewards import hover_reward
from ..learning.schedule import LearningPhase
from . import PolicyEntry, register
from .base import REFERENCE_THRUST, AttitudeThrust, ThrustModel
from .pid import PidConfig, PidPolicy

_PHASE_CODE = {
    LearningPhase.WASHOUT: 0.0,
    LearningPhase.LEARNING: 1.0,
    LearningPhase.TESTING: 2.0,
    LearningPhase.DONE: 3.0,
}
BUMP_CODE = -1.0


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
    """eta_0; ``None``: 2e-4 x 100 / N (tuned on the JSBSim quadrotor, docs/learning.md)."""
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
    first climb fall with tau: 30 seeds in process, 10 fail at 0.08, 4 at 0.05, 1-2 at 0.02
    (docs/learning.md)."""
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

    def reservoir_options(self) -> dict[str, object]:
        """The :class:`ReservoirConfig` fields this configuration sets (both primitives)."""
        return {res: getattr(self, own) for own, res in self.RESERVOIR_FIELDS.items()}


class SmpPolicy:
    """Hover primitive on thrust + PID lateral hold. Deterministic for a given ``seed``."""

    signal_names = (
        "smp_phase", "alt_sp_m", "smp_y", "smp_thrust", "reward", "modulator", "w_out_norm",
        "delay_steps", "halted",
    )  # fmt: skip

    def __init__(self, config: SmpConfig | None = None) -> None:
        self.cfg = config or SmpConfig()
        self.lateral = PidPolicy(PidConfig(alt_sp_m=self.cfg.alt_sp_m))
        self.thrust_model = REFERENCE_THRUST
        self.primitive: SensorimotorPrimitive | None = None
        self.delay: DelayEstimate | None = None
        self._bump: np.ndarray | None = None
        self._bump_cmd: list[float] = []
        self._bump_acc: list[float] = []
        self._rng = np.random.default_rng(self.cfg.seed)
        self._prim_rng, self._bump_rng = self._rng.spawn(2)
        self._last: tuple[AttitudeThrust, dict[str, float]] | None = None
        self._states: list[np.ndarray] = []
        self._state_rows: list[tuple[float, float, float, float]] = []
        self._n_steps = 0
        self._last_phase = BUMP_CODE
        self._next_status_s = STATUS_EVERY_S
        self._status_reward, self._status_steps = 0.0, 0
        self._reservoir: Reservoir | None = None  # drawn before the flight (bump: see _setup)
        self._setup()

    def _setup(self) -> None:
        c = self.cfg
        self.lateral_primitive: SensorimotorPrimitive | None = None
        if c.lateral == "smp":
            self._make_lateral()
        if c.load_path is not None:
            self.primitive = SensorimotorPrimitive.load(c.load_path, self._prim_rng, frozen=True)
            if c.direct_readout and not self.primitive.reservoir.config.direct_readout:
                # a loaded primitive flies as saved: the flag would be silently ignored
                raise ValueError(
                    f"--direct-readout: {c.load_path} has no direct readout (a loaded primitive "
                    "reads out as it was saved); leave the flag out, or add one with "
                    "benchmarks/smp_refine.py --subspace ...,in_alt,in_vel"
                )
            self.delay_steps = self.primitive.config.hebbian.delay_steps
        elif c.delay_steps is None:
            self._bump = bump_sequence(
                c.bump_steps, self._bump_rng, base=c.thrust_offset + c.bump_base_delta,
                amplitude=c.bump_amplitude, low=0.0, high=c.thrust_max,
            )  # fmt: skip
            self.delay_steps = 0
            self._reservoir = self._early_reservoir()
        else:
            self._make_primitive(c.delay_steps)

    def _end_bump_round(self, t_s: float) -> None:
        """Estimate T from all bump rounds so far; build the learner if the peak is significant
        or the rounds are used up, else append another round of excitation."""
        c = self.cfg
        # obs[t + T] shows command[t]: the lag found is the EH delay T directly
        n = len(self._bump_cmd)
        response = np.array(self._bump_acc[:n])
        # The paper's rule: the lag that maximises the (signed) correlation. Maximising |corr|
        # instead picked late negative peaks of ground contact (T = 6-8) on weak bumps and
        # left the learner crediting the wrong actions.
        delay = estimate_delay(np.array(self._bump_cmd), response, absolute=False)
        rounds = n // c.bump_steps
        if not delay.significant() and rounds < c.bump_rounds_max:
            _say(f"[t={t_s:.1f} s] bump {rounds}: peak not significant ({delay.profile()}), again")
            more = bump_sequence(
                c.bump_steps, self._bump_rng, base=c.thrust_offset + c.bump_base_delta,
                amplitude=c.bump_amplitude, low=0.0, high=c.thrust_max,
            )  # fmt: skip
            self._bump = np.concatenate([self._bump, more])
            return
        self.delay = delay
        extra_s = (rounds - 1) * c.bump_steps / ScheduleConfig().control_hz
        self._make_primitive(delay.lag, learning_s=c.learning_s - extra_s)
        _say(f"[t={t_s:.1f} s] delay estimate {delay.profile()}")

    def _primitive_config(
        self, delay_steps: int, learning_s: float | None = None
    ) -> PrimitiveConfig:
        """The hover primitive's configuration for the delay T (``learning_s``: shortened by
        extra bump rounds)."""
        c = self.cfg
        cfg = hover_config(
            n_units=c.n_units, delay_steps=delay_steps, thrust_offset=c.thrust_offset,
            annealed=c.annealed, eta=_eta(c.eta, c.n_units),
            sigma=c.sigma, anneal_steps=c.anneal_steps, weight_norm_bound=c.weight_norm_bound,
            input_scales=c.input_scales, tau=c.tau,
            eligibility_lags=eligibility_lags(delay_steps, c.eligibility_window),
            washout_steps=c.washout_steps, testing_s=c.testing_s,
            exploration_ramp_s=c.exploration_ramp_s,
            learning_s=c.learning_s if learning_s is None else learning_s,
            reservoir_options={**c.reservoir_options(), "direct_readout": c.direct_readout},
        )  # fmt: skip
        return replace(cfg, output_max=(min(1.0, c.thrust_max),))

    def _early_reservoir(self) -> Reservoir:
        """The reservoir the primitive gets after the bump, drawn now, before the flight.

        Why: drawing it (W_res's eigenvalues) took 0.1-0.5 s of wall time on a loaded machine in
        the step that ends the bump, close to or beyond the 0.5 s a lockstep vehicle waits for an
        answer before it runs on without one. Same numbers: it is drawn from a copy of the
        primitive's generator, whose first child stream is the one ``SensorimotorPrimitive``
        would spawn for it (the delay T does not enter the reservoir's configuration).
        """
        res_rng, _ = copy.deepcopy(self._prim_rng).spawn(2)
        return Reservoir(self._primitive_config(1).reservoir, res_rng)

    def _make_primitive(self, delay_steps: int, learning_s: float | None = None) -> None:
        cfg = self._primitive_config(delay_steps, learning_s)
        self.primitive = SensorimotorPrimitive(cfg, self._prim_rng, reservoir=self._reservoir)
        self._reservoir = None
        self.delay_steps = delay_steps

    def _make_lateral(self) -> None:
        c = self.cfg
        cfg = PrimitiveConfig(
            reservoir=ReservoirConfig(
                n_units=c.n_units,
                n_inputs=6,
                n_outputs=2,
                tau=c.lateral_tau,
                **c.reservoir_options(),  # type: ignore[arg-type]
            ),
            hebbian=HebbianConfig(
                eta=_eta(c.lateral_eta, c.n_units, LATERAL_ETA_AT_100),
                exploration_sigma=c.lateral_sigma,
                delay_steps=2 if c.delay_steps is None else c.delay_steps,
                anneal_steps=(c.anneal_steps or 4000.0) if c.annealed else None,
            ),
            schedule=ScheduleConfig(
                washout_steps=c.washout_steps, learning_s=c.learning_s, testing_s=c.testing_s
            ),
            output_offset=(0.0, 0.0),
            output_min=(-c.tilt_max_rad, -c.tilt_max_rad),
            output_max=(c.tilt_max_rad, c.tilt_max_rad),
            input_scales=(1.0, 1.0, 1.0, 1.0, 2.0, 2.0),
        )
        _, lat_rng = self._bump_rng.spawn(2)
        self.lateral_primitive = SensorimotorPrimitive(cfg, lat_rng)

    def _lateral_step(self, est, att: AttitudeThrust) -> AttitudeThrust:
        """Roll/pitch from the lateral primitive; yaw and thrust from the PID's ``att``. Roll
        accelerates east, pitch north (negative): each channel is rewarded on its own axis, with
        no sign prior."""
        prim = self.lateral_primitive
        assert prim is not None
        n, e = float(est.pos_ned_m[0]), float(est.pos_ned_m[1])
        vn, ve = float(est.vel_ned_mps[0]), float(est.vel_ned_mps[1])
        an, ae = float(est.accel_ned_mps2[0]), float(est.accel_ned_mps2[1])
        sp_n, sp_e = self.lateral.cfg.north_sp_m, self.lateral.cfg.east_sp_m
        reward = np.array([ae * np.sign(sp_e - e), an * np.sign(sp_n - n)])
        roll, pitch = prim.step(np.array([n, e, vn, ve, an, ae]), reward)
        if float(est.agl_m) < 0.3:  # on the ground: level (no learning signal there anyway)
            roll = pitch = 0.0
        return AttitudeThrust(float(roll), float(pitch), att.yaw_rad, att.thrust_norm)

    def set_thrust_model(self, model: ThrustModel) -> None:
        """The learner keeps thinking in our F450's thrust (its priors, the bump, exploration
        are in those units); its command is mapped onto the vehicle's model relative to hover,
        so a vehicle that hovers at 0.5 with no dead band gets the same lift per unit."""
        self.thrust_model = model
        self.lateral.set_thrust_model(model)

    def reset(self, estimate) -> None:
        self.lateral.reset(estimate)

    def halted(self, t_s: float) -> bool:
        return any(t0 <= t_s < t0 + d for t0, d in self.cfg.halts)

    def step(self, est, t_s: float) -> tuple[AttitudeThrust, dict[str, float]]:
        if self.cfg.halts and self._last is not None and self.halted(t_s):
            # "halting controller execution ..., propagating the last motor command emitted"
            cmd, signals = self._last
            return cmd, {**signals, "halted": 1.0}
        if self.lateral_primitive is not None:
            att, _ = self.lateral.step(est, t_s)
            cmd = self._lateral_step(est, att)
            prim = self.lateral_primitive
            signals = {name: float("nan") for name in self.signal_names}
            signals.update(
                smp_phase=_PHASE_CODE[prim.phase], alt_sp_m=self.cfg.alt_sp_m,
                smp_thrust=att.thrust_norm, w_out_norm=float(np.linalg.norm(prim.W_out)),
                smp_y=cmd.roll_rad, modulator=float(prim.learner.modulator[0]), halted=0.0,
                delay_steps=float(prim.config.hebbian.delay_steps),
            )  # fmt: skip
            self._last = (cmd, signals)
            return cmd, signals
        roll, pitch, yaw = self.lateral.attitude_step(est, t_s)  # thrust is ours
        p = float(est.agl_m)
        v = -float(est.vel_ned_mps[2])
        a = -float(est.accel_ned_mps2[2])
        reward = hover_reward(a, p, self.cfg.alt_sp_m)
        if self.primitive is None:  # delay estimation: bump, record, then build the learner
            assert self._bump is not None
            k = len(self._bump_cmd)
            self._bump_acc.append(a)  # observation at tick k, before command k is sent
            if k < len(self._bump):
                thrust = float(self._bump[k])
                self._bump_cmd.append(thrust)
                y, phase, mod, w = thrust - self.cfg.thrust_offset, BUMP_CODE, 0.0, 0.0
            else:
                self._end_bump_round(t_s)
                if self.primitive is None:  # not significant yet: this step starts a new round
                    thrust = float(self._bump[k])
                    self._bump_cmd.append(thrust)
                    y, phase, mod, w = thrust - self.cfg.thrust_offset, BUMP_CODE, 0.0, 0.0
        if self.primitive is not None:
            prim = self.primitive
            phase = _PHASE_CODE[prim.phase]  # the phase this step runs in
            thrust = float(prim.step(np.array([p, v, a]), reward)[0])
            y = float(prim.last_readout[0])
            mod = float(prim.learner.modulator[0])
            w = _norm(prim.W_out)
        if phase != self._last_phase:
            if phase in _PHASE_NAMES:
                _say(f"[t={t_s:.1f} s] {_PHASE_NAMES[phase]}: |W_out| = {w:.4f}, height {p:.2f} m")
            self._last_phase = phase
        self._status_reward += reward
        self._status_steps += 1
        if t_s >= self._next_status_s:  # a person watching sees it learn, once a minute
            self._next_status_s += STATUS_EVERY_S
            mean = self._status_reward / self._status_steps
            self._status_reward, self._status_steps = 0.0, 0
            _say(f"[t={t_s:.0f} s] {_PHASE_NAMES.get(phase, 'delay bump')}: mean reward "
                 f"{mean:+.2f} over the last {STATUS_EVERY_S:g} s, |W_out| = {w:.4f}, "
                 f"height {p:.2f} m")  # fmt: skip
        signals = {
            "smp_phase": phase, "alt_sp_m": self.cfg.alt_sp_m, "smp_y": y, "smp_thrust": thrust,
            "reward": reward, "modulator": mod, "w_out_norm": w,
            "delay_steps": float(self.delay_steps), "halted": 0.0,
        }  # fmt: skip
        if self.cfg.states_path and self.primitive is not None:
            k = self._n_steps
            if phase == _PHASE_CODE[LearningPhase.TESTING] or k % self.cfg.states_every == 0:
                self._states.append(self.primitive.reservoir.r.astype(np.float32))
                self._state_rows.append((t_s, phase, p, thrust))
        self._n_steps += 1
        vehicle_thrust = self.thrust_model.from_model(thrust, REFERENCE_THRUST)
        cmd = AttitudeThrust(roll, pitch, yaw, vehicle_thrust)
        self._last = (cmd, signals)
        return cmd, signals

    def close(self) -> None:
        if self.cfg.save_path and self.primitive is not None:
            self.primitive.save(Path(self.cfg.save_path))
        if self.cfg.states_path and self._states:
            self.save_states(self.cfg.states_path)

    def recorded_states(self) -> np.ndarray:
        """The reservoir states recorded so far (rows x N, float32; see ``states_path``)."""
        n = self.primitive.reservoir.config.n_units if self.primitive is not None else 0
        return np.array(self._states, dtype=np.float32).reshape(-1, n)

    def save_states(self, path: str | Path) -> Path:
        """Reservoir states as ``r`` (rows x N, float32) with ``t_s``, ``phase`` (0 washout,
        1 learning, 2 testing), ``agl_m``, ``thrust`` per row (``numpy.load`` reads it)."""
        rows = np.array(self._state_rows, dtype=float).reshape(-1, 4)
        r = self.recorded_states()
        path = Path(path)
        # float32 states hardly compress (-11 %) and compressing cost ~0.1 s at the end of a run
        np.savez(path, r=r, t_s=rows[:, 0], phase=rows[:, 1], agl_m=rows[:, 2], thrust=rows[:, 3])
        return path


def _norm(w: np.ndarray) -> float:
    """``np.linalg.norm(w)`` (Frobenius) without its argument handling: the same dot product
    and correctly rounded square root, so the same bits."""
    flat = w.ravel(order="K")
    return math.sqrt(flat.dot(flat))


#: the learner's phase codes (``smp_phase`` in the log) as fly says them
_PHASE_NAMES = {0.0: "washout", 1.0: "learning (EH)", 2.0: "test (eta = 0)", 3.0: "done"}
#: sim seconds between the learner's status lines (what ``sitl run`` shows while it learns)
STATUS_EVERY_S = 60.0


def _say(text: str) -> None:
    print(f"fly smp: {text}", file=sys.stderr, flush=True)


#: the numeric reservoir flags: (SmpConfig field, metavar, help); ``--scaling`` is the other
_RESERVOIR_NUMBER_FLAGS = (
    ("gain", "G", "g, spectral radius / gain"),
    ("connectivity", "P", "probability of a recurrent connection"),
    ("input_weight_scale", "S", "W_in ~ N(0, S)"),
    ("feedback_scale", "S", "W_f ~ U(-S, S)"),
    ("bias_scale", "S", "W_bias = S U(-1, 1)"),
    ("state_noise", "S", "state noise U(-S, S) (paper 0.1; authors' code 0.01-0.05)"),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = SmpConfig()
    g = p.add_argument_group("SMP (reservoir + exploratory Hebbian learning on thrust)")
    g.add_argument(
        "--setpoint-alt",
        type=float,
        default=d.alt_sp_m,
        metavar="M",
        help="height above ground the reward refers to [m]",
    )
    g.add_argument(
        "--units",
        type=int,
        default=d.n_units,
        metavar="N",
        help="reservoir size N (paper: 20 or 100)",
    )
    g.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of reservoir, bump and exploration (default: $SITL_SEED, which sitl run "
        "sets to the run's seed, else 0)",
    )
    g.add_argument(
        "--thrust-offset",
        type=float,
        default=d.thrust_offset,
        metavar="NORM",
        help="thrust offset prior bridging the dead band [0..1]",
    )
    g.add_argument(
        "--delay",
        default=str(d.delay_steps),
        metavar="T|auto",
        help="reward delay T in control steps, or 'auto' to bump and estimate it",
    )
    g.add_argument("--washout-steps", type=int, default=d.washout_steps)
    g.add_argument(
        "--explore-ramp-s",
        type=float,
        default=d.exploration_ramp_s,
        metavar="S",
        help="ramp exploration down to 0 over the last S seconds of learning "
        "(default: %(default)s)",
    )
    g.add_argument(
        "--eligibility-window",
        type=int,
        default=d.eligibility_window,
        metavar="W",
        help="credit the lags T-W+1..T (averaged) instead of T alone (default: %(default)s)",
    )
    g.add_argument(
        "--learn-s",
        type=float,
        default=d.learning_s,
        metavar="S",
        help="learning phase duration [s]; then learning is clamped (testing)",
    )
    g.add_argument(
        "--constant-eta",
        action="store_true",
        help="no eta annealing (the paper's constant learning rate)",
    )
    g.add_argument(
        "--eta", type=float, default=None, help="EH learning rate eta_0 (default 2e-4 x 100/N)"
    )
    g.add_argument("--sigma", type=float, default=d.sigma, help="exploration noise sigma on thrust")
    g.add_argument(
        "--input-scales",
        default=",".join(f"{x:g}" for x in d.input_scales or ()),
        metavar="P,V,A",
        help="divisors of the reservoir inputs (p [m], v [m/s], a [m/s^2])",
    )
    g.add_argument(
        "--lateral",
        choices=("pid", "smp"),
        default=d.lateral,
        help="pid: learn thrust, PID roll/pitch (default); smp: learn roll/pitch, PID thrust",
    )
    g.add_argument("--lateral-sigma", type=float, default=d.lateral_sigma, metavar="RAD")
    g.add_argument("--lateral-eta", type=float, default=None)
    g.add_argument("--tau", type=float, default=d.tau, help="hover reservoir leak rate tau (prior)")
    r = p.add_argument_group("reservoir (ReservoirConfig; both primitives)")
    r.add_argument(
        "--scaling",
        choices=("spectral", "paper"),
        default=d.scaling,
        help="lambda = g / measured spectral radius (authors' code) or g / sqrt(pN) (paper)",
    )
    for field, metavar, text in _RESERVOIR_NUMBER_FLAGS:
        r.add_argument(
            "--" + field.replace("_", "-"), type=float, default=getattr(d, field),
            metavar=metavar, help=text,
        )  # fmt: skip
    g.add_argument(
        "--anneal-steps",
        type=float,
        default=None,
        metavar="STEPS",
        help="eta annealing eta_0 / (1 + t/STEPS) (default 4000; see --constant-eta)",
    )
    g.add_argument(
        "--direct-readout",
        action="store_true",
        help="hover readout on [r; u; 1], EH learning the direct input weights with W_out "
        "(a variant; the paper reads out r only)",
    )
    g.add_argument(
        "--weight-norm-bound",
        type=float,
        default=None,
        metavar="B",
        help="bound |W_out| of the hover readout: eta x (1 - |W_out| / B), 0 beyond B "
        "(default: unbounded, the paper's rule)",
    )
    g.add_argument(
        "--halt",
        action="append",
        default=[],
        metavar="T_S:DUR_S",
        help="halt the controller at T_S for DUR_S seconds, holding the last command "
        "(repeatable; the in-controller variant of the controller_pause event)",
    )
    g.add_argument(
        "--states",
        default=None,
        metavar="FILE.npz",
        help="write reservoir states at the end (default with --log: LOG stem + .states.npz)",
    )
    g.add_argument(
        "--load",
        default=None,
        metavar="FILE.npz",
        help="fly a saved primitive frozen (no learning)",
    )
    g.add_argument(
        "--save",
        default=None,
        metavar="FILE.npz",
        help="save the primitive (weights + configuration) at the end",
    )


def _halts(items: list[str]) -> tuple[tuple[float, float], ...]:
    out = []
    for item in items:
        t0, _, dur = str(item).partition(":")
        try:
            out.append((float(t0), float(dur)))
        except ValueError:
            raise SystemExit(f"fly smp: --halt {item!r}: expected T_S:DUR_S") from None
    return tuple(out)


def build(args: argparse.Namespace) -> SmpPolicy:
    delay = None if str(args.delay).lower() == "auto" else int(args.delay)
    scales = tuple(float(x) for x in str(args.input_scales).split(","))
    if len(scales) != 3 or min(scales) <= 0:
        raise SystemExit("fly smp: --input-scales: expected three positive numbers P,V,A")
    log = getattr(args, "log", None)
    states = args.states
    save = args.save
    if log:
        stem = Path(log).with_suffix("")
        states = states or f"{stem}.states.npz"
        save = save or str(Path(log).parent / "primitive.npz")
    try:
        config = SmpConfig(
            alt_sp_m=args.setpoint_alt,
            n_units=args.units,
            seed=args.seed if args.seed is not None else int(os.environ.get("SITL_SEED", "0")),
            thrust_offset=args.thrust_offset,
            delay_steps=delay,
            washout_steps=args.washout_steps,
            eligibility_window=args.eligibility_window,
            exploration_ramp_s=args.explore_ramp_s,
            learning_s=args.learn_s,
            annealed=not args.constant_eta,
            eta=args.eta,
            sigma=args.sigma,
            input_scales=scales,  # type: ignore[arg-type]
            anneal_steps=args.anneal_steps,
            weight_norm_bound=args.weight_norm_bound,
            direct_readout=args.direct_readout,
            tau=args.tau,
            lateral=args.lateral,
            lateral_sigma=args.lateral_sigma,
            lateral_eta=args.lateral_eta,
            halts=_halts(args.halt),
            states_path=states,
            thrust_max=getattr(args, "max_thrust", 1.0),
            load_path=args.load,
            save_path=save,
            **{field: getattr(args, field) for field in SmpConfig.RESERVOIR_FIELDS},
        )
    except ValueError as exc:
        raise SystemExit(f"fly smp: {exc} (see fly smp --help)") from None
    return SmpPolicy(config)


ENTRY = register(
    PolicyEntry(
        name="smp",
        help="neural sensorimotor primitive: learn hover thrust online from scratch (EH)",
        description="Bootstrap hover with a reservoir readout on thrust learned by exploratory "
        "Hebbian learning (W_out = 0 at the start), PID lateral hold; or fly a saved primitive.",
        add_arguments=add_arguments,
        build=build,
    )
)
