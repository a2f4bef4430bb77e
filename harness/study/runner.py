"""Run one seed of a scenario through ``sitl run``'s own code path and return its result.

Each run is a ``harness.runner.cli.run_command`` call (the launcher starts controller + vehicle
on a free port, records, judges) in its own output directory ``OUT/seed-NNNN``; its report goes
to ``OUT/seed-NNNN/run.log``. The function is top level and takes plain arguments, so it runs the
same in a ``concurrent.futures`` process pool and on a Dask worker.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from harness.runner import forkserver
from harness.runner.launcher import VehicleOptions
from harness.runner.recording import Evaluation
from harness.scenario.metrics import read_csv_columns
from harness.scenario.schema import Scenario
from harness.study.aggregate import SweepRunResult, result_from_summary
from harness.study.output import routed_to


def run_dir(out: Path, seed: int) -> Path:
    return Path(out) / f"seed-{seed:04d}"


TRUTH_COLUMNS = ("time_s", "agl_m", "on_ground", "alt_m")


def read_truth(
    path: Path, columns: tuple[str, ...] = TRUTH_COLUMNS
) -> dict[str, np.ndarray] | None:
    """Selected numeric columns of a run's CSV (truth.csv, controller.csv) as float arrays, read
    by the metrics' own reader; a missing or empty file is ``None``, a missing or non-numeric
    column is left out."""
    if not path.exists():
        return None
    return select_numeric(read_csv_columns(path), columns)


def select_numeric(
    cols: Mapping[str, np.ndarray], columns: tuple[str, ...] = TRUTH_COLUMNS
) -> dict[str, np.ndarray] | None:
    """:func:`read_truth`'s selection from columns already read (``None`` if there are none)."""
    if not cols:
        return None
    return {c: cols[c] for c in columns if c in cols and cols[c].dtype.kind == "f"}


def setpoint_alt_m(scenario: Scenario) -> float:
    """The altitude setpoint the failure classification and the figures measure against."""
    return float(scenario.setpoints.alt_m[0])


def run_seed(
    scenario: str,
    seed: int,
    out: str,
    timeout_s: float | None = None,
    plots: bool = False,
    setpoint_m: float | None = None,
    vehicle_options: VehicleOptions | None = None,
    fork: bool = False,
    mcap: bool = False,
    in_process: bool = False,
) -> dict:
    """Run ``scenario`` with ``seed`` into ``out/seed-NNNN``; returns ``SweepRunResult.to_json()``
    (``setpoint_m``: :func:`setpoint_alt_m` of the scenario, for the failure classification;
    ``vehicle_options``: how the runner starts the vehicle, ``None`` = ``sitl run``'s way;
    ``fork``: start both processes from this worker's fork server, :mod:`harness.runner.forkserver`,
    instead of exec'ing them: the same processes, without their imports in every run;
    ``mcap``: also write the run's run.mcap; ``in_process``: run it as ``sitl run --in-process``
    does, in this process)."""
    from harness.runner.cli import run_command

    d = run_dir(Path(out), seed)
    d.mkdir(parents=True, exist_ok=True)
    # force: the directory is this run's own (its run.log is already open in it); whether the
    # sweep may write over an earlier one was decided for its --out (sitl sweep --force)
    args = argparse.Namespace(
        scenario=Path(scenario), out=d, seed=seed, no_plots=not plots, timeout=timeout_s,
        no_progress=True, force=True, mcap=mcap, in_process=in_process,
    )  # fmt: skip
    evaluations: list[Evaluation] = []  # the run's own reading of truth.csv, reused below
    t0 = time.perf_counter()
    launch_options: dict = {"vehicle_options": vehicle_options}
    fork_note = None
    if fork:
        try:
            launch_options["forkserver"] = forkserver.shared()
        except OSError as exc:  # e.g. no AF_UNIX: the run is exec'd, as by sitl run
            fork_note = f"sitl sweep: no fork server ({exc}); the run's processes are exec'd"
    with (d / "run.log").open("w") as log, routed_to(log):  # not redirect_*: Dask threads
        if fork_note:
            print(fork_note)
        try:
            code = run_command(args, on_evaluation=evaluations.append, **launch_options)
        except Exception as exc:  # a broken run must not take the sweep down
            print(f"sitl sweep: run failed: {exc!r}")
            code = -1
    wall = time.perf_counter() - t0
    summary_path = d / "summary.json"
    if not summary_path.exists():
        return SweepRunResult(
            seed=seed, passed=False, failure_mode="process", wall_time_s=wall, out_dir=str(d),
            detail=f"no summary.json (exit {code}; see {d / 'run.log'})",
        ).to_json()  # fmt: skip
    summary = json.loads(summary_path.read_text())
    data = evaluations[0].data if evaluations else None
    truth = select_numeric(data.truth) if data is not None else read_truth(d / "truth.csv")
    res = result_from_summary(summary, seed, str(d), truth=truth, setpoint_m=setpoint_m)
    res.wall_time_s = wall
    return res.to_json()
