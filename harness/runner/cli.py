"""``sitl run SCENARIO``: run a scenario with the vehicle and the controller, record, judge.

Exit status: 0 every criterion passed, 1 a criterion failed or a process failed, 2 a usage or
scenario error (one line on stderr, no traceback; also an ``--out`` that holds files, without
``--force``), 3 incomplete: the run ended before its scenario's end (SIGINT, SIGTERM or SIGHUP to
``sitl run``, or a vehicle that ended early), its data up to there and ``summary.json`` kept.
A second signal aborts at once: exit 130, no ``summary.json``.

``harness.cli`` wires it with :func:`add_run_parser` / :func:`run_command`; it also runs on its own
as ``python -m harness.runner.cli SCENARIO``.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from harness.runner.launcher import LaunchError, ProgressHook, RunPaths, StopRequest, launch
from harness.runner.outdir import OutDirInUseError, check_free, claim_new_dir
from harness.runner.overview import criteria_title, write_overview
from harness.runner.plots import write_plots
from harness.runner.recording import (
    Evaluation,
    build_summary,
    evaluate,
    format_value,
    now_utc,
    write_summary,
)
from harness.runner.views import write_views
from harness.scenario.errors import ScenarioError
from harness.scenario.schema import Scenario, load_scenario, override
from link_protocol.cli_usage import positive_float as _positive

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INCOMPLETE = 0, 1, 2, 3
EXIT_ABORTED = 130
EXIT_CODES = {"pass": EXIT_OK, "fail": EXIT_FAILED, "incomplete": EXIT_INCOMPLETE}
#: what ends a run early but judged (incomplete); SIGHUP: the terminal went away
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _seed(text: str) -> int:
    try:
        value = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"must be in [0, 2**63), got {text}")
    return value


def configure_parser(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="scenario TOML file")
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output directory (default: runs/<scenario-name>-<local timestamp>/, a new one); "
        "refused if it holds files, unless --force",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write into an --out that holds files (an earlier run's files this run writes are "
        "replaced, other files stay)",
    )
    p.add_argument("--seed", type=_seed, metavar="N", help="override the scenario's seed")
    p.add_argument("--no-plots", action="store_true", help="do not write plots/*.png")
    p.add_argument(
        "--mcap",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="write run.mcap for Foxglove after the run (default: on; sitl sweep: --run-mcap)",
    )
    p.add_argument(
        "--no-replay", action="store_true", help="do not write replay.html (interactive replay)"
    )
    p.add_argument(
        "--timeout",
        type=_positive,
        metavar="WALL_S",
        help="wall-clock limit for the run [s] (default: scenario timeout_wall_s, else "
        "60 + duration in lockstep, 60 + 1.5 x duration / speed in realtime)",
    )
    p.add_argument(
        "--no-progress", action="store_true", help="no progress bar (sim time, real-time factor)"
    )
    p.add_argument(
        "--live",
        action="store_true",
        help="serve a live view of the run (pose, height plot, learner state) on "
        "http://127.0.0.1:PORT/ (the URL is printed; PORT: a free one, or --live-port)",
    )
    p.add_argument(
        "--live-port", type=int, metavar="PORT", help="port of the live view (implies --live)"
    )
    p.add_argument(
        "--in-process",
        action="store_true",
        help="run the vehicle and fly's policy in this one process over an in-memory MAVLink "
        "link (same bytes, same truth.csv/controller.csv as the two processes; no sockets or "
        "hand-offs between processes: pid_hover ~2x faster here); "
        "a scenario whose controller is not a built-in fly policy (or that has runner events) "
        "runs as two processes, with a note why",
    )
    p.set_defaults(func=run_command)
    return p


def add_run_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``run`` to the ``sitl`` sub-commands (``args.func`` is :func:`run_command`)."""
    p = subparsers.add_parser(
        "run",
        help="run a scenario: vehicle + controller, record, plot, check pass criteria",
        description=(
            "Run a scenario file: start the controller, then the vehicle, connected over MAVLink "
            "on a free local UDP port; record truth.csv, controller.csv, vehicle.tlog, "
            "plots/*.png, run.mcap (Foxglove), replay.html and summary.json in DIR. Exit 0 if "
            "every criterion passes, 1 if one fails or a process fails, 2 for a usage or "
            "scenario error or an --out that holds files (without --force), 3 if the run ended "
            "before its scenario's end (SIGINT, SIGTERM or SIGHUP: the data so far is kept and "
            "judged incomplete). Format: docs/scenarios.md"
        ),
    )
    return configure_parser(p)


def default_out_dir(scenario: Scenario, root: Path = Path("runs")) -> Path:
    """A new ``root/NAME-YYYYmmdd-HHMMSS[-N]``, created (claimed) here: see
    :func:`harness.runner.outdir.claim_new_dir`."""
    return claim_new_dir(root, scenario.name)


def _run_files(paths: RunPaths) -> tuple[Path, ...]:
    """The run's own files: removed before a ``--force`` run, so that none of the earlier run's
    is taken for this run's (e.g. its summary.json, if this one ends without writing one)."""
    return (
        paths.summary_json, paths.truth_csv, paths.controller_csv, paths.tlog,
        paths.step_latency_csv, paths.setpoints_json, paths.vehicle_log, paths.controller_log,
        paths.mcap, paths.replay_html,
    )  # fmt: skip


@contextlib.contextmanager
def stop_on_signals() -> Iterator[StopRequest | None]:
    """While the block runs, SIGINT/SIGTERM/SIGHUP ask the launcher to end the run early and
    keep its data (judged incomplete), instead of killing the runner with its processes left
    running and no summary; a second signal raises ``KeyboardInterrupt`` (abort at once).

    Signals that were ignored stay ignored (``nohup``). Handlers live in the main thread only:
    a run in another thread (a Dask worker's task) yields ``None`` and is stopped by its caller.
    """
    if threading.current_thread() is not threading.main_thread():
        yield None
        return
    stop = StopRequest()

    def handler(signum: int, frame: Any) -> None:
        if stop.requested:
            raise KeyboardInterrupt
        stop.request(signal.Signals(signum).name)

    previous = {}
    for sig in STOP_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            previous[sig] = signal.signal(sig, handler)
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _err(message: str) -> None:
    print(f"sitl run: error: {' '.join(message.split())}", file=sys.stderr)


def run_command(
    args: argparse.Namespace,
    on_progress: ProgressHook | None = None,
    on_evaluation: Callable[[Evaluation], None] | None = None,
    **launch_options: Any,
) -> int:
    """Run the scenario named by ``args``; ``on_progress``/``launch_options`` are for tests.

    ``on_evaluation`` gets the run's :class:`Evaluation` (with the logs it read), so that a
    caller that needs the data too (``sitl sweep``) does not parse the CSVs a second time.
    """
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        _err(exc.one_line())
        return EXIT_USAGE
    seed = scenario.seed if getattr(args, "seed", None) is None else args.seed
    if seed != scenario.seed:
        scenario = override(scenario, seed=seed)
    out = getattr(args, "out", None)
    try:
        if out is None:
            out = default_out_dir(scenario)
        elif out.exists() and not out.is_dir():
            _err(f"--out {out}: exists and is not a directory; choose a directory")
            return EXIT_USAGE
        else:
            check_free(out, getattr(args, "force", False))
            out.mkdir(parents=True, exist_ok=True)
    except OutDirInUseError as exc:
        _err(str(exc))
        return EXIT_USAGE
    except OSError as exc:
        _err(f"--out {out}: {exc.strerror or exc}")
        return EXIT_USAGE
    paths = RunPaths(out)
    for stale in _run_files(paths):  # only there with --force (or a sweep's own seed dir)
        stale.unlink(missing_ok=True)
    live = None
    if getattr(args, "live", False) or getattr(args, "live_port", None) is not None:
        from harness.runner.live import LivePortError, start_live

        try:
            live = start_live(scenario, paths, getattr(args, "live_port", None) or 0)
        except LivePortError as exc:
            _err(str(exc))
            return EXIT_USAGE
        on_progress = live.hook(on_progress)
    try:
        with stop_on_signals() as stop:
            try:
                return _run(args, scenario, seed, paths, on_progress, on_evaluation, stop,
                            launch_options)  # fmt: skip
            except KeyboardInterrupt:
                _err(f"aborted: no summary.json; the logs so far are in {paths.out_dir}")
                return EXIT_ABORTED
    finally:
        if live is not None:
            live.close(paths.summary_json)


def _run(
    args: argparse.Namespace,
    scenario: Scenario,
    seed: int,
    paths: RunPaths,
    on_progress: ProgressHook | None,
    on_evaluation: Callable[[Evaluation], None] | None,
    stop: StopRequest | None,
    launch_options: dict[str, Any],
) -> int:
    started = now_utc()
    quiet = getattr(args, "no_progress", False)
    run = launch
    if getattr(args, "in_process", False):
        from harness.runner.inprocess import in_process_refusal

        refusal = in_process_refusal(scenario)
        if refusal is None:
            from harness.runner.inprocess_launch import launch_in_process as run
        else:
            print(f"sitl run: {scenario.name} runs as two processes: {refusal}", file=sys.stderr)
    try:
        result = run(
            scenario,
            paths,
            seed=seed,
            timeout_wall_s=getattr(args, "timeout", None),
            progress=not quiet,
            on_progress=on_progress,
            stop=stop,
            **launch_options,
        )
    except LaunchError as exc:
        _err(str(exc))
        return EXIT_FAILED
    evaluation = evaluate(scenario, paths)
    if on_evaluation is not None:
        on_evaluation(evaluation)
    plots: list[Path] = []
    if not getattr(args, "no_plots", False) and evaluation.data is not None:
        try:
            events = [e.to_json() for e in scenario.events]
            plots = write_plots(evaluation.data, paths.plots_dir, events, title=scenario.name)
        except Exception as exc:  # plots are a convenience, never a failure
            print(f"sitl run: warning: plots not written: {exc}", file=sys.stderr)
    write_views(scenario, paths, evaluation, mcap=getattr(args, "mcap", True),
                replay=not getattr(args, "no_replay", False))  # fmt: skip
    summary = build_summary(scenario, seed, paths, result, evaluation, plots, started)
    if not getattr(args, "no_plots", False) and evaluation.data is not None:
        _write_overview(evaluation, scenario, paths, summary)
    write_summary(paths, summary)
    _report(summary, paths)
    return EXIT_CODES[summary["verdict"]]


def verdict_word(verdict: str) -> str:
    """summary.json's verdict as the console and overview.png say it."""
    return {"pass": "PASSED", "fail": "FAILED"}.get(verdict, "INCOMPLETE")


def _write_overview(
    evaluation: Evaluation, scenario: Scenario, paths: RunPaths, summary: dict[str, Any]
) -> None:
    """overview.png, titled with the verdict and every criterion's; listed in the summary."""
    verdict = verdict_word(summary["verdict"])
    title = criteria_title(scenario.name, verdict, summary["criteria"])
    try:
        events = [e.to_json() for e in scenario.events]
        path = write_overview(evaluation.data, paths.out_dir / "overview.png", events, title)
    except Exception as exc:  # a picture is a convenience, never a failure
        print(f"sitl run: warning: overview.png not written: {exc}", file=sys.stderr)
        return
    if path is not None:
        summary["files"]["overview"] = path.name


def _report(summary: dict, paths: RunPaths) -> None:
    w = sys.stderr
    for c in summary["criteria"]:
        shown = format_value(c["value"])
        extra = f" ({c['reason']})" if c.get("reason") else ""
        about = f" -- {c['description']}" if c.get("description") else ""
        print(f"  {c['verdict'].upper():4}  {c['expr']}   [value {shown}]{extra}{about}", file=w)
    for failure in summary["failures"]:
        if not failure.startswith(("criterion failed", "incomplete: ")):
            print(f"  FAIL  {failure}", file=w)
    rtf = summary.get("realtime_factor")
    verdict = verdict_word(summary["verdict"])
    if summary["incomplete_reason"]:
        verdict += f" ({summary['incomplete_reason']})"
    print(
        f"sitl run: {summary['scenario']['name']} {verdict}: {summary['sim_time_s']:.1f} s sim in "
        f"{summary['wall_time_s']:.1f} s wall"
        + (f" ({rtf:.0f}x real time)" if rtf else "")
        + f"; results in {paths.out_dir}",
        file=w,
    )


def main(argv: list[str] | None = None) -> int:
    parser = configure_parser(
        argparse.ArgumentParser(prog="sitl run", description="run a scenario (see sitl run -h)")
    )
    args = parser.parse_args(argv)
    return run_command(args)


if __name__ == "__main__":
    sys.exit(main())
