"""What the metrics see of a run: the piecewise-constant :class:`SetpointSchedule`,
:class:`RunData` (truth columns, setpoints, optionally the controller log and the vehicle's
step latencies) and :class:`MissingData`, the signal of a column the log lacks.

Split off :mod:`harness.scenario.metrics` (which re-exports every name) so that the scenario
schema, the runner and the replay can use the data types without the metric registry.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------------------------
# Setpoint schedule


@dataclass(frozen=True)
class SetpointSchedule:
    """Piecewise-constant setpoints: entry *i* holds from ``t_s[i]`` until ``t_s[i + 1]``."""

    t_s: np.ndarray
    alt_m: np.ndarray
    north_m: np.ndarray
    east_m: np.ndarray

    @classmethod
    def constant(cls, alt_m: float, north_m: float = 0.0, east_m: float = 0.0) -> SetpointSchedule:
        return cls.from_rows([(0.0, alt_m, north_m, east_m)])

    @classmethod
    def from_rows(cls, rows: Sequence[tuple[float, float, float, float]]) -> SetpointSchedule:
        arr = np.asarray(rows, dtype=float).reshape(-1, 4)
        if arr.shape[0] == 0:
            raise ValueError("a setpoint schedule needs at least one entry")
        return cls(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])

    def _index(self, times_s: np.ndarray) -> np.ndarray:
        # sample times are sums of physics steps (19.99999999 for the tick at 20 s): a little
        # slack so that a setpoint change lands on the tick it was meant for
        t = np.asarray(times_s, dtype=float) + 1e-6
        idx = np.searchsorted(self.t_s, t, side="right") - 1
        return np.clip(idx, 0, len(self.t_s) - 1)

    def at(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(alt_m, north_m, east_m) in force at each time."""
        i = self._index(times_s)
        return self.alt_m[i], self.north_m[i], self.east_m[i]

    def to_json(self) -> list[dict[str, float]]:
        return [
            {"t_s": float(t), "alt_m": float(a), "north_m": float(n), "east_m": float(e)}
            for t, a, n, e in zip(self.t_s, self.alt_m, self.north_m, self.east_m, strict=True)
        ]


# --------------------------------------------------------------------------------------------
# Run data


class MissingData(Exception):  # noqa: N818 - internal signal, becomes a nan with a reason
    """A metric needs a column the log does not have."""


@dataclass
class RunData:
    """What the metrics see: truth columns, the setpoint schedule, optionally the controller log.

    Numeric CSV columns are float arrays; columns with any non-numeric entry stay string arrays.
    """

    truth: dict[str, np.ndarray]
    setpoints: SetpointSchedule
    duration_s: float
    controller: dict[str, np.ndarray] | None = None
    #: what setpoint altitudes mean: "agl" = height of the CG above ground (truth ``agl_m``, what
    #: ``fly pid --setpoint-alt`` holds), "origin" = up from the start point (truth ``alt_m``)
    alt_reference: str = "agl"
    #: ``step_latency.csv`` written by the vehicle (``time_s``, ``step_latency_ms``): wall time
    #: from each telemetry burst to the controller's answer, a fallback for controllers that do
    #: not log their own step latency
    vehicle_latency: dict[str, np.ndarray] | None = None

    def column(self, *names: str) -> np.ndarray:
        for name in names:
            if name in self.truth:
                return self.truth[name]
        raise MissingData(f"truth log has no column {' / '.join(names)}")

    def numeric(self, *names: str) -> np.ndarray:
        col = self.column(*names)
        if col.dtype.kind not in "fiub":
            raise MissingData(f"truth column {names[0]} is not numeric")
        return col.astype(float)

    @property
    def t_s(self) -> np.ndarray:
        return self.numeric("time_s", "t_s")

    def alt_m(self) -> np.ndarray:
        """The altitude the setpoints refer to (see ``alt_reference``)."""
        if self.alt_reference == "agl" and "agl_m" in self.truth:
            return self.numeric("agl_m")
        if "alt_m" in self.truth:
            return self.numeric("alt_m")
        return -self.numeric("down_m")

    def airborne(self) -> np.ndarray:
        if "on_ground" in self.truth:
            return self.numeric("on_ground") < 0.5
        return self.numeric("agl_m") > 0.05
