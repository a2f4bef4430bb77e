"""Pure array functions of the adaptation criteria (:mod:`harness.scenario.metrics` registers
``rmse_recovery_time_s`` and ``rmse_ratio`` on them): when a hover that a change (a payload, a
weaker motor) disturbed is back to what it was.

Kept apart from the registry so that its module stays one screenful per concern.
"""

from __future__ import annotations

import math

import numpy as np


def recovery_time(t_s: np.ndarray, err: np.ndarray, span_s: float, limit: float) -> float:
    """Time from ``t_s[0]`` to the start of the first ``span_s``-long stretch whose RMS error is
    at most ``limit`` (the hover is back to what it was); ``nan`` if no stretch in the samples is.

    Why a stretch and not a band: a hover that was noisy before a change is back when its RMS
    error is, not when one sample is near the setpoint."""
    t_s = np.asarray(t_s, dtype=float)
    err = np.asarray(err, dtype=float)
    if t_s.size == 0 or not span_s > 0.0:
        return math.nan
    sq = np.concatenate([[0.0], np.cumsum(err * err)])
    ends = np.searchsorted(t_s, t_s + span_s - 1e-6, side="left")  # first sample >= start + span
    ok = ends < t_s.size
    i = np.flatnonzero(ok)
    if i.size == 0:
        return math.nan
    n = (ends[i] - i).astype(float)
    ms = (sq[ends[i]] - sq[i]) / n
    good = i[ms <= limit * limit]
    return float(t_s[good[0]] - t_s[0]) if good.size else math.nan
