"""What a new user meets first: the version and the licence (issue 22)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from importlib.metadata import version
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(("module", "prog"), [("harness.cli", "sitl"), ("controllers.cli", "fly")])
def test_version_prints_the_package_version(module, prog):
    r = subprocess.run(
        [sys.executable, "-m", module, "--version"], cwd=ROOT, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"{prog} {version('smp-sitl')}"


def test_licence_file_matches_pyproject():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert meta["license"]["text"] == "MIT"
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


@pytest.mark.parametrize(
    ("argv", "usage", "hint"),
    [
        (["harness.cli", "run", "scenarios/pid_hover.toml", "--sed", "3"], "usage: sitl run",
         "--seed"),
        (["controllers.cli", "pid", "--setpoint-altitude", "2"], "usage: fly pid",
         "--setpoint-alt"),
        (["harness.cli", "vehicle", "--flavr", "px4"], "usage: sitl vehicle", "--flavor"),
    ],
)  # fmt: skip
def test_a_typo_gets_the_subcommands_usage_and_the_closest_option(argv, usage, hint):
    r = subprocess.run(
        [sys.executable, "-m", *argv], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2
    assert r.stderr.startswith(usage), r.stderr
    assert f"unrecognized arguments: {argv[-2]} {argv[-1]} (did you mean {hint}?)" in r.stderr
