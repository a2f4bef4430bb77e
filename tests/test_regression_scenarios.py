"""The regression suite: one test per ``scenarios/regression/*.toml``, named after the file.

Each test runs ``sitl run FILE`` (the same command a user runs, so both give the same verdict)
and fails with the failing criteria and process failures from ``summary.json``. Scenarios tagged
``"slow"`` (``[scenario] tags = ["slow"]``) are marked slow and left out of the default suite
(``pytest -m slow`` runs them). CI: ``pytest --junitxml=report.xml`` (see the README).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from sitl_cli import sitl_run

ROOT = Path(__file__).resolve().parents[1]
REGRESSION_DIR = ROOT / "scenarios" / "regression"


def _params() -> list:
    out = []
    for path in sorted(REGRESSION_DIR.glob("*.toml")):
        try:
            tags = tomllib.loads(path.read_text()).get("scenario", {}).get("tags", [])
        except (tomllib.TOMLDecodeError, OSError):
            tags = []  # the run reports the error (exit 2)
        marks = [pytest.mark.slow] if "slow" in tags else []
        out.append(pytest.param(path, id=path.stem, marks=marks))
    return out


@pytest.mark.parametrize("scenario", _params())
def test_regression_scenario(scenario: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = sitl_run(scenario, out, "--no-plots", timeout=600, cwd=tmp_path)
    assert proc.returncode != 2, f"scenario error: {proc.stderr.strip()}"
    summary_path = out / "summary.json"
    assert summary_path.is_file(), proc.stderr[-3000:]
    summary = json.loads(summary_path.read_text())
    problems = [
        f"{c['expr']}: value {c['value']}{' (' + c['reason'] + ')' if c.get('reason') else ''}"
        for c in summary["criteria"]
        if c["verdict"] != "pass"
    ] + list(summary.get("failures", []))
    # the exit status and summary.json agree: one verdict
    assert (proc.returncode == 0) == summary["passed"] == (not problems), proc.stderr[-2000:]
    assert not problems, f"{scenario.name} failed (artefacts in {out}):\n  " + "\n  ".join(problems)
