"""A sensorimotor primitive: reservoir + exploratory Hebbian learner + schedule, one step per tick.

This is the object a controller (``fly smp``) owns. Per control tick it receives the raw sensory
inputs (hover: altitude, vertical velocity, vertical acceleration -- up positive) and the reward
computed from the same observation, and returns the motor command(s):

    command = clip(output_offset + y_noisy, output_min, output_max)

The offset is the paper's one structural prior (a thrust offset bridging the dead band). The
readout W_out starts at zero, so before learning the command is the offset alone.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from .config import (
    HebbianConfig,
    PrimitiveConfig,
    ReservoirConfig,
    ScheduleConfig,
    from_dict,
    to_dict,
)
from .hebbian import ExploratoryHebbian
from .reservoir import Reservoir, read_metadata
from .schedule import LearningPhase, Schedule


class SensorimotorPrimitive:
    """Reservoir-based primitive learning online with EH (or flown frozen after loading).

    ``rng`` is split into independent child generators for the reservoir (weights, state noise)
    and the learner (exploration noise), so e.g. changing the exploration sigma does not change
    the reservoir instance drawn for a seed."""

    def __init__(
        self,
        config: PrimitiveConfig,
        rng: np.random.Generator,
        reservoir: Reservoir | None = None,
        trace_steps: int | None = None,
    ) -> None:
        self.config = config
        self._trace_steps = trace_steps
        """The learner's ring buffer length (None: the configured lags' own): room for a delay
        :meth:`set_delay` may lengthen."""
        res_rng, eh_rng = rng.spawn(2)
        self.reservoir = (
            reservoir if reservoir is not None else Reservoir(config.reservoir, res_rng)
        )
        if self.reservoir.config != config.reservoir:
            raise ValueError("reservoir configuration differs from config.reservoir")
        rc = config.reservoir
        self.learner = self._make_learner(eh_rng)
        self.schedule = Schedule(config.schedule, config.hebbian)
        self._in_scale = 1.0 / np.asarray(config.input_scales, dtype=float)
        self._offset = np.asarray(config.output_offset, dtype=float)
        self._lo = np.asarray(config.output_min, dtype=float)
        self._hi = np.asarray(config.output_max, dtype=float)
        # one readout (hover thrust): offset, noise and clip in python floats (same numbers)
        self._scalar = rc.n_outputs == 1
        self._offset0 = float(self._offset[0])
        self._lo0, self._hi0 = float(self._lo[0]), float(self._hi[0])
        self.step_count = 0
        self.frozen = False
        """If True: no learning and no exploration whatever the schedule says (fly a primitive)."""
        self.adaptation: tuple[float, float] | None = None
        """(eta, sigma_scale) that override the schedule and ``frozen`` while set: learning
        re-enabled after the bootstrap (``fly smp --relearn``), e.g. when the payload changes."""
        self.last_readout = np.zeros(rc.n_outputs)
        """Clean readout y of the last step."""
        self.last_command = self._offset.copy()

    @property
    def phase(self) -> LearningPhase:
        if self.adaptation is not None:
            return LearningPhase.LEARNING
        return LearningPhase.TESTING if self.frozen else self.schedule.phase(self.step_count)

    @property
    def W_out(self) -> np.ndarray:  # noqa: N802 - the paper's name
        return self.reservoir.W_out

    def step(self, inputs: np.ndarray, reward: float | np.ndarray | None = None) -> np.ndarray:
        """One control tick. ``reward`` P_t is computed from the same observation as ``inputs``;
        it credits the action sent T ticks ago. Returns the command (a new array)."""
        t = self.step_count
        if self.adaptation is not None:
            eta, sigma_scale = self.adaptation
        else:
            eta = 0.0 if self.frozen else self.schedule.eta(t)
            sigma_scale = 0.0 if self.frozen else self.schedule.exploration_scale(t)
        res = self.reservoir
        if reward is not None:
            self.learner.learn(reward, res.W_readout, eta)
        y = res.step(inputs, self._in_scale)
        self.last_readout = y.copy()
        noise = sigma_scale > 0.0
        readout_state = res.readout_state()
        if self._scalar:
            yn = self.learner.explore_scalar(float(y[0]), readout_state, noise, sigma_scale)
            self.reservoir.set_feedback(yn)
            self.last_command = np.array([clip(self._offset0 + yn, self._lo0, self._hi0)])
        else:
            y_noisy = self.learner.explore(y, readout_state, noise, sigma_scale)
            self.reservoir.set_feedback(y_noisy)
            self.last_command = np.clip(self._offset + y_noisy, self._lo, self._hi)
        self.step_count += 1
        return self.last_command.copy()

    def freeze(self) -> None:
        """Clamp learning and exploration for good (testing / flying a learned primitive)."""
        self.frozen = True

    # -- parameters as a flat vector (policy search) ---------------------------------------------

    def get_params(self) -> np.ndarray:
        """W_out flattened, followed by W_direct flattened if the direct readout is on."""
        res = self.reservoir
        if not res.config.direct_readout:
            return res.W_out.ravel().copy()
        return np.concatenate([res.W_out.ravel(), res.W_direct.ravel()])

    def set_params(self, theta: np.ndarray) -> None:
        res = self.reservoir
        theta = np.asarray(theta, dtype=float).ravel()
        n_out = res.W_out.size
        n_all = n_out + (res.W_direct.size if res.config.direct_readout else 0)
        if theta.size != n_all:
            raise ValueError(
                f"expected {n_all} parameters (W_out {res.W_out.shape}"
                + (f" + W_direct {res.W_direct.shape}" if n_all > n_out else "")
                + f"), got {theta.size}"
            )
        res.W_out[...] = theta[:n_out].reshape(res.W_out.shape)
        if n_all > n_out:
            res.W_direct[...] = theta[n_out:].reshape(res.W_direct.shape)

    def enable_direct_readout(self) -> None:
        """Add the readout of the scaled inputs [u; 1] (``ReservoirConfig.direct_readout``),
        at W_direct = 0 so the primitive flies as before; ``get_params`` then includes it (the
        start of a policy search over both). A new learner (filters and trace reset) then
        learns W_out and W_direct together, should learning go on."""
        self.reservoir.enable_direct_readout()
        self.config = replace(self.config, reservoir=self.reservoir.config)
        self.learner = self._make_learner(self.learner.rng)

    def _make_learner(self, rng: np.random.Generator) -> ExploratoryHebbian:
        """EH over what the readout reads: r (N), or [r; u; 1] with the direct readout."""
        rc = self.config.reservoir
        n = rc.n_units + (rc.n_inputs + 1 if rc.direct_readout else 0)
        return ExploratoryHebbian(
            self.config.hebbian, n, rc.n_outputs, rng, capacity=self._trace_steps
        )

    def set_delay(self, delay_steps: int, eligibility_lags: tuple[int, ...] | None) -> None:
        """Credit the actions of ``delay_steps`` (and ``eligibility_lags``) ago from now on: the
        delay found online. The saved configuration carries the latest delay."""
        hebbian = replace(
            self.config.hebbian, delay_steps=delay_steps, eligibility_lags=eligibility_lags
        )
        self.learner.set_config(hebbian)
        self.config = replace(self.config, hebbian=hebbian)

    # -- persistence ------------------------------------------------------------------------------

    def save(self, path: str | os.PathLike[str], include_state: bool = False) -> Path:
        """Weights + full primitive configuration in one ``.npz``. By default without the
        reservoir state: a loaded primitive starts from rest and runs its washout."""
        return self.reservoir.save(
            path, include_state=include_state, metadata={"primitive": to_dict(self.config)}
        )

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        rng: np.random.Generator,
        frozen: bool = True,
        trace_steps: int | None = None,
    ) -> SensorimotorPrimitive:
        """Load a saved primitive; ``frozen=True`` (default) flies it without learning."""
        meta = read_metadata(path)
        if "primitive" not in meta:
            raise ValueError(f"{path}: no primitive configuration stored (a bare reservoir?)")
        config = from_dict(PrimitiveConfig, meta["primitive"])  # type: ignore[arg-type]
        res_rng, _ = rng.spawn(2)
        reservoir = Reservoir.load(path, res_rng)
        prim = cls(config, rng, reservoir=reservoir, trace_steps=trace_steps)
        prim.frozen = frozen
        return prim


def clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float64, exactly: NaN propagates, and at a bound the bound is returned
    (``min(max(x, lo), hi)`` would keep -0.0 against a bound of 0.0)."""
    m = x if (x != x or x > lo) else lo
    return m if (m != m or m < hi) else hi


def hover_config(
    n_units: int = 100,
    delay_steps: int = 2,
    thrust_offset: float = 0.5,
    annealed: bool = True,
    eta: float | None = None,
    sigma: float | None = None,
    anneal_steps: float | None = None,
    input_scales: tuple[float, float, float] | None = None,
    tau: float = 0.1,
    eligibility_lags: tuple[int, ...] | None = None,
    reservoir_options: Mapping[str, object] | None = None,
    weight_norm_bound: float | None = None,
    **schedule: object,
) -> PrimitiveConfig:
    """The vertical-axis (hover) primitive: inputs (p [m], v [m/s], a [m/s^2], up positive),
    one thrust readout in [0, 1] on top of ``thrust_offset``.

    Tuned on the quadrotor-like point mass (``PointMassConfig.quad_hover``; measured numbers in
    the package report): input scales (0.3 m, 1 m/s, 5 m/s^2) so that a few decimetres of
    altitude error move the reservoir state as much as the other inputs -- without it the learned
    readout has too little position gain and, once frozen, hovers tens of centimetres off the
    setpoint; eta 2e-4 (N = 100; scaled by 100/N so the readout changes at the same rate for
    other N); exploration sigma 0.15.

    ``annealed=True`` (our default, a deviation from the paper's constant eta, using the authors'
    code option): eta_t = eta_0 / (1 + t / 4000) -- the learner's integral-like tracking fades
    during learning so the frozen readout holds the setpoint by itself (test RMSE about halves).

    ``reservoir_options``: further :class:`ReservoirConfig` fields (gain, scaling, state noise,
    weight scales); unset ones keep that class's defaults. ``weight_norm_bound``:
    :attr:`HebbianConfig.weight_norm_bound` (``None``: unbounded).
    """
    return PrimitiveConfig(
        reservoir=ReservoirConfig(
            n_units=n_units,
            n_inputs=3,
            n_outputs=1,
            tau=tau,
            **dict(reservoir_options or {}),  # type: ignore[arg-type]
        ),
        hebbian=HebbianConfig(
            eta=(2e-4 * 100.0 / n_units) if eta is None else eta,
            exploration_sigma=0.15 if sigma is None else sigma,
            delay_steps=delay_steps,
            anneal_steps=(anneal_steps or 4000.0) if annealed else None,
            eligibility_lags=eligibility_lags,
            weight_norm_bound=weight_norm_bound,
        ),
        schedule=ScheduleConfig(**schedule),  # type: ignore[arg-type]
        output_offset=(thrust_offset,),
        output_min=(0.0,),
        output_max=(1.0,),
        input_scales=(0.3, 1.0, 5.0) if input_scales is None else tuple(input_scales),
    )
