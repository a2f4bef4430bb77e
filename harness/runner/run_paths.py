"""The files of one run in its output directory (``sitl run --out DIR``): one place that names
them, for the launchers that write them and the reports that read them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class RunPaths:
    out_dir: Path

    @property
    def truth_csv(self) -> Path:
        return self.out_dir / "truth.csv"

    @property
    def step_latency_csv(self) -> Path:
        """Written by the vehicle beside truth.csv in lockstep runs (harness/events/engine.py)."""
        return self.truth_csv.with_name("step_latency.csv")

    @property
    def controller_csv(self) -> Path:
        return self.out_dir / "controller.csv"

    @property
    def tlog(self) -> Path:
        return self.out_dir / "vehicle.tlog"

    @property
    def vehicle_log(self) -> Path:
        return self.out_dir / "vehicle.log"

    @property
    def controller_log(self) -> Path:
        return self.out_dir / "controller.log"

    @property
    def setpoints_json(self) -> Path:
        return self.out_dir / "setpoints.json"

    @property
    def summary_json(self) -> Path:
        return self.out_dir / "summary.json"

    @property
    def plots_dir(self) -> Path:
        return self.out_dir / "plots"

    @property
    def mcap(self) -> Path:
        """Written after the run from its logs (harness/runner/mcap_log.py)."""
        return self.out_dir / "run.mcap"

    @property
    def replay_html(self) -> Path:
        """Written after the run from its logs (harness/runner/replay.py)."""
        return self.out_dir / "replay.html"
