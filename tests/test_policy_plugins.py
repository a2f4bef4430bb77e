"""A user's policy plugs into ``fly`` through the entry-point group ``smp_sitl.policies`` (issue
21, item 4): the example package is pip-installed from a temporary copy (``--target``, nothing
in the test's environment changes), then ``fly pd-hover`` and a scenario flying it work; broken
plug-ins are named with their package and error while the other policies still work."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytest.importorskip("wheel", reason="the plug-in is built with pip --no-build-isolation")


def pip_install(src: Path, target: Path) -> None:
    work = target.parent / f"src-{src.name}"
    shutil.copytree(src, work)
    r = subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
         "--target", str(target), str(work)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]


def run(argv: list[str], site: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run(
        [sys.executable, "-m", *argv], cwd=ROOT, capture_output=True, text=True, env=env,
        timeout=timeout,
    )  # fmt: skip


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("plugins")
    pip_install(ROOT / "examples/fly_plugin_hover", base / "site")
    return base / "site"


def test_installed_plugin_is_a_fly_subcommand(site):
    r = run(["controllers.cli", "pd-hover", "--help"], site)
    assert r.returncode == 0, r.stderr
    assert "--kp" in r.stdout and "--connect" in r.stdout  # its options and fly's common ones
    assert "pd-hover" in run(["controllers.cli", "--help"], site).stdout


def test_a_scenario_flies_the_plugin(site, tmp_path):
    scenario = tmp_path / "plugin_hover.toml"
    scenario.write_text(
        textwrap.dedent("""
        [scenario]
        name = "plugin_hover"
        seed = 0
        duration_s = 30.0
        alt_reference = "agl"

        [vehicle]
        clock = "lockstep"
        noise_free = true

        [controller]
        command = "fly pd-hover --setpoint-alt 2.0"

        [[criteria]]
        expr = "not crashed"

        [[criteria]]
        expr = "rmse_alt_m < 0.15 over [15, end]"
        """)
    )
    r = run(["harness.cli", "run", str(scenario), "--out", str(tmp_path / "out"),
             "--no-progress", "--no-mcap", "--no-replay"], site)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert "PASSED" in r.stderr


def test_broken_plugins_are_named_and_the_others_still_work(tmp_path):
    pkg = tmp_path / "broken_pkg"
    (pkg / "broken_plugins").mkdir(parents=True)
    (pkg / "pyproject.toml").write_text(
        textwrap.dedent("""
        [build-system]
        requires = ["setuptools>=61"]
        build-backend = "setuptools.build_meta"
        [project]
        name = "broken-plugins"
        version = "0.1.0"
        [project.entry-points."smp_sitl.policies"]
        fails-import = "broken_plugins.missing:ENTRY"
        pid = "broken_plugins:PID_CLASH"
        not-an-entry = "broken_plugins:NOT_AN_ENTRY"
        fails-build = "broken_plugins:FAILS_BUILD"
        [tool.setuptools]
        packages = ["broken_plugins"]
        """)
    )
    (pkg / "broken_plugins" / "__init__.py").write_text(
        textwrap.dedent("""
        from controllers.policies import PolicyEntry

        def _build(args):
            raise RuntimeError("no hardware")

        PID_CLASH = PolicyEntry("pid", "clash", lambda p: None, _build)
        NOT_AN_ENTRY = object()
        FAILS_BUILD = PolicyEntry("fails-build", "raises in build", lambda p: None, _build)
        """)
    )
    pip_install(pkg, tmp_path / "site")
    r = run(["controllers.cli", "pid", "--help"], tmp_path / "site")
    assert r.returncode == 0, r.stderr  # the built-in still works, and is still ours
    warnings = r.stderr
    for name, why in [
        ("fails-import", "ModuleNotFoundError"),
        ("pid", "is a built-in policy"),
        ("not-an-entry", "not a PolicyEntry"),
    ]:
        assert f"plug-in policy entry point '{name}'" in warnings, warnings
        assert "of package 'broken-plugins'" in warnings and why in warnings
    r = run(
        ["controllers.cli", "fails-build", "--connect", "udpin://127.0.0.1:1"], tmp_path / "site"
    )
    assert r.returncode == 1
    assert "failed to build: RuntimeError: no hardware" in r.stderr
    assert "of package 'broken-plugins'" in r.stderr
