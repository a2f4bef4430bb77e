"""Neural sensorimotor primitives: reservoir computing + online learning (no framework, numpy).

Modules:
    config        frozen dataclasses with documented defaults (JSON round trip)
    reservoir     leaky-integrator ESN, readouts, efference copy, .npz save/load
    hebbian       exploratory Hebbian (reward-modulated) readout learning
    rewards       hover reward P = a sgn(e), RMSE, episode costs
    schedule      washout / learning / testing phases
    delay         "bump" excitation and cross-correlation delay estimate
    regression    ridge regression and RLS / FORCE readouts
    policy_search PI^BB and diagonal CMA-ES (ask/tell)
    primitive     SensorimotorPrimitive: everything above behind one step()
    pointmass     the authors' point-mass sandbox and a quadrotor-like hover variant

Imports nothing of ``harness`` or ``aircraft`` (the controller may run on a companion computer).
"""

from .config import (
    CmaConfig,
    HebbianConfig,
    PiBBConfig,
    PrimitiveConfig,
    ReservoirConfig,
    ScheduleConfig,
)
from .delay import DelayEstimate, bump_sequence, estimate_delay
from .hebbian import ExploratoryHebbian
from .policy_search import DiagonalCma, PiBB, optimise
from .primitive import SensorimotorPrimitive
from .regression import RecursiveLeastSquares, force_learner, ridge_fit
from .reservoir import Reservoir, ReservoirFileError
from .rewards import episode_cost, hover_reward, rmse
from .schedule import LearningPhase, Schedule

__all__ = [
    "CmaConfig",
    "DelayEstimate",
    "DiagonalCma",
    "ExploratoryHebbian",
    "HebbianConfig",
    "LearningPhase",
    "PiBB",
    "PiBBConfig",
    "PrimitiveConfig",
    "RecursiveLeastSquares",
    "Reservoir",
    "ReservoirConfig",
    "ReservoirFileError",
    "Schedule",
    "ScheduleConfig",
    "SensorimotorPrimitive",
    "bump_sequence",
    "episode_cost",
    "estimate_delay",
    "force_learner",
    "hover_reward",
    "optimise",
    "ridge_fit",
    "rmse",
]
