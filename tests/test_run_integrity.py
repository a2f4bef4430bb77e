"""A run's verdict and its data survive a stop mid-run and a reused ``--out`` (issue 17, defects
5 and 6), on the real processes: ``sitl run`` / ``sitl sweep`` with the vehicle and ``fly pid``.

Defect 5: a run stopped before its scenario's end (SIGTERM or Ctrl-C to ``sitl run``, or a vehicle
that ends early) must never pass: verdict ``incomplete``, exit 3, its data up to the stop and its
summary.json kept; a sweep counts it as not passed. Defect 6: ``--out`` that holds files is
refused (exit 2, nothing touched) unless ``--force``; default directories never collide.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sitl_cli import run_args, sitl_run

from harness.cli import main as sitl_main
from harness.runner.cli import default_out_dir, run_command
from harness.scenario import load_scenario
from harness.scenario.metrics import read_csv_columns
from harness.study.aggregate import result_from_summary

ROOT = Path(__file__).resolve().parents[1]
STOP_AT_S = 40.0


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


def assert_gone(pids: list[int], within_s: float = 10.0) -> None:
    deadline = time.monotonic() + within_s
    for pid in pids:
        while True:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            assert time.monotonic() < deadline, f"process {pid} still running"
            time.sleep(0.05)


def assert_incomplete(out: Path, reason: str) -> dict:
    """summary.json says incomplete (not passed) for ``reason``, and the data up to the stop is
    there: truth.csv to the reached time, the controller's log, the criteria not judged."""
    s = summary_of(out)
    assert s["verdict"] == "incomplete" and s["passed"] is False and s["complete"] is False, s
    why = s["incomplete_reason"]
    m = re.fullmatch(reason + r" at sim t = (\d+\.\d) s of 120 s(?: \(.*\))?", why)
    assert m, why
    reached = float(m.group(1))
    assert STOP_AT_S <= reached < 110.0, reached
    assert s["failures"] == [f"incomplete: {s['incomplete_reason']}"]
    truth = read_csv_columns(out / "truth.csv")
    assert truth["time_s"][-1] == pytest.approx(s["sim_time_s"]) and truth["time_s"][-1] >= 40
    assert read_csv_columns(out / "controller.csv")["t_s"][-1] > STOP_AT_S - 2
    # windows to 120 s are not judged on the 40-odd s that ran (they passed over them)
    by_expr = {c["expr"]: c for c in s["criteria"]}
    for expr in ("rmse_alt_m < 0.05 over [30, end]", "not crashed"):
        assert by_expr[expr]["verdict"] == "incomplete", by_expr[expr]
    assert by_expr["rmse_alt_m < 0.05 over [30, end]"]["value"] < 0.05
    assert all(not p["failed"] for p in s["processes"].values()), s["processes"]
    return s


@pytest.mark.timeout(240)
@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT"])
def test_signal_to_sitl_run_mid_run_is_incomplete_with_its_data_kept(tmp_path, how):
    """SIGTERM (a supervisor, ``timeout``) or Ctrl-C (SIGINT to the terminal's process group)
    at 40 s of a 120 s run: the runner stops the vehicle as at its end, judges, exits 3."""
    scen = hover_scenario(tmp_path, "hover120", 120.0)
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.cli", "run", str(scen), "--out", str(out), "--no-plots"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp_path, start_new_session=True,
    )  # fmt: skip
    err = bytearray()
    reader = threading.Thread(
        target=lambda: [err.extend(c) for c in iter(lambda: proc.stderr.read1(4096), b"")],
        daemon=True,
    )
    reader.start()
    deadline = time.monotonic() + 180
    while True:  # the progress bar redraws every sim second: "41/120 sim s"
        seen = [int(n) for n in re.findall(rb"(\d+)/120 sim s", bytes(err))]
        if seen and max(seen) >= STOP_AT_S:
            break
        assert proc.poll() is None and time.monotonic() < deadline, bytes(err)[-3000:]
        time.sleep(0.02)
    if how == "SIGINT":
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does
    else:
        proc.send_signal(signal.SIGTERM)
    code = proc.wait(60)
    reader.join(10)
    text = err.decode(errors="replace")
    assert code == 3, text[-3000:]
    s = assert_incomplete(out, f"stopped by {how}")
    assert s["stopped_by_signal"] == how
    assert f"INCOMPLETE (stopped by {how} at sim t = " in text
    assert_gone([p["pid"] for p in s["processes"].values()])


@pytest.mark.timeout(240)
def test_vehicle_that_ends_early_does_not_pass_and_a_sweep_counts_it_so(tmp_path):
    """The vehicle itself stopped at 40 s (SIGTERM to it: it exits 0, logs closed): the run is
    judged by the sim time it reached, not by the exit codes; `sitl sweep --rescan` (and a
    sweep's own judgement) counts it as not passed, also from a summary written before."""
    scen = hover_scenario(tmp_path, "hover120", 120.0)
    out = tmp_path / "sweep" / "seed-0000"
    stopped: list[float] = []

    def stop_vehicle(t_s, handles):
        if t_s >= STOP_AT_S and not stopped:
            handles.vehicle.send_signal(signal.SIGTERM)
            stopped.append(t_s)

    code = run_command(run_args(scen, out, no_plots=True), on_progress=stop_vehicle)
    assert stopped and code == 3
    s = assert_incomplete(out, "the vehicle ended")
    assert s["exit_codes"]["vehicle"] == 0 and s["incomplete_reason"].endswith("(exit code 0)")
    r = result_from_summary(s, 0, truth=read_csv_columns(out / "truth.csv"), setpoint_m=2.0)
    assert not r.passed and r.failure_mode == "incomplete", r
    # a summary of this run as the runner wrote it before: passed, no completeness
    legacy = {k: v for k, v in s.items() if k not in ("verdict", "complete", "incomplete_reason")}
    legacy.update(passed=True, failures=[], summary_version=1)
    assert not result_from_summary(legacy, 0).passed
    sweep = tmp_path / "sweep"
    code = sitl_main(["sweep", str(scen), "--rescan", "--out", str(sweep), "--no-progress",
                      "--no-figures"])  # fmt: skip
    assert code == 0
    agg = json.loads((sweep / "sweep.json").read_text())["aggregate"]
    assert agg["runs"] == 1 and agg["passed"] == 0 and agg["failure_modes"]["incomplete"] == 1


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
    earlier = summary_of(out)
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
    assert summary_of(out)["seed"] == 7 and summary_of(out)["verdict"] == "pass"
    # and the real vehicle's truth.csv reaches the scenario's end: complete, passed
    assert earlier["verdict"] == "pass" and earlier["complete"] is True
    assert earlier["incomplete_reason"] is None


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
    assert s["started_utc"] != earlier_start and s["verdict"] == "pass"
    doc = json.loads((sweep / "sweep.json").read_text())
    assert doc["aggregate"]["runs"] == 1 and doc["aggregate"]["passed"] == 1
