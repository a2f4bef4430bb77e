"""Cost of ``sitl run --live``: a lockstep run's wall time with and without the live view.

    python benchmarks/bench_live_view.py [--scenario scenarios/pid_hover.toml] [--repeat 3]
                                         [--poll-hz 4]

Runs ``sitl run SCENARIO --no-progress --no-plots --no-mcap --no-replay`` alternately without
and with ``--live``; with it, a client polls ``/state.json`` at ``--poll-hz`` (as an open page
does: 4 Hz) for the whole run. Prints each pair side by side, the median wall time of each and
their ratio (live / plain; the target is <= 1.05), and the vehicle loop's own real-time factor
(summary.json's ``realtime_factor``).
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
URL_RE = re.compile(r"live view: (http://127\.0\.0\.1:\d+/)")


def _poller(proc: subprocess.Popen, poll_hz: float, polls: list[int]) -> None:
    url = None
    assert proc.stderr is not None
    for line in proc.stderr:  # the URL comes first; then drain the rest
        m = URL_RE.search(line)
        if m and url is None:
            url = m.group(1)
            threading.Thread(target=_poll, args=(url, proc, poll_hz, polls), daemon=True).start()


def _poll(url: str, proc: subprocess.Popen, poll_hz: float, polls: list[int]) -> None:
    while proc.poll() is None:
        try:
            with urllib.request.urlopen(url + "state.json", timeout=2) as r:
                json.loads(r.read())
            polls[0] += 1
        except OSError:
            pass
        time.sleep(1.0 / poll_hz)


def run(scenario: Path, out: Path, live: bool, poll_hz: float) -> dict:
    cmd = [sys.executable, "-m", "harness.cli", "run", str(scenario), "--out", str(out),
           "--no-progress", "--no-plots", "--no-mcap", "--no-replay"]  # fmt: skip
    if live:
        cmd.append("--live")
    polls = [0]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    reader = threading.Thread(target=_poller, args=(proc, poll_hz, polls), daemon=True)
    reader.start()
    proc.wait()
    wall = time.perf_counter() - t0
    reader.join(5)
    summary = json.loads((out / "summary.json").read_text())
    return {"wall_s": wall, "rtf": summary.get("realtime_factor"), "polls": polls[0],
            "run_wall_s": summary.get("wall_time_s"),
            "verdict": summary.get("verdict")}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "pid_hover.toml")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--poll-hz", type=float, default=4.0)
    a = ap.parse_args(argv)
    plain, live = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.repeat):
            order = (False, True) if i % 2 == 0 else (True, False)  # alternate who goes first
            for is_live in order:
                r = run(a.scenario, Path(tmp) / f"{i}-{is_live}", is_live, a.poll_hz)
                (live if is_live else plain).append(r)
            print(f"pair {i + 1}: plain {plain[-1]['wall_s']:.2f} s wall "
                  f"({plain[-1]['rtf']:.0f}x), live {live[-1]['wall_s']:.2f} s wall "
                  f"({live[-1]['rtf']:.0f}x, {live[-1]['polls']} polls of state.json)")  # fmt: skip
    mp = statistics.median(r["wall_s"] for r in plain)
    ml = statistics.median(r["wall_s"] for r in live)
    rp = statistics.median(r["run_wall_s"] for r in plain)
    rl = statistics.median(r["run_wall_s"] for r in live)
    print(
        f"median wall of the command: plain {mp:.2f} s, live {ml:.2f} s, ratio {ml / mp:.3f} "
        f"(includes the live view's {2 * 0.25:g} s linger for the page to get the verdict)"
    )
    print(
        f"median wall of the run (summary.json wall_time_s, lockstep start..stop): plain "
        f"{rp:.2f} s, live {rl:.2f} s; ratio live/plain {rl / rp:.3f} (target <= 1.05)"
    )
    print(f"verdicts {[r['verdict'] for r in plain + live]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
