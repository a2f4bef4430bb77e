"""sitl sweep's report.html: its data from sweep.json, a real sweep writing it, and the page in a
real headless Chromium (Playwright, marked browser)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from toml_text import tiny_smp_scenario

from harness.cli import main as sitl_main
from harness.study.report import histogram, report_data, write_report

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"

#: 8 s of the tiny learner: it stays on the ground, so the test RMSE criterion fails
#: (failure mode never_airborne) in every seed
SCENARIO = tiny_smp_scenario("smp_tiny", 8.0, 2.0, noise_free=True, tail="""
[[criteria]]
expr = "rmse_alt_m < 1 over [6, 8]"
""")  # fmt: skip


def _doc(out: Path) -> dict:
    runs = [
        {"seed": 3, "passed": True, "takeoff_time_s": 41.0, "test_rmse_m": 0.05,
         "failure_mode": None, "detail": "", "wall_time_s": 9.0, "out_dir": str(out / "seed-0003")},
        {"seed": 4, "passed": False, "takeoff_time_s": None, "test_rmse_m": 1.9,
         "failure_mode": "never_airborne", "detail": "on the ground 100% of the test",
         "wall_time_s": 8.0, "out_dir": str(out / "seed-0004")},
        {"seed": 5, "passed": True, "takeoff_time_s": 44.5, "test_rmse_m": 0.07,
         "failure_mode": None, "detail": "", "wall_time_s": 9.5, "out_dir": str(out / "seed-0005")},
    ]  # fmt: skip
    for r in runs[:2]:  # seed 5 wrote no replay
        Path(r["out_dir"]).mkdir(parents=True)
        (Path(r["out_dir"]) / "replay.html").write_text("<!DOCTYPE html><title>r</title>")
    agg = {"runs": 3, "passed": 2, "success_rate": 2 / 3,
           "failure_modes": {"crash": 0, "never_airborne": 1}}  # fmt: skip
    return {"scenario": {"name": "synthetic"}, "aggregate": agg, "runs": runs}


def test_report_data_rows_links_and_histograms(tmp_path):
    d = report_data(_doc(tmp_path), tmp_path)
    assert [(r["seed"], r["passed"], r["mode"]) for r in d["rows"]] == [
        (3, True, ""), (4, False, "never_airborne"), (5, True, "")
    ]  # fmt: skip
    assert [r["replay"] for r in d["rows"]] == ["seed-0003/replay.html", "seed-0004/replay.html",
                                               None]  # fmt: skip
    assert sum(d["takeoff_hist"]["passed"]) == 2 and sum(d["takeoff_hist"]["failed"]) == 0
    assert sum(d["rmse_hist"]["passed"]) == 2 and sum(d["rmse_hist"]["failed"]) == 1
    h = histogram([1.0, 1.0], [None])
    assert h["edges"][0] < 1.0 < h["edges"][-1] and sum(h["passed"]) == 2
    page = write_report(_doc(tmp_path / "b"), tmp_path / "b").read_text()
    assert "never_airborne" in page and "http" not in page.split("<script")[0]


@pytest.fixture(scope="module")
def sweep_out(tmp_path_factory) -> Path:
    """A real 2-seed sweep of the tiny scenario, 1 worker (~3 s)."""
    tmp = tmp_path_factory.mktemp("sweep_report")
    sc = tmp / "tiny.toml"
    sc.write_text(SCENARIO)
    out = tmp / "sweep"
    code = sitl_main(["sweep", str(sc), "--runs", "2", "--workers", "1", "--out", str(out),
                      "--seed0", "7", "--no-progress", "--no-figures"])  # fmt: skip
    assert code == 0
    return out


@pytest.mark.timeout(120)
def test_a_real_sweep_writes_report_html(sweep_out):
    doc = json.loads((sweep_out / "sweep.json").read_text())
    page = (sweep_out / "report.html").read_text()
    for r in doc["runs"]:
        assert not r["passed"] and r["failure_mode"] == "never_airborne"
        assert f"data-seed='{r['seed']}'" in page
        assert f"href='seed-{r['seed']:04d}/replay.html'" in page
        assert (sweep_out / f"seed-{r['seed']:04d}" / "replay.html").is_file()
    assert "passed <b>0/2</b>" in page


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright not installed (pip install -e '.[test]')"
    )
    if not Path(CHROMIUM).is_file():
        pytest.skip(f"no Chromium at {CHROMIUM} (Debian: apt-get install -y chromium)")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


def _open(browser, path: Path, ready: str = "window.report && window.report.ready"):
    page = browser.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    allowed = {path.as_uri()}
    page.on("request", lambda q: None if q.url in allowed or "replay.html" in q.url
            else errors.append(q.url))  # fmt: skip
    page.goto(path.as_uri())
    page.wait_for_function(ready, timeout=10_000)
    return page, errors


def _rows(page) -> list[dict]:
    return page.evaluate("""[...document.querySelectorAll('#runs tbody tr')].map(tr => ({
        seed: +tr.dataset.seed, verdict: tr.querySelector('.verdict').textContent,
        mode: tr.querySelector('.mode').textContent,
        href: tr.querySelector('a.replay') ? tr.querySelector('a.replay').href : null}))""")


@pytest.mark.browser
def test_synthetic_report_in_chromium(browser, tmp_path):
    path = write_report(_doc(tmp_path), tmp_path)
    page, errors = _open(browser, path)
    rows = _rows(page)
    assert [(r["seed"], r["verdict"], r["mode"]) for r in rows] == [
        (3, "PASS", ""), (4, "FAIL", "never_airborne"), (5, "PASS", "")
    ]  # fmt: skip
    assert rows[0]["href"] == (tmp_path / "seed-0003" / "replay.html").as_uri()
    assert rows[2]["href"] is None
    plots = page.evaluate("report.plots")
    # histograms count every finite value; per seed: one point per finite value
    assert plots == {"takeoff_hist": 2, "rmse_hist": 3, "takeoff_seed": 2, "rmse_seed": 3}
    assert errors == []
    page.close()


@pytest.mark.browser
@pytest.mark.timeout(120)
def test_real_sweep_report_in_chromium_links_to_each_replay(browser, sweep_out):
    doc = json.loads((sweep_out / "sweep.json").read_text())
    page, errors = _open(browser, sweep_out / "report.html")
    rows = _rows(page)
    assert [r["seed"] for r in rows] == [r["seed"] for r in doc["runs"]] == [7, 8]
    assert all(r["verdict"] == "FAIL" and r["mode"] == "never_airborne" for r in rows)
    for r in rows:
        assert r["href"] == (sweep_out / f"seed-{r['seed']:04d}" / "replay.html").as_uri()
    assert page.evaluate("report.plots.rmse_seed") == 2
    page.click(f"tr[data-seed='{rows[1]['seed']}'] a.replay")  # the link opens that run's replay
    page.wait_for_function("window.replay && window.replay.ready", timeout=10_000)
    assert page.url == rows[1]["href"] and page.evaluate("replay.n") > 100
    assert errors == []
    page.close()
