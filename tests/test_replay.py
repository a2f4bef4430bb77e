"""replay.html: its data, and the page itself in a real headless Chromium (Playwright)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from harness.runner.replay import MAX_POINTS, phase_spans, replay_data, write_replay
from harness.scenario.metrics import RunData, SetpointSchedule

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def _run(n: int = 900, cut: int | None = None) -> RunData:
    t = np.arange(n) / 36.0
    alt = np.minimum(t / 5, 2.0)
    truth = {
        "time_s": t, "north_m": 0.2 * np.sin(t / 3), "east_m": 0.2 * np.cos(t / 3) - 0.2,
        "down_m": -alt, "alt_m": alt, "agl_m": alt + 0.06, "yaw_rad": 0.01 * t,
        "thrust_cmd_norm": 0.6 + 0.05 * np.sin(t), "event": np.array([""] * n, dtype="<U32"),
    }  # fmt: skip
    truth["event"][200] = "push starts"
    phase = np.where(t < 2, -1.0, np.where(t < 5, 0.0, np.where(t < 20, 1.0, 2.0)))
    ctl = {"t_s": t, "smp_phase": phase, "reward": -np.abs(alt - 2.0)}
    if cut is not None:
        truth = {k: v[:cut] for k, v in truth.items()}
        ctl = {k: v[:cut] for k, v in ctl.items()}
    return RunData(truth, SetpointSchedule.constant(2.0), n / 36.0, ctl)


def test_replay_data_decimates_and_marks_phases_and_events():
    d = replay_data(_run(), [{"type": "push", "t_s": 5.5, "end_s": 6.0}], "x")
    assert len(d["t"]) == len(d["alt"]) == len(d["setpoint"]) == len(d["east"]) == 900
    assert [p["name"] for p in d["phases"]] == ["delay bump", "washout", "learning", "testing"]
    assert [e["text"] for e in d["events"]] == ["push starts", "push starts", "push ends"]
    big = _run(3 * MAX_POINTS + 5)
    assert len(replay_data(big)["t"]) <= MAX_POINTS
    assert phase_spans({"t_s": np.array([0.0, 1.0]), "phase": np.array(["a", "b"])}) == [
        (0.0, 1.0, "a"), (1.0, 1.0, "b")
    ]  # fmt: skip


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


def _open(browser, path: Path):
    page = browser.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    # self-contained: the page itself is the only thing loaded
    page.on("request", lambda q: None if q.url == path.as_uri() else errors.append(q.url))
    page.goto(path.as_uri())
    page.wait_for_function("window.replay && window.replay.ready", timeout=10_000)
    return page, errors


@pytest.mark.browser
@pytest.mark.parametrize("cut", [None, 377])  # 377: a run stopped early, mid-phase
def test_page_loads_plots_every_point_and_the_slider_moves_the_vehicle(browser, tmp_path, cut):
    data = _run(cut=cut)
    path = write_replay(data, tmp_path / "replay.html", title="replay test")
    n = data.truth["time_s"].size
    page, errors = _open(browser, path)
    r = page.evaluate("({n: replay.n, index: replay.index, marker: replay.marker, "
                      "points: replay.panels.map(p => p.points), max: +slider.max})")  # fmt: skip
    assert r["n"] == n and r["max"] == n - 1 and r["index"] == 0
    assert r["points"] == [2 * n, n, n]  # altitude + setpoint, thrust, reward
    page.locator("#slider").fill(str(n - 1))
    moved = page.evaluate("({index: replay.index, marker: replay.marker})")
    assert moved["index"] == n - 1
    assert np.hypot(*np.subtract(moved["marker"], r["marker"])) > 5  # px on the 3-D canvas
    assert f"t = {data.truth['time_s'][-1]:.2f} s" in page.inner_text("#info")
    page.click("#play")
    page.wait_for_function(f"replay.index < {n - 1}", timeout=5_000)  # wrapped to the start
    page.click("#play")
    assert "push starts" in page.inner_text("#events")
    assert errors == []
    page.close()


@pytest.mark.browser
def test_replay_of_a_real_run_in_chromium(browser, tmp_path):
    """sitl run writes replay.html next to its logs; it opens without network or errors."""
    from sitl_cli import run_args

    from harness.runner.cli import run_command
    from harness.scenario.metrics import read_csv_columns

    root = Path(__file__).resolve().parents[1]
    text = (root / "scenarios" / "pid_hover.toml").read_text()
    text = text.replace("duration_s = 90.0", "duration_s = 8.0").replace("[30, 90]", "[6, 8]")
    sc = tmp_path / "short.toml"
    sc.write_text(text.replace("[10, 90]", "[6, 8]"))
    out = tmp_path / "run"
    assert run_command(run_args(sc, out, no_plots=True, mcap=False)) == 0
    n = read_csv_columns(out / "truth.csv")["time_s"].size
    page, errors = _open(browser, out / "replay.html")
    assert page.evaluate("replay.n") == n
    page.locator("#slider").fill(str(n // 2))
    assert page.evaluate("replay.index") == n // 2
    assert errors == []
