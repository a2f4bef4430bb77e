"""``fly smp``: the neural sensorimotor primitive (reservoir + exploratory Hebbian learning), the
paper's hover learner, as a ``fly`` subcommand. This module is its public face: importing it
registers the ``smp`` subcommand (it is listed in ``controllers.policies.BUILTIN_MODULES``).

The code lives in three modules, one concern each; the public names are re-exported here:
:mod:`~controllers.policies.smp_config` (:class:`SmpConfig`, the eta and eligibility rules),
:mod:`~controllers.policies.smp_policy` (:class:`SmpPolicy`: what it learns and flies, the delay
bump, hover and lateral primitives, status lines, recorded states) and
:mod:`~controllers.policies.smp_cli` (options, ``build``, the ``smp`` registration).
"""

from __future__ import annotations

from .smp_cli import ENTRY, add_arguments, build
from .smp_config import HOVER_ETA_AT_100, LATERAL_ETA_AT_100, SmpConfig, eligibility_lags
from .smp_policy import BUMP_CODE, STATUS_EVERY_S, SmpPolicy

__all__ = [
    "BUMP_CODE", "ENTRY", "HOVER_ETA_AT_100", "LATERAL_ETA_AT_100", "STATUS_EVERY_S",
    "SmpConfig", "SmpPolicy", "add_arguments", "build", "eligibility_lags",
]  # fmt: skip
