"""sitl run --live: the JSON endpoint during a real run, a port in use, and the page in a real
headless Chromium (Playwright, marked browser)."""

from __future__ import annotations

import json
import shutil
import socket
import urllib.request
from pathlib import Path

import pytest
from sitl_cli import run_args
from toml_text import tiny_smp_scenario

from harness.runner.cli import EXIT_OK, EXIT_USAGE, run_command
from harness.runner.live import LiveState, LiveView

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str) -> tuple[str, bytes]:
    with urllib.request.urlopen(url, timeout=5) as r:
        return r.headers["Content-Type"], r.read()


@pytest.mark.timeout(120)
def test_state_json_during_a_real_run(tmp_path, capsys):
    sc = tmp_path / "tiny.toml"
    sc.write_text(tiny_smp_scenario("smp_live", 12.0, 4.0, noise_free=True))
    port = _free_tcp_port()
    seen: list[dict] = []

    def during(t_s, handles):  # the runner's progress hook: the run is still going
        if t_s in (6.0, 10.0):
            seen.append(json.loads(_get(f"http://127.0.0.1:{port}/state.json")[1]))

    args = run_args(sc, tmp_path / "run", no_plots=True, mcap=False, no_replay=True,
                    live_port=port)  # fmt: skip
    assert run_command(args, on_progress=during) == EXIT_OK
    assert f"live view: http://127.0.0.1:{port}/" in capsys.readouterr().err
    assert [s["t_s"] for s in seen] == [6.0, 10.0]
    for i, s in enumerate(seen):
        assert s["name"] == "smp_live" and s["duration_s"] == 12.0 and s["finished"] is None
        # truth.csv is flushed once per sim second: the first poll's pose is at most ~1 s
        # behind. The tails are re-read at most every 0.1 s of wall time, and 4 sim s can take
        # less than that on a fast run, so the second poll may get the first one's rows.
        assert s["pose"]["time_s"] <= s["t_s"]
        if i == 0 or s["pose"]["time_s"] != seen[0]["pose"]["time_s"]:
            assert s["t_s"] - 1.5 <= s["pose"]["time_s"]
        assert s["pose"]["agl_m"] > 0 and s["rtf"] > 0
        assert s["learner"]["phase"] in ("delay bump", "washout", "learning", "testing")
        h = s["history"]
        n = len(h["t"])
        assert n == len(h["alt"]) == len(h["setpoint"]) >= 10 * (s["pose"]["time_s"] - 1.5)
        assert h["t"] == sorted(h["t"])
    assert len(seen[1]["history"]["t"]) >= len(seen[0]["history"]["t"])
    assert seen[1]["learner"]["setpoint_m"] == 2.0
    with pytest.raises(OSError):  # closed with the run
        _get(f"http://127.0.0.1:{port}/state.json")


def test_live_port_in_use_is_a_usage_error(tmp_path, capsys):
    sc = tmp_path / "tiny.toml"
    sc.write_text(tiny_smp_scenario("smp_live", 2.0, 1.0))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        args = run_args(sc, tmp_path / "run", no_plots=True, live_port=port)
        assert run_command(args) == EXIT_USAGE
    err = capsys.readouterr().err
    assert f"127.0.0.1:{port}: already in use" in err and "--live-port" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run" / "truth.csv").exists()


TRUTH_HEADER = "time_s,north_m,east_m,down_m,agl_m,yaw_rad,thrust_cmd_norm,armed,mode,event\n"
CTL_HEADER = "t_s,phase,smp_phase,alt_sp_m,reward,w_out_norm,delay_steps,halted\n"


def _rows(t0: int, t1: int) -> tuple[str, str]:
    truth = "".join(f"{k / 36:.6f},0.1,{k / 3600:.5f},{-k / 360:.4f},{k / 360 + 0.06:.4f},0,0.6,"
                    f"1,OFFBOARD,\n" for k in range(t0, t1))  # fmt: skip
    ctl = "".join(f"{k / 36:.6f},offboard,1,2.0,-0.5,0.25,3,0\n" for k in range(t0, t1))
    return truth, ctl


def test_state_reads_only_complete_rows(tmp_path):
    truth, ctl = _rows(0, 72)
    (tmp_path / "truth.csv").write_text(TRUTH_HEADER + truth + "2.0,0.1")  # a row half written
    (tmp_path / "controller.csv").write_text(CTL_HEADER + ctl)
    (tmp_path / "controller.log").write_text("fly smp: learning for 550 s\nother\n")
    s = LiveState(tmp_path, "x", 10.0).snapshot()
    assert s["pose"]["time_s"] == pytest.approx(71 / 36) and s["pose"]["mode"] == "OFFBOARD"
    assert len(s["history"]["t"]) == 18  # 2 s of 36 Hz rows, every 4th (>= 0.1 s apart)
    assert s["learner"]["phase"] == "learning" and s["learner"]["w_out_norm"] == 0.25
    assert s["learner"]["status"] == ["fly smp: learning for 550 s"]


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


@pytest.mark.browser
def test_live_page_follows_the_files_in_chromium(browser, tmp_path):
    truth, ctl = _rows(0, 180)
    (tmp_path / "truth.csv").write_text(TRUTH_HEADER + truth)
    (tmp_path / "controller.csv").write_text(CTL_HEADER + ctl)
    state = LiveState(tmp_path, "live test", 20.0)
    view = LiveView(state)
    try:
        page = browser.new_page()
        errors: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda q: None if q.url.startswith(view.url) else errors.append(q.url))
        page.goto(view.url)
        page.wait_for_function("window.live && live.polls >= 1", timeout=10_000)
        assert page.evaluate("live.points") == 45  # 5 s of 36 Hz rows, every 4th (>= 0.1 s)
        assert "height   0.557 m" in page.inner_text("#pose")
        assert "learning" in page.inner_text("#learner")
        state.progress(5.0)
        more, more_ctl = _rows(180, 360)  # the vehicle writes on: the page follows
        with (tmp_path / "truth.csv").open("a") as f:
            f.write(more)
        with (tmp_path / "controller.csv").open("a") as f:
            f.write(more_ctl)
        page.wait_for_function("live.points === 90", timeout=5_000)
        assert "height   1.057 m" in page.inner_text("#pose")
        state.finish("pass")
        page.wait_for_function("live.state.finished === 'pass'", timeout=5_000)
        assert "finished: pass" in page.inner_text("#clock")
        assert errors == []
        page.close()
    finally:
        view.close()
