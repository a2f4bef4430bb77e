"""The authors' point-mass sandbox, plus a quadrotor-like hover variant.

Authors' plant (paper's supplementary scripts): acceleration-controlled point mass,
    a = u / m,  v <- v (1 - friction) + a dt,  p <- p + v dt,  dt = 0.1, m = 1, friction = 1e-3,
    |u| <= 1; a variant adds a command lag of 1-2 steps and acceleration noise (std 0.02).

Hover variant (``PointMassConfig.quad_hover()``): one vertical axis with gravity, a ground at
p = 0, thrust in [0, 1] with a dead band (nothing happens below ``dead_band``), optional ground
effect, and hover at thrust ~0.65, like our JSBSim quadrotor. It checks that EH bootstraps hover
from W_out = 0 with only the thrust-offset prior, in about a second of CPU.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from .primitive import SensorimotorPrimitive
from .rewards import hover_reward, rmse
from .schedule import LearningPhase


@dataclass(frozen=True)
class PointMassConfig:
    dim: int = 1
    dt: float = 0.1
    mass: float = 1.0
    friction: float = 1e-3
    u_min: float = -1.0
    u_max: float = 1.0
    lag_steps: int = 0
    """Commands act this many control steps late (on top of the one-step sample delay)."""
    accel_noise: float = 0.0
    """Std of additive acceleration noise (authors' variant: 0.02)."""
    gravity: float = 0.0
    """Subtracted from the acceleration of the last axis (up positive)."""
    dead_band: float = 0.0
    """Commands below this produce no force; above it force = thrust_gain (u - db)/(1 - db)."""
    thrust_gain: float | None = None
    """None: force = u (authors' plant, signed). Else: unidirectional thrust as above."""
    ground: bool = False
    """A floor at p = 0 on the last axis (position and velocity clamped, no acceleration)."""
    ground_effect: float = 0.0
    """Extra thrust fraction at the ground, decaying as exp(-p / ge_height)."""
    ge_height: float = 0.3

    @staticmethod
    def quad_hover(**changes: object) -> PointMassConfig:
        """Vertical quadrotor stand-in at 36 Hz: hover at u = 0.65 above a dead band of 0.4
        (T/W 2.4), one step of motor lag, accel noise 0.05, ground effect 10 % near the floor."""
        hover_u, db, g = 0.65, 0.4, 9.81
        base = PointMassConfig(
            dim=1,
            dt=1.0 / 36.0,
            mass=1.0,
            friction=0.02,
            u_min=0.0,
            u_max=1.0,
            lag_steps=1,
            accel_noise=0.05,
            gravity=g,
            dead_band=db,
            thrust_gain=g * (1 - db) / (hover_u - db),
            ground=True,
            ground_effect=0.1,
            ge_height=0.3,
        )
        return replace(base, **changes)  # type: ignore[arg-type]


class PointMass:
    """Seeded plant; ``step(u)`` returns (p, v, a) after one dt, a being the acceleration that
    acted (what an accelerometer would report, gravity removed, up positive)."""

    def __init__(self, config: PointMassConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self.p = np.zeros(config.dim)
        self.v = np.zeros(config.dim)
        self.a = np.zeros(config.dim)
        self._queue: deque[np.ndarray] = deque(
            [np.zeros(config.dim)] * config.lag_steps, maxlen=config.lag_steps + 1
        )

    def reset(self, p0: np.ndarray | float = 0.0, v0: np.ndarray | float = 0.0) -> None:
        self.p[:] = p0
        self.v[:] = v0
        self.a[:] = 0.0

    def force(self, u: np.ndarray) -> np.ndarray:
        c = self.config
        u = np.clip(u, c.u_min, c.u_max)
        if c.thrust_gain is None:
            return u
        f = c.thrust_gain * np.maximum(0.0, u - c.dead_band) / (1.0 - c.dead_band)
        if c.ground_effect:
            f = f * (1.0 + c.ground_effect * np.exp(-max(self.p[-1], 0.0) / c.ge_height))
        return f

    def step(self, u: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self.config
        u_arr = np.array(u, dtype=float, ndmin=1)
        self._queue.append(u_arr if u_arr.shape == (c.dim,) else np.full(c.dim, u_arr[0]))
        u_now = self._queue.popleft()
        a = self.force(u_now) / c.mass
        a[-1] -= c.gravity
        if c.accel_noise:
            a = a + self.rng.normal(0.0, c.accel_noise, c.dim)
        v = self.v * (1.0 - c.friction) + a * c.dt
        p = self.p + v * c.dt
        if c.ground and p[-1] <= 0.0:
            p[-1] = 0.0
            v[-1] = max(v[-1], 0.0)
            a[-1] = (v[-1] - self.v[-1]) / c.dt if self.p[-1] > 0.0 else max(a[-1], 0.0)
        self.p, self.v, self.a = p, v, a
        return p.copy(), v.copy(), a.copy()


@dataclass
class HoverLog:
    altitude: np.ndarray
    velocity: np.ndarray
    accel: np.ndarray
    command: np.ndarray
    reward: np.ndarray
    w_norm: np.ndarray
    phase: list[LearningPhase] = field(repr=False)

    def phase_mask(self, phase: LearningPhase) -> np.ndarray:
        return np.array([ph is phase for ph in self.phase])

    def test_rmse(self, setpoint: float, last_s: float | None = None, hz: float = 36.0) -> float:
        alt = self.altitude[self.phase_mask(LearningPhase.TESTING)]
        if last_s is not None:
            alt = alt[-round(last_s * hz) :]
        return rmse(alt, setpoint)


def fly_hover(
    primitive: SensorimotorPrimitive,
    plant: PointMass,
    setpoint: float,
    n_steps: int,
    halts: list[tuple[int, int]] | None = None,
) -> HoverLog:
    """Run the hover loop: observe (p, v, a), reward P = a sgn(p_d - p), command thrust.

    ``halts``: (start_step, n_steps) windows in which the controller is halted and the last
    command is held (the paper's test perturbation); the primitive is not stepped meanwhile."""
    halted = np.zeros(n_steps, dtype=bool)
    for start, length in halts or []:
        halted[start : start + length] = True
    p = v = a = np.zeros(1)
    logs = {k: np.zeros(n_steps) for k in ("altitude", "velocity", "accel", "command", "reward")}
    w_norm = np.zeros(n_steps)
    phases: list[LearningPhase] = []
    command = np.asarray(primitive.last_command, dtype=float)
    for t in range(n_steps):
        reward = hover_reward(a[-1], p[-1], setpoint)
        if not halted[t]:
            command = primitive.step(np.array([p[-1], v[-1], a[-1]]), reward)
        p, v, a = plant.step(command[-1])
        logs["altitude"][t], logs["velocity"][t], logs["accel"][t] = p[-1], v[-1], a[-1]
        logs["command"][t], logs["reward"][t] = command[-1], reward
        w_norm[t] = float(np.linalg.norm(primitive.W_out))
        phases.append(primitive.phase)
    return HoverLog(**logs, w_norm=w_norm, phase=phases)
