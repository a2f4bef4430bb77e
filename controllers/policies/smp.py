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

The code lives in three modules, one concern each; the public names are re-exported here:
:mod:`~controllers.policies.smp_config` (:class:`SmpConfig`, the eta and eligibility rules),
:mod:`~controllers.policies.smp_policy` (:class:`SmpPolicy`: delay bump, hover and lateral
primitives, status lines, recorded states) and :mod:`~controllers.policies.smp_cli` (options,
``build``, the ``smp`` registration).
"""

from __future__ import annotations

from .smp_cli import ENTRY, add_arguments, build
from .smp_config import (
    HOVER_ETA_AT_100,
    LATERAL_ETA_AT_100,
    SmpConfig,
    eligibility_lags,
)
from .smp_policy import BUMP_CODE, STATUS_EVERY_S, SmpPolicy

__all__ = [
    "BUMP_CODE", "ENTRY", "HOVER_ETA_AT_100", "LATERAL_ETA_AT_100", "STATUS_EVERY_S",
    "SmpConfig", "SmpPolicy", "add_arguments", "build", "eligibility_lags",
]  # fmt: skip
