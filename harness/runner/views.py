"""The run's views, written after it from its logs: ``run.mcap`` (Foxglove) and ``replay.html``.

One call from ``sitl run`` (:func:`write_views`), after the evaluation read the logs, so the
views never touch the lockstep loop nor the CSVs. A view that cannot be written (a package
missing, a log it cannot use) is one warning line on stderr; the run and its verdict stand.
"""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path

from harness.runner.launcher import RunPaths
from harness.runner.recording import Evaluation
from harness.scenario.schema import Scenario


def camera_source(scenario: Scenario):  # -> mcap_log.CameraSource | None
    """The camera of a vision scenario (``--state-source vision``), configured as ``sitl run``
    configures it (``NAME.camera.toml`` beside the scenario); ``None`` for the others."""
    from harness.runner.mcap_log import CameraSource

    cmd = list(scenario.controller.command)
    joined = " ".join(cmd)
    if "--state-source=vision" not in cmd and "--state-source vision" not in joined:
        return None
    side = Path(scenario.path).with_suffix(".camera.toml") if scenario.path else None
    return CameraSource(side if side is not None and side.is_file() else None)


def _warn(what: str, exc: BaseException) -> None:
    print(f"sitl run: warning: {what} not written: {' '.join(str(exc).split())}", file=sys.stderr)


def write_views(
    scenario: Scenario, paths: RunPaths, evaluation: Evaluation, *, mcap: bool, replay: bool
) -> dict[str, float]:
    """Write the views asked for; returns the wall time each took [s] (written ones only)."""
    data = evaluation.data
    took: dict[str, float] = {}
    if data is None:
        return took
    events = [e.to_json() for e in scenario.events]
    if mcap:
        from harness.runner.mcap_log import write_mcap

        try:
            stats = write_mcap(
                data, paths.mcap, scenario_events=events,
                tlog=paths.tlog if paths.tlog.is_file() else None,
                camera=camera_source(scenario),
                metadata={"scenario": scenario.name, "seed": str(scenario.seed),
                          "controller": shlex.join(scenario.controller.command)},
            )  # fmt: skip
            took["mcap"] = stats.write_s
        except Exception as exc:  # a view is a convenience, never a failure (a missing package:
            _warn(paths.mcap.name, exc)  # McapUnavailableError names what to install)
    if replay:
        t0 = time.perf_counter()
        try:
            from harness.runner.replay import write_replay

            write_replay(data, paths.replay_html, events=events, title=scenario.name)
            took["replay"] = time.perf_counter() - t0
        except Exception as exc:
            _warn(paths.replay_html.name, exc)
    return took
