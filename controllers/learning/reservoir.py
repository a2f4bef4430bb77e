"""Leaky-integrator echo-state reservoir with linear readouts (paper section IV.B).

    dx_t    = lambda W_res r_t + W_in u_t + W_f z_t + W_bias
    x_{t+1} = (1 - tau) x_t + tau dx_t
    r_{t+1} = tanh(x_{t+1}) + nu_state,      nu_state ~ U(-a, a)
    y_{t+1} = W_out r_{t+1}                  (+ W_direct [u_t; 1] with ``direct_readout``)

z_t is the efference copy of the readout fed back into the reservoir. By default it is the clean
readout y_t; a learner that adds exploration noise sets it to the *noisy* readout with
``set_feedback`` (the authors' code feeds back z_noisy, so the reservoir "knows" what was sent).

Why plain numpy and dense matrices: at N <= 100 a dense mat-vec is ~1 us, cheaper than any sparse
format's overhead; the whole step is ~10 us (benchmarks/bench_reservoir.py). The hot path
allocates nothing except the state-noise draw.
"""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from .config import ReservoirConfig, from_json, to_json

FORMAT_VERSION = 1
_WEIGHTS = ("W_res", "W_in", "W_f", "W_bias", "W_out")
_STATE = ("x", "r", "z_fb")


class ReservoirFileError(ValueError):
    """A saved reservoir file is missing, malformed or inconsistent with its configuration."""


def sparse_normal_matrix(n: int, p: float, rng: np.random.Generator) -> np.ndarray:
    """N x N matrix with each entry nonzero with probability p, nonzero entries ~ N(0, 1)."""
    mask = rng.random((n, n)) < p
    values = rng.standard_normal((n, n))
    return np.where(mask, values, 0.0)


def spectral_radius(matrix: np.ndarray) -> float:
    """Largest absolute eigenvalue."""
    if matrix.size == 0:
        return 0.0
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def make_recurrent(
    config: ReservoirConfig, rng: np.random.Generator, max_tries: int = 100
) -> tuple[np.ndarray, float]:
    """Draw the raw recurrent matrix W_res and its scale lambda.

    ``scaling="paper"``: lambda = g / sqrt(pN) (the paper's formula: the circular-law estimate of
    the spectral radius of a sparse N(0,1) matrix is sqrt(pN)).
    ``scaling="spectral"``: lambda = g / rho(W_res) so that rho(lambda W_res) == g exactly (the
    authors' code). A sparse draw at small N can be nilpotent (rho = 0, e.g. a feed-forward
    graph); then it cannot be normalised and is redrawn from the same generator (deterministic).
    """
    n, p, g = config.n_units, config.connectivity, config.gain
    for _ in range(max_tries):
        w = sparse_normal_matrix(n, p, rng)
        if config.scaling == "paper":
            return w, g / np.sqrt(p * n)
        rho = spectral_radius(w)
        if rho > 1e-9:
            return w, g / rho
        if g == 0.0:
            return w, 0.0
    raise RuntimeError(f"could not draw a non-nilpotent {n}x{n} matrix with p={p}")


class Reservoir:
    """A leaky-integrator ESN with Y linear readouts W_out (Y x N), initially zero.

    Build with ``Reservoir(config, rng)``; every random draw (weights and state noise) comes from
    ``rng``, so the same seed gives bit-identical weights and trajectories.
    """

    def __init__(self, config: ReservoirConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        n, u, y = config.n_units, config.n_inputs, config.n_outputs
        self.W_res, self.lam = make_recurrent(config, rng)
        if config.input_distribution == "normal":
            self.W_in = rng.normal(0.0, config.input_scale, (n, u))
        else:
            self.W_in = rng.uniform(-config.input_scale, config.input_scale, (n, u))
        self.W_f = rng.uniform(-config.feedback_scale, config.feedback_scale, (n, y))
        self.W_bias = config.bias_scale * rng.uniform(-1.0, 1.0, n)
        self.W_out = np.zeros((y, n))
        self.W_direct = np.zeros((y, u + 1))
        """Readout weights on [u; 1], read only with ``config.direct_readout``."""
        if config.direct_readout:
            self._bind_readout()
        self.x = np.zeros(n)
        self.y = np.zeros(y)
        self.refresh()  # creates r and z_fb (views of the stacked step vector)

    # -- hot path -----------------------------------------------------------------------------

    def refresh(self) -> None:
        """Build the fused step matrix and buffers. Call after changing W_res, lam, W_in, W_f or
        W_bias (W_out may change at any time: it is read every step).

        Why fused: one mat-vec [tau lam W_res | tau W_in | tau W_f | tau W_bias] @ [r; u; z; 1]
        replaces four mat-vecs and their additions -- numpy call overhead, not flops, dominates
        at N <= 100. ``r`` and ``z_fb`` are views into the stacked vector, so nothing is copied.
        """
        c = self.config
        n, u, y = c.n_units, c.n_inputs, c.n_outputs
        old_r = np.array(getattr(self, "r", np.zeros(n)), dtype=float)
        old_z = np.array(getattr(self, "z_fb", np.zeros(y)), dtype=float)
        self._A = np.ascontiguousarray(self.lam * self.W_res)
        self._M = np.ascontiguousarray(
            c.tau * np.hstack([self._A, self.W_in, self.W_f, self.W_bias[:, None]])
        )
        self._v = np.zeros(n + u + y + 1)
        self._v[-1] = 1.0
        self.r = self._v[:n]
        self.r[:] = old_r
        self._u_view = self._v[n : n + u]
        self.z_fb = self._v[n + u : n + u + y]
        self.z_fb[:] = old_z
        self._tmp = np.empty(n)
        self._one_minus_tau = 1.0 - c.tau
        self._noise_lo, self._noise_hi = -c.state_noise, c.state_noise
        self._direct = c.direct_readout

    def step(self, u: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
        """Advance one step with input u (U,); returns the clean readout y = W_out r (Y,)
        (+ W_direct [u; 1] with ``config.direct_readout``).

        ``scale``: optional per-input factors, u * scale written straight into the step vector
        (what a primitive's input scaling needs, in one numpy call instead of two).
        The returned array is the reservoir's own buffer (``self.y``), overwritten next step:
        copy it if you keep it. After the step ``z_fb`` is reset to y; call ``set_feedback`` to
        feed back something else (e.g. the noisy readout) on the next step.
        """
        if scale is None:
            self._u_view[:] = u
        else:
            np.multiply(u, scale, out=self._u_view)
        tmp = np.dot(self._M, self._v, out=self._tmp)  # tau * dx (uses r_t, u_t, z_t)
        x = self.x
        x *= self._one_minus_tau
        x += tmp
        r = np.tanh(x, out=self.r)
        if self._noise_hi > 0.0:
            r += self.rng.uniform(self._noise_lo, self._noise_hi, r.shape[0])
        np.dot(self.W_out, r, out=self.y)
        if self._direct:
            wd = self.W_direct
            self.y += wd[:, :-1] @ self._u_view + wd[:, -1]
        self.z_fb[:] = self.y
        return self.y

    def enable_direct_readout(self) -> None:
        """Switch on the readout of [u; 1] (``config.direct_readout``) with W_direct as it is
        (zero unless set): the outputs do not change until W_direct does."""
        self.config = replace(self.config, direct_readout=True)
        self._direct = True
        self._bind_readout()

    def _bind_readout(self) -> None:
        """With the direct readout, W_out and W_direct become views of one matrix
        ``[W_out | W_direct]`` (Y x (N + U + 1), :attr:`W_readout`), so that a learner can update
        the whole readout of :meth:`readout_state` in place."""
        self._W_both = np.hstack([self.W_out, self.W_direct])
        n = self.config.n_units
        self.W_out = self._W_both[:, :n]
        self.W_direct = self._W_both[:, n:]

    @property
    def W_readout(self) -> np.ndarray:  # noqa: N802 - the paper's W
        """The weights on :meth:`readout_state`, to be updated in place: ``W_out``, or
        ``[W_out | W_direct]`` (one array, whose views they are) with the direct readout."""
        return self._W_both if self._direct else self.W_out

    def readout_state(self) -> np.ndarray:
        """What the readout reads: r, or [r; u; 1] with the direct readout (a new array then;
        u as scaled into the last step)."""
        if not self._direct:
            return self.r
        return np.concatenate((self.r, self._u_view, (1.0,)))

    def set_feedback(self, z: np.ndarray | float) -> None:
        """What the readout feedback W_f z will see on the next step (the efference copy)."""
        self.z_fb[:] = z

    def run(self, inputs: np.ndarray) -> np.ndarray:
        """Drive with a (T, U) input sequence, clean readout fed back; returns states r (T, N)."""
        states = np.empty((len(inputs), self.config.n_units))
        for t, u in enumerate(inputs):
            self.step(u)
            states[t] = self.r
        return states

    def run_teacher_forced(self, inputs: np.ndarray, teacher: np.ndarray) -> np.ndarray:
        """Drive with inputs (T, U) while feeding back teacher outputs (T, Y) instead of the
        readout (teacher forcing: the standard way to record states for regression of a readout
        that is itself fed back). Row t of the result is r after step t, which saw teacher[t-1]."""
        states = np.empty((len(inputs), self.config.n_units))
        for t, u in enumerate(inputs):
            self.step(u)
            states[t] = self.r
            self.set_feedback(teacher[t])
        return states

    # -- state ----------------------------------------------------------------------------------

    def reset_state(self, x0: np.ndarray | None = None) -> None:
        """Zero (or set) the internal state; weights are untouched."""
        self.x[:] = 0.0 if x0 is None else x0
        self.r[:] = np.tanh(self.x)
        self.y[:] = 0.0
        self.z_fb[:] = 0.0

    @property
    def effective_recurrent(self) -> np.ndarray:
        """lambda W_res, the matrix actually applied to r."""
        return self._A

    @property
    def spectral_radius(self) -> float:
        """Measured spectral radius of lambda W_res."""
        return spectral_radius(self._A)

    # -- persistence ----------------------------------------------------------------------------

    def save(
        self,
        path: str | os.PathLike[str],
        include_state: bool = True,
        metadata: dict[str, object] | None = None,
    ) -> Path:
        """Write weights, lambda, configuration (JSON) and optionally the state to a ``.npz``.

        ``metadata`` (JSON-serialisable) is stored alongside, e.g. the enclosing primitive's
        configuration; read it back with ``read_metadata``. The generator is not saved: a loaded
        reservoir gets a fresh one (its state noise is a new draw, its weights are bit-identical).
        """
        path = Path(path)
        arrays: dict[str, np.ndarray] = {name: getattr(self, name) for name in _WEIGHTS}
        arrays["lam"] = np.array(self.lam)
        if self.config.direct_readout:
            arrays["W_direct"] = self.W_direct
        if include_state:
            arrays.update({name: getattr(self, name) for name in _STATE})
        arrays["config_json"] = np.array(to_json(self.config))
        arrays["format_version"] = np.array(FORMAT_VERSION)
        arrays["metadata_json"] = np.array(json.dumps(metadata or {}, sort_keys=True))
        with open(path, "wb") as f:  # np.savez would append ".npz" to other suffixes
            np.savez(f, **arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str], rng: np.random.Generator) -> Reservoir:
        """Read a file written by ``save``; validates keys, version, config and every shape."""
        path = Path(path)
        try:
            data = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise
        except Exception as exc:
            raise ReservoirFileError(f"{path}: not a readable .npz file ({exc})") from exc
        with data:
            files = set(data.files)
            required = {*_WEIGHTS, "lam", "config_json", "format_version"}
            missing = sorted(required - files)
            if missing:
                raise ReservoirFileError(f"{path}: missing array(s) {missing}")
            version = int(data["format_version"])
            if version != FORMAT_VERSION:
                raise ReservoirFileError(
                    f"{path}: format version {version}, this code reads {FORMAT_VERSION}"
                )
            try:
                config = from_json(ReservoirConfig, str(data["config_json"]))
            except (ValueError, TypeError, json.JSONDecodeError) as exc:
                raise ReservoirFileError(f"{path}: bad configuration: {exc}") from exc
            if config.direct_readout and "W_direct" not in files:
                raise ReservoirFileError(f"{path}: direct_readout is set but W_direct is missing")
            known = {*_WEIGHTS, *_STATE, "lam", "W_direct"}
            arrays = {name: np.array(data[name], dtype=float) for name in files & known}
        n, u, y = config.n_units, config.n_inputs, config.n_outputs
        shapes = {
            "W_res": (n, n),
            "W_in": (n, u),
            "W_f": (n, y),
            "W_bias": (n,),
            "W_out": (y, n),
            "W_direct": (y, u + 1),
            "lam": (),
            "x": (n,),
            "r": (n,),
            "z_fb": (y,),
        }
        for name, shape in shapes.items():
            if name in arrays and arrays[name].shape != shape:
                raise ReservoirFileError(
                    f"{path}: {name} has shape {arrays[name].shape}, config "
                    f"(N={n}, U={u}, Y={y}) needs {shape}"
                )
            if name in arrays and not np.all(np.isfinite(arrays[name])):
                raise ReservoirFileError(f"{path}: {name} contains non-finite values")
        self = cls.__new__(cls)
        self.config = config
        self.rng = rng
        for name in _WEIGHTS:
            setattr(self, name, arrays[name])
        self.lam = float(arrays["lam"])
        self.W_direct = arrays["W_direct"] if config.direct_readout else np.zeros((y, u + 1))
        if config.direct_readout:
            self._bind_readout()
        self.x = arrays.get("x", np.zeros(n))
        self.r = arrays.get("r", np.tanh(self.x))
        self.z_fb = arrays.get("z_fb", np.zeros(y))
        self.refresh()  # r and z_fb become views of the stacked step vector (values kept)
        self.y = self.W_out @ self.r
        return self


def read_metadata(path: str | os.PathLike[str]) -> dict[str, object]:
    """The ``metadata`` dict stored by ``Reservoir.save`` (empty if none)."""
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            if "metadata_json" not in data.files:
                return {}
            return json.loads(str(data["metadata_json"]))
    except FileNotFoundError:
        raise
    except Exception as exc:
        raise ReservoirFileError(f"{path}: cannot read metadata ({exc})") from exc
