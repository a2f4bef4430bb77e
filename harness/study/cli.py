"""``sitl sweep SCENARIO --runs N``: the paper's many-runs study, seeds in parallel.

Each run is ``sitl run SCENARIO --in-process --seed S --out OUT/seed-NNNN`` (the same runner,
the same judgement; ``--two-process``: as two processes, ``sitl run``'s default), S = seed0 ..
seed0 + N - 1. Local worker processes by default
(``concurrent.futures``); with ``--scheduler tcp://host:8786`` the runs go to a Dask distributed
cluster (``pip install 'smp-sitl[cluster]'``; every worker needs smp-sitl installed and the
scenario file at the same path, and ``--out`` on a shared file system). Writes
``OUT/sweep.json`` (per run and aggregate), the paper-style figures ``OUT/fig*.png`` and
``OUT/report.html`` (per-seed verdicts, distributions, links to each run's replay.html).

A run that did not reach its scenario's end (summary verdict ``incomplete``, e.g. a run stopped
by Ctrl-C) is not passed: failure mode ``incomplete``. An ``--out`` that holds files is refused
unless ``--force`` (each seed's files are replaced) or ``--rescan``.

Exit status: 0 the sweep ran (whatever the success rate; read sweep.json), 2 usage error (also
an ``--out`` that holds files, without ``--force``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import queue
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Literal

from harness.runner.launcher import VehicleOptions
from harness.runner.outdir import OutDirInUseError, check_free, claim_new_dir
from harness.study.aggregate import SweepRunResult, aggregate, format_report
from harness.study.runner import read_truth, run_seed, setpoint_alt_m

EXIT_OK, EXIT_USAGE = 0, 2


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _nonneg_int(text: str) -> int:
    try:
        v = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def configure_parser(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="scenario TOML file")
    p.add_argument("--runs", type=_positive_int, default=100, help="number of seeds (100)")
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        metavar="K",
        help="parallel runs (default: CPU count; each run is one process, two with --two-process)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="Dask distributed scheduler, e.g. tcp://host:8786 (needs the 'cluster' extra)",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="default runs/sweep-<name>-<timestamp>/ (a new one); refused if it holds files, "
        "unless --force or --rescan",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="run into an --out that holds files (each seed-NNNN run's files are replaced)",
    )
    p.add_argument("--seed0", type=_nonneg_int, default=0, metavar="N", help="first seed (0)")
    p.add_argument("--timeout", type=float, default=None, metavar="WALL_S", help="per run")
    p.add_argument("--no-figures", action="store_true", help="skip the fig*.png")
    p.add_argument(
        "--no-report",
        action="store_true",
        help="skip report.html (per-seed verdicts, distributions, links to each run's replay)",
    )
    p.add_argument("--run-plots", action="store_true", help="also each run's plots/*.png")
    p.add_argument(
        "--run-mcap",
        action="store_true",
        help="also each run's run.mcap (Foxglove; its sensor channels need --tlog)",
    )
    p.add_argument(
        "--tlog",
        action="store_true",
        help="also each run's vehicle.tlog (~9 MB a run; `sitl run SCENARIO --seed N` repeats "
        "any run bit for bit, tlog included)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-pin-cpus",
        action="store_true",
        help="with --two-process: do not pin each local worker (its run's vehicle and "
        "controller) to one CPU (in-process runs are not pinned: they have no hand-offs)",
    )
    p.add_argument(
        "--two-process",
        action="store_true",
        help="run each seed as two processes over UDP, as `sitl run` does by default, instead of "
        "in one process over the in-memory link (the same truth.csv/controller.csv bytes; "
        "~1.3x the CPU of a hover_bootstrap run here)",
    )
    p.add_argument(
        "--exec",
        action="store_true",
        dest="exec_runs",
        help="with --two-process: exec each run's two processes as `sitl run` does, instead of "
        "forking them from a per-worker server that has imported their modules once (same "
        "processes and results; forking saves ~15 %% of a hover_bootstrap run here)",
    )
    p.add_argument(
        "--rescan",
        action="store_true",
        help="run nothing: re-judge the seed-NNNN runs already in --out (sweep.json, figures)",
    )
    p.set_defaults(func=sweep_command)
    return p


def add_sweep_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``sweep`` to the ``sitl`` sub-commands (``args.func`` is :func:`sweep_command`)."""
    p = subparsers.add_parser(
        "sweep",
        help="run a scenario over many seeds in parallel; success rate, RMSE, paper figures",
        description=__doc__.split("\n\n")[1],
    )
    return configure_parser(p)


def _progress(total: int, quiet: bool):
    if quiet:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, unit="run", desc="sitl sweep", file=sys.stderr)


def _dask_client(address: str):
    try:
        from dask.distributed import Client
    except ImportError:
        raise SystemExit(
            "sitl sweep: error: --scheduler needs dask.distributed: "
            "pip install 'smp-sitl[cluster]' (or 'dask[distributed]')"
        ) from None
    return Client(address)


def lockstep_spin_for(parallel_runs: int, cpus: int | None = None) -> float | None:
    """The vehicles' ``--lockstep-spin`` for ``parallel_runs`` local runs: 0 (block at once)
    when the runs' processes (two each) outnumber the CPUs, else ``None`` (the default spin).

    Busy-polling for the controller's answer only pays while a CPU would otherwise idle; in a
    sweep that keeps every CPU busy it is CPU taken from the other runs (measured on 2 CPUs,
    2 workers: ~2-5 s of vehicle CPU per hover_bootstrap run). Results do not change: lockstep.
    """
    cpus = cpus or len(usable_cpus())
    return 0.0 if 2 * parallel_runs > cpus else None


def usable_cpus() -> list[int]:
    """The CPUs this process may run on (its affinity set where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def pin_cpus_for(parallel_runs: int, cpus: list[int] | None = None) -> list[int] | None:
    """CPUs to pin ``parallel_runs`` local workers to, one each, or ``None`` (no pinning).

    Pinned when the runs' processes outnumber the CPUs (the vehicles then block at once, see
    :func:`lockstep_spin_for`) but the runs do not: a lockstep run is a ping-pong that keeps one
    CPU busy at a time, and with its vehicle and controller on one CPU every hand-off is a
    same-CPU wake-up. Across CPUs each wake-up of the blocked peer costs a cross-CPU wake-up of
    a vCPU; measured on this 2-vCPU VM: a UDP ping-pong cost the waiting side 36 us of CPU per
    round trip across CPUs, 5 us on one; a hover_bootstrap run 14.2 -> 12.5 s CPU (vehicle
    8.8 -> 7.8 s, ``fly`` 5.3 -> 4.8 s) at the same wall time. Workers inherit nothing else:
    results do not change (lockstep).
    """
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpus = usable_cpus() if cpus is None else cpus
    if 2 * parallel_runs <= len(cpus) or parallel_runs > len(cpus):
        return None
    return cpus[:parallel_runs]


def _pin_worker(cpu_queue) -> None:
    """Pool initializer: this worker (and the run processes it starts) on the next free CPU;
    a worker beyond the CPUs handed out (none should start) stays unpinned."""
    try:
        cpu = cpu_queue.get(timeout=5.0)
    except queue.Empty:
        return
    os.sched_setaffinity(0, {cpu})


def run_sweep(
    scenario: Path,
    seeds: list[int],
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    timeout_s: float | None = None,
    run_plots: bool = False,
    progress: bool = True,
    setpoint_m: float | None = None,
    lockstep_spin_wall_s: float | Literal["auto"] | None = "auto",
    pin_cpus: bool = True,
    tlog: bool = False,
    fork: bool = True,
    force: bool = False,
    run_mcap: bool = False,
    in_process: bool = True,
) -> tuple[list[dict], float]:
    """Run every seed; returns (per-run results sorted by seed, wall time). ``setpoint_m``
    (:func:`setpoint_alt_m`) is read from the scenario if not given. ``lockstep_spin_wall_s``:
    the vehicles' ``--lockstep-spin`` (``"auto"``: :func:`lockstep_spin_for` for local runs,
    ``None``: the vehicle's default). ``pin_cpus``: local workers pinned to one CPU each where
    :func:`pin_cpus_for` says so. ``tlog``: each run also records its ``vehicle.tlog`` (off:
    ~9 MB and ~2 % of a hover_bootstrap run's CPU each; ``sitl run --seed N`` repeats any run
    bit for bit, with its tlog). ``fork``: each worker forks its runs' processes from its own
    fork server (:mod:`harness.runner.forkserver`) instead of exec'ing them. ``force``: run
    into an ``out`` that holds files (else :class:`~harness.runner.outdir.OutDirInUseError`).
    ``run_mcap``: each run also writes its ``run.mcap`` (``sitl run`` does by default).
    ``in_process``: each run in its worker's process over the in-memory link
    (:mod:`harness.runner.inprocess`; ``fork``, the lockstep spin and the tlog's cost are then
    moot), else as two processes."""
    check_free(Path(out), force, what="sweep")
    t0 = time.perf_counter()
    if setpoint_m is None:
        from harness.scenario.schema import load_scenario

        setpoint_m = setpoint_alt_m(load_scenario(scenario))
    results: list[dict] = []
    bar = _progress(len(seeds), not progress)
    ok = 0

    def done(res: dict) -> None:
        nonlocal ok
        results.append(res)
        ok += bool(res["passed"])
        if bar is not None:
            bar.set_postfix_str(f"passed {ok}/{len(results)}")
            bar.update(1)

    def run_args(spin_s: float | None) -> list[tuple]:
        vehicle = VehicleOptions(lockstep_spin_wall_s=spin_s, tlog=tlog)
        return [
            (str(scenario.resolve()), s, str(out.resolve()), timeout_s, run_plots, setpoint_m,
             vehicle, fork and not in_process, run_mcap, in_process)
            for s in seeds
        ]  # fmt: skip

    auto = lockstep_spin_wall_s == "auto"
    if scheduler:
        args = run_args(None if auto else lockstep_spin_wall_s)  # a cluster's CPUs: not ours
        client = _dask_client(scheduler)
        try:
            from dask.distributed import as_completed as dask_completed

            futures = [client.submit(run_seed, *a, pure=False) for a in args]
            for fut in dask_completed(futures):
                done(fut.result())
        finally:
            client.close()
    else:
        n = min(workers or os.cpu_count() or 1, len(seeds))
        args = run_args(lockstep_spin_for(n) if auto else lockstep_spin_wall_s)
        # pinning keeps a two-process run's hand-offs on one CPU; an in-process run has none
        pins = pin_cpus_for(n) if pin_cpus and not in_process else None
        pool: dict[str, Any] = {}
        if pins:
            cpu_queue = multiprocessing.Queue()
            for cpu in pins:
                cpu_queue.put(cpu)
            pool = {"initializer": _pin_worker, "initargs": (cpu_queue,)}
        with ProcessPoolExecutor(max_workers=n, **pool) as ex:
            futures = [ex.submit(run_seed, *a) for a in args]
            for fut in as_completed(futures):
                done(fut.result())
    if bar is not None:
        bar.close()
    return sorted(results, key=lambda r: r["seed"]), time.perf_counter() - t0


def sweep_command(args: argparse.Namespace) -> int:
    from harness.scenario.errors import ScenarioError
    from harness.scenario.schema import load_scenario

    try:
        sc = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"sitl sweep: error: {exc.one_line()}", file=sys.stderr)
        return EXIT_USAGE
    rescan_only = getattr(args, "rescan", False)
    out = args.out
    try:
        if out is None:
            out = claim_new_dir(Path("runs"), f"sweep-{sc.name}")
        elif not rescan_only:
            check_free(out, getattr(args, "force", False), what="sweep",
                       hint=", or --rescan to re-judge the runs in it")  # fmt: skip
        out.mkdir(parents=True, exist_ok=True)
    except OutDirInUseError as exc:
        print(f"sitl sweep: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"sitl sweep: error: --out {out}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    seeds = list(range(args.seed0, args.seed0 + args.runs))
    setpoint = setpoint_alt_m(sc)
    if rescan_only:
        results, wall = rescan(out, setpoint)
        seeds = [r["seed"] for r in results]
    else:
        results, wall = run_sweep(
            args.scenario, seeds, out, workers=args.workers, scheduler=args.scheduler,
            timeout_s=args.timeout, run_plots=args.run_plots, progress=not args.no_progress,
            setpoint_m=setpoint, pin_cpus=not getattr(args, "no_pin_cpus", False),
            tlog=getattr(args, "tlog", False), fork=not getattr(args, "exec_runs", False),
            force=True,  # checked above; out is ours (maybe just created)
            run_mcap=getattr(args, "run_mcap", False),
            in_process=not getattr(args, "two_process", False),
        )  # fmt: skip
    figures: list[str] = []
    if not args.no_figures:
        try:
            from harness.study.figures import write_figures

            figures = [p.name for p in write_figures(results, out, setpoint)]
        except Exception as exc:  # figures are a convenience
            print(f"sitl sweep: warning: figures not written: {exc}", file=sys.stderr)
    workers = args.workers or (None if args.scheduler else os.cpu_count())
    doc = build_sweep_doc(
        sc.name, str(args.scenario), sc.duration_s, seeds, workers, args.scheduler, results,
        wall, figures,
    )  # fmt: skip
    agg = doc["aggregate"]
    (out / "sweep.json").write_text(json.dumps(doc, indent=1) + "\n")
    if not getattr(args, "no_report", False):
        try:
            from harness.study.report import write_report

            write_report(doc, out)
        except Exception as exc:  # the report is a convenience, as the figures are
            print(f"sitl sweep: warning: report.html not written: {exc}", file=sys.stderr)
    print(f"sitl sweep: {sc.name}, {len(results)} runs in {out}", file=sys.stderr)
    print(format_report(agg), file=sys.stderr)
    return EXIT_OK


def rescan(out: Path, setpoint_m: float | None) -> tuple[list[dict], float]:
    """Re-judge the runs in ``out/seed-NNNN`` (results as :func:`run_sweep`; the wall time is
    the sum of the runs' own wall times, or that of the old sweep.json)."""
    from harness.study.aggregate import result_from_summary

    results = []
    for d in sorted(Path(out).glob("seed-*")):
        summary_path = d / "summary.json"
        if not summary_path.exists():
            continue
        summary = json.loads(summary_path.read_text())
        seed = int(summary.get("seed", d.name.split("-")[-1]))
        r = result_from_summary(
            summary, seed, str(d), truth=read_truth(d / "truth.csv"), setpoint_m=setpoint_m
        )
        results.append(r.to_json())
    wall = sum(r["wall_time_s"] or 0.0 for r in results)
    old = Path(out) / "sweep.json"
    if old.exists():
        wall = json.loads(old.read_text()).get("aggregate", {}).get("wall_time_s") or wall
    return results, wall


def build_sweep_doc(
    name: str,
    path: str,
    duration_s: float,
    seeds: list[int],
    workers: int | None,
    scheduler: str | None,
    results: list[dict],
    wall_time_s: float,
    figures: list[str],
) -> dict[str, Any]:
    """The content of ``sweep.json``."""
    agg = aggregate([SweepRunResult.from_json(r) for r in results], wall_time_s=wall_time_s)
    return {
        "scenario": {"name": name, "path": path, "duration_s": duration_s},
        "seeds": [seeds[0], seeds[-1]] if seeds else [],
        "workers": workers,
        "scheduler": scheduler,
        "aggregate": agg,
        "runs": results,
        "figures": figures,
    }


def main(argv: list[str] | None = None) -> int:
    parser = configure_parser(argparse.ArgumentParser(prog="sitl sweep"))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
