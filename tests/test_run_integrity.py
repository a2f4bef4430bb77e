"""A run's data survives a reused ``--out`` (issue 17, defect 6), on the real processes:
``sitl run`` / ``sitl sweep`` with the vehicle and ``fly pid``.

``--out`` that holds files is refused (exit 2, nothing touched) unless ``--force``; default
directories never collide.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sitl_cli import sitl_run

from harness.cli import main as sitl_main
from harness.runner.cli import default_out_dir
from harness.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def hover_scenario(
    tmp_path: Path, name: str, duration_s: float, settled_s: float = 30.0, rmse_m: float = 0.05
) -> Path:
    """``fly pid`` from the ground to a 2 m hover in lockstep, noise-free; the criteria's windows
    run to the end, as the shipped scenarios' do (a run cut at 40 s of 120 s passed them)."""
    path = tmp_path / f"{name}.toml"
    path.write_text(
        f"""
[scenario]
name = "{name}"
seed = 0
duration_s = {duration_s}
alt_reference = "agl"

[vehicle]
clock = "lockstep"
noise_free = true

[controller]
command = "fly pid --setpoint-alt 2.0"

[[setpoints]]
t_s = 0.0
alt_m = 2.0
north_m = 0.0
east_m = 0.0

[[criteria]]
expr = "rmse_alt_m < {rmse_m:g} over [{settled_s:g}, end]"

[[criteria]]
expr = "not crashed"

[[criteria]]
expr = "airborne_fraction > 0.9 over [{settled_s / 3:g}, end]"
"""
    )
    return path


def summary_of(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def snapshot(root: Path) -> dict[str, tuple[int, str]]:
    """Every file under ``root``: modification time and content hash (to prove "unchanged")."""
    return {
        str(p.relative_to(root)): (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def earlier_run(tmp_path_factory) -> tuple[Path, Path]:
    """A real, complete, passing 15 s run in its --out: (scenario, out dir)."""
    tmp = tmp_path_factory.mktemp("earlier")
    scen = hover_scenario(tmp, "hover15", 15.0, settled_s=10.0, rmse_m=0.1)
    out = tmp / "run"
    proc = sitl_run(scen, out, "--no-plots", timeout=180, cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    return scen, out


@pytest.mark.timeout(240)
def test_out_that_holds_an_earlier_run_is_refused_unchanged_unless_force(earlier_run, tmp_path):
    scen, out = earlier_run
    before = snapshot(out)
    proc = sitl_run(scen, out, "--no-plots", timeout=120, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(out) in lines[0] and "--force" in lines[0], proc.stderr
    assert "summary.json" in lines[0] and "nothing was changed" in lines[0]
    assert snapshot(out) == before
    # anything else in a directory counts as well: a user's notes are not written next to
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "todo.txt").write_text("keep me\n")
    proc = sitl_run(scen, notes, "--no-plots", timeout=120, cwd=tmp_path)
    assert proc.returncode == 2 and "todo.txt" in proc.stderr, proc.stderr
    assert [p.name for p in notes.iterdir()] == ["todo.txt"]
    # --force: the run goes ahead into it and its files replace the earlier run's
    proc = sitl_run(scen, out, "--no-plots", "--seed", "7", "--force", timeout=180, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert summary_of(out)["seed"] == 7 and summary_of(out)["passed"] is True


def test_default_out_dirs_never_collide(tmp_path):
    """Two runs in the same second, or side by side: each gets (and has created) its own."""
    sc = load_scenario(hover_scenario(tmp_path, "hover15", 15.0, settled_s=10.0))
    first, second = default_out_dir(sc, tmp_path / "runs"), default_out_dir(sc, tmp_path / "runs")
    assert first != second and first.is_dir() and second.is_dir()
    assert first.name.startswith("hover15-") and second.name.startswith(first.name)
    from harness.runner.outdir import claim_new_dir

    claimed: list[Path] = []
    threads = [
        threading.Thread(target=lambda: claimed.append(claim_new_dir(tmp_path / "race", "x")))
        for _ in range(8)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert len(set(claimed)) == 8 and all(p.is_dir() for p in claimed)


@pytest.mark.timeout(240)
def test_sweep_out_that_holds_files_is_refused_unchanged_unless_force(earlier_run, tmp_path):
    import shutil

    scen, run = earlier_run
    sweep = tmp_path / "sweep"
    shutil.copytree(run, sweep / "seed-0000")
    (sweep / "sweep.json").write_text('{"earlier": true}\n')
    before = snapshot(sweep)
    argv = ["sweep", str(scen), "--runs", "1", "--workers", "1", "--out", str(sweep),
            "--no-progress", "--no-figures"]  # fmt: skip
    proc = subprocess.run(
        [sys.executable, "-m", "harness.cli", *argv], capture_output=True, text=True,
        timeout=120, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert str(sweep) in proc.stderr and "--force" in proc.stderr and "--rescan" in proc.stderr
    assert snapshot(sweep) == before
    earlier_start = summary_of(sweep / "seed-0000")["started_utc"]
    time.sleep(1.1)  # started_utc has whole seconds
    assert sitl_main([*argv, "--force"]) == 0
    s = summary_of(sweep / "seed-0000")
    assert s["started_utc"] != earlier_start and s["passed"] is True
    doc = json.loads((sweep / "sweep.json").read_text())
    assert doc["aggregate"]["runs"] == 1 and doc["aggregate"]["passed"] == 1
