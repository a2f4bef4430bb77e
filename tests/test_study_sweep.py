"""sitl sweep end to end: a tiny sweep (2 seeds of a 6 s scenario) through the real launcher
(slow: ~40 s on a loaded 2-core machine)."""

from __future__ import annotations

import json

import pytest
from toml_text import tiny_smp_scenario

from harness.cli import main as sitl_main

SCENARIO = tiny_smp_scenario(
    "smp_tiny",
    6.0,
    3.0,
    noise_free=True,
    tail="""
[[events]]
t_s = 4.5
duration_s = 0.5
type = "controller_pause"

[[criteria]]
expr = "rmse_alt_m < 10 over [4, 6]"
""",
)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_tiny_sweep_writes_sweep_json_and_figures(tmp_path):
    sc = tmp_path / "tiny.toml"
    sc.write_text(SCENARIO)
    out = tmp_path / "sweep"
    code = sitl_main(["sweep", str(sc), "--runs", "2", "--workers", "2", "--out", str(out),
                      "--seed0", "5", "--no-progress"])  # fmt: skip
    assert code == 0
    doc = json.loads((out / "sweep.json").read_text())
    assert [r["seed"] for r in doc["runs"]] == [5, 6]
    agg = doc["aggregate"]
    assert agg["runs"] == 2 and agg["passed"] == 2 and agg["success_rate"] == 1.0
    for r in doc["runs"]:
        assert r["test_window_s"] == [4.0, 6.0] and r["test_rmse_m"] is not None
        assert (out / f"seed-{r['seed']:04d}" / "summary.json").exists()
        assert (out / f"seed-{r['seed']:04d}" / "controller.states.npz").exists()
        # a sweep leaves the tlogs out (sitl sweep --tlog keeps them)
        assert not (out / f"seed-{r['seed']:04d}" / "vehicle.tlog").exists()
    assert "fig5_runs.png" in doc["figures"] and (out / "fig5_runs.png").exists()
    assert "fig2_learning.png" in doc["figures"]
    # --tlog keeps them
    kept = tmp_path / "sweep_tlog"
    code = sitl_main(["sweep", str(sc), "--runs", "1", "--workers", "1", "--out", str(kept),
                      "--seed0", "5", "--no-progress", "--no-figures", "--tlog"])  # fmt: skip
    assert code == 0 and (kept / "seed-0005" / "vehicle.tlog").stat().st_size > 0


def test_scheduler_without_dask_is_a_clear_error(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_dask(name, *a, **k):
        if name.startswith("dask"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    from harness.study.cli import _dask_client

    with pytest.raises(SystemExit, match="cluster"):
        _dask_client("tcp://127.0.0.1:1")


@pytest.mark.timeout(120)
def test_runs_in_threads_of_one_process_keep_their_own_logs(tmp_path, capsys):
    """As on a Dask worker (several tasks in threads of one process): each run's report goes
    to its own run.log, none into the other's or a closed one; the caller's output stays."""
    import threading

    from harness.study.runner import run_seed

    sc = tmp_path / "tiny.toml"
    sc.write_text(SCENARIO)
    out = tmp_path / "sweep"
    results: dict[int, dict] = {}

    def run(seed: int) -> None:
        results[seed] = run_seed(str(sc), seed, str(out), fork=True)

    threads = [threading.Thread(target=run, args=(s,)) for s in (7, 8, 9)]
    for t in threads:
        t.start()
    print("caller's own line")
    for t in threads:
        t.join(100)
    assert sorted(results) == [7, 8, 9]
    for seed, res in results.items():
        assert res["passed"], res
        log = (out / f"seed-{seed:04d}" / "run.log").read_text()
        assert f"seed-{seed:04d}" in log and "PASSED" in log
        assert all(f"seed-{other:04d}" not in log for other in results if other != seed)
        assert "run failed" not in log
    assert "caller's own line" in capsys.readouterr().out
