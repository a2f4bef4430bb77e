"""``fly smp``'s policy: the neural sensorimotor primitive (reservoir + exploratory Hebbian
learning) on the thrust channel, as a :class:`~controllers.policies.base.Policy`.

Vertical axis (the paper's hover experiment V.A): reservoir inputs (p, v, a) = (height above
ground [m], climb rate [m/s], vertical acceleration up [m/s^2], gravity removed), one readout on
thrust, ``thrust = clip(thrust_offset + y_noisy)``, W_out = 0 at the start, reward
P = a sgn(alt_sp - p). Schedule: optional delay "bump" -> washout (300 steps) -> learning
(~547 s) -> testing (learning clamped). Roll / pitch / yaw come from the PID baseline's lateral
position hold (the paper: "the other controls are ... driven by e.g. a PID controller").
``lateral = "smp"`` learns roll/pitch with a second primitive instead.

A learned primitive is saved at ``close()`` (``--save``) and can be flown later without learning
(``--load``: frozen, washout only). ``--relearn`` re-enables learning in windows after the
bootstrap (:mod:`.smp_relearn`); ``--online-delay`` keeps estimating T in flight from the
exploration noise (:mod:`controllers.learning.online_delay`) and learns with the latest T.
Options: :mod:`controllers.policies.smp_config`; the command line:
:mod:`controllers.policies.smp_cli`.
"""

from __future__ import annotations

import copy
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..learning.config import HebbianConfig, PrimitiveConfig, ReservoirConfig, ScheduleConfig
from ..learning.delay import DelayEstimate, bump_sequence, estimate_delay
from ..learning.online_delay import OnlineDelayConfig, OnlineDelayEstimator
from ..learning.primitive import SensorimotorPrimitive, hover_config
from ..learning.reservoir import Reservoir
from ..learning.rewards import hover_reward
from ..learning.schedule import LearningPhase
from .base import REFERENCE_THRUST, AttitudeThrust, ThrustModel
from .pid import PidConfig, PidPolicy
from .smp_config import LATERAL_ETA_AT_100, SmpConfig, _eta, eligibility_lags
from .smp_relearn import Relearning

_PHASE_CODE = {
    LearningPhase.WASHOUT: 0.0,
    LearningPhase.LEARNING: 1.0,
    LearningPhase.TESTING: 2.0,
    LearningPhase.DONE: 3.0,
}
BUMP_CODE = -1.0


class SmpPolicy:
    """Hover primitive on thrust + PID lateral hold. Deterministic for a given ``seed``."""

    signal_names = (
        "smp_phase", "alt_sp_m", "smp_y", "smp_thrust", "reward", "modulator", "w_out_norm",
        "delay_steps", "halted",
    )  # fmt: skip

    def __init__(self, config: SmpConfig | None = None) -> None:
        self.cfg = config or SmpConfig()
        if self.cfg.online_delay:  # the estimate's own columns (the default log stays as it was)
            self.signal_names = (*SmpPolicy.signal_names, "delay_online_corr")
        self.online_delay: OnlineDelayEstimator | None = None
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
        self._relearning: Relearning | None = None  # built with the primitive (its eta, sigma)
        self._setup()

    def _setup(self) -> None:
        c = self.cfg
        self.lateral_primitive: SensorimotorPrimitive | None = None
        if c.lateral == "smp":
            self._make_lateral()
        if c.load_path is not None:
            self.primitive = SensorimotorPrimitive.load(
                c.load_path, self._prim_rng, frozen=True, trace_steps=self._trace_steps()
            )
            if c.direct_readout and not self.primitive.reservoir.config.direct_readout:
                # a loaded primitive flies as saved: the flag would be silently ignored
                raise ValueError(
                    f"--direct-readout: {c.load_path} has no direct readout (a loaded primitive "
                    "reads out as it was saved); leave the flag out, or add one with "
                    "sitl refine --subspace ...,in_alt,in_vel"
                )
            self.delay_steps = self.primitive.config.hebbian.delay_steps
            self._start_online_delay()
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
        self.primitive = SensorimotorPrimitive(
            cfg, self._prim_rng, reservoir=self._reservoir, trace_steps=self._trace_steps()
        )
        self._reservoir = None
        self.delay_steps = delay_steps
        self._start_online_delay()

    def _trace_steps(self) -> int | None:
        """Room in the EH trace for any delay the online estimate may find (None: off)."""
        return OnlineDelayConfig().max_lag + 1 if self.cfg.online_delay else None

    def _start_online_delay(self) -> None:
        if self.cfg.online_delay:
            cfg = OnlineDelayConfig(
                window_s=self.cfg.online_delay_window_s,
                control_hz=ScheduleConfig().control_hz,
            )
            self.online_delay = OnlineDelayEstimator(cfg, min(self.delay_steps, cfg.max_lag))

    def _track_delay(self, prim: SensorimotorPrimitive, accel_up_mps2: float, t_s: float) -> float:
        """Feed the online estimate this step's response and noise; adopt a new T. Returns the
        correlation at the current T (NaN before the first reading)."""
        est = self.online_delay
        assert est is not None
        nu = prim.learner.last_noise_scalar()
        if est.push(accel_up_mps2, 0.0 if nu is None else nu, nu is not None):
            self.delay_steps = est.lag
            prim.set_delay(est.lag, eligibility_lags(est.lag, self.cfg.eligibility_window))
            _say(f"[t={t_s:.1f} s] online delay estimate {est.profile()}")
        return est.peak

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

    def _relearn(self, prim: SensorimotorPrimitive, t_s: float) -> None:
        """Open or close a ``--relearn`` window (eta and sigma default to the primitive's own)."""
        if self._relearning is None:
            c, h = self.cfg, prim.config.hebbian
            sigma = h.exploration_sigma if c.relearn_sigma is None else c.relearn_sigma
            self._relearning = Relearning(
                c.relearn, eta=h.eta if c.relearn_eta is None else c.relearn_eta,
                sigma_scale=sigma / h.exploration_sigma if h.exploration_sigma > 0 else 0.0,
                ramp_s=c.exploration_ramp_s,
            )  # fmt: skip
        self._relearning.apply(prim, t_s)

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
            if k >= len(self._bump):  # a round is done: the learner, or another round
                self._end_bump_round(t_s)
            if self.primitive is None:  # still bumping (maybe the first step of a new round)
                thrust = float(self._bump[k])
                self._bump_cmd.append(thrust)
                y, phase, mod, w = thrust - self.cfg.thrust_offset, BUMP_CODE, 0.0, 0.0
        if self.primitive is not None:
            prim = self.primitive
            if self.cfg.relearn:
                self._relearn(prim, t_s)
            phase = _PHASE_CODE[prim.phase]  # the phase this step runs in
            thrust = float(prim.step(np.array([p, v, a]), reward)[0])
            y = float(prim.last_readout[0])
            mod = float(prim.learner.modulator[0])
            w = _norm(prim.W_out)
            corr = math.nan if self.online_delay is None else self._track_delay(prim, a, t_s)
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
        if self.cfg.online_delay:
            signals["delay_online_corr"] = corr if self.primitive is not None else math.nan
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
