"""The directions ``sitl refine --subspace`` searches along instead of every weight of W_out:
``bias``, ``alt``, ``vel`` decoded from the primitive's states in one flight, ``in_alt``,
``in_vel`` through the direct readout of the inputs (W_direct, 0 in an EH-learned primitive).

Fewer, meaningful coordinates (thrust per metre of altitude error, per m/s of climb) let a
population of 8 make progress where 100 raw weights drown in noise (docs/results.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controllers.learning.policy_search import ReadoutSubspace
from controllers.policies.pid import PidConfig, PidPolicy
from controllers.policies.smp import SmpConfig, SmpPolicy

from .simplified_loop import recorded_flight

#: thrust change per unit of each subspace coordinate (``--subspace``): at the mean state, per
#: metre of altitude error, per m/s of climb rate (decoded from the states, or read straight from
#: the inputs through the direct readout: ``in_alt``, ``in_vel``)
SUBSPACE_SCALES = {"bias": 0.0003, "alt": 0.02, "vel": 0.01, "in_alt": 0.02, "in_vel": 0.01}
DIRECT_NAMES = ("in_alt", "in_vel")


def direct_rows(names: list[str], input_scales, alt_sp_m: float) -> np.ndarray:
    """Rows over W_direct (1 x [p, v, a, 1], inputs divided by ``input_scales``) for the
    ``in_*`` directions: ``in_alt`` = +scale thrust per metre below ``alt_sp_m`` (a -scale
    gain on p and +scale x alt_sp_m on the constant), ``in_vel`` = -scale thrust per m/s of
    climb."""
    rows = []
    for name in names:
        row = np.zeros(len(input_scales) + 1)
        k = SUBSPACE_SCALES[name]
        if name == "in_alt":
            row[0], row[-1] = -k * input_scales[0], k * alt_sp_m
        else:
            row[1] = -k * input_scales[1]
        rows.append(row)
    return np.array(rows)


def with_direct_readout(primitive: Path, out_dir: Path) -> Path:
    """A copy of ``primitive`` with the direct readout switched on (W_direct = 0: it flies the
    same), for the ``in_*`` directions."""
    policy = SmpPolicy(SmpConfig(load_path=str(primitive)))
    policy.primitive.enable_direct_readout()
    return policy.primitive.save(out_dir / f"{primitive.stem}-direct.npz")


def subspace_from_flight(
    primitive: Path,
    theta0: np.ndarray,
    names: list[str],
    seed: int,
    duration_s: float,
    halts,
    from_s: float,
    handover_s: float = 0.0,
) -> ReadoutSubspace:
    """:meth:`ReadoutSubspace.from_states` on the states of one episode flown with ``theta0``
    (from ``from_s``): ``alt`` decodes the altitude error setpoint - agl [m], ``vel`` the climb
    rate [m/s] (from agl, 1/36 s differences)."""
    alt_sp_m = SmpConfig.alt_sp_m
    pilot = PidPolicy(PidConfig(alt_sp_m=alt_sp_m)) if handover_s > 0 else None
    r, run = recorded_flight(
        primitive, seed, duration_s, halts, from_s, pilot, handover_s, theta=theta0
    )
    targets = {"alt": alt_sp_m - run["agl"], "vel": run["climb_mps"]}
    state_names = [n for n in names if n not in DIRECT_NAMES]
    scales = {name: SUBSPACE_SCALES[name] for name in state_names}
    sub = ReadoutSubspace.from_states(theta0, r, targets, scales)
    in_names = [n for n in names if n in DIRECT_NAMES]
    if not in_names:
        return sub
    # theta = [W_out, W_direct]: the state directions leave W_direct alone, the in_* ones W_out
    input_scales = SmpPolicy(SmpConfig(load_path=str(primitive))).primitive.config.input_scales
    rows_in = direct_rows(in_names, input_scales, alt_sp_m)
    basis = np.block([
        [sub.basis, np.zeros((sub.dim, rows_in.shape[1]))],
        [np.zeros((len(rows_in), theta0.size)), rows_in],
    ])  # fmt: skip
    theta0_all = np.concatenate([theta0, np.zeros(rows_in.shape[1])])
    return ReadoutSubspace(theta0_all, basis, [*sub.names, *in_names])
