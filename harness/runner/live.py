"""``sitl run ... --live``: a small local web page that shows the run while it goes.

The runner serves it from a thread (stdlib ``http.server``, bound to 127.0.0.1, so it works on a
headless machine through an SSH tunnel): the current pose, the height over time, the setpoint
and the learner's state, polled by the page as JSON (``/state.json``) four times a second.

Nothing is added to the vehicle's or the controller's loop: the data is what the runner reads
anyway, read only when a page asks (at most :data:`MIN_READ_INTERVAL_S` apart):

- the vehicle's progress line (sim time, once per sim second) through ``sitl run``'s progress
  hook; the real-time factor from it and the wall clock;
- ``truth.csv`` (flushed by the vehicle once per sim second) and ``controller.csv``, tailed from
  where the last read stopped: pose, height, thrust; the learner's phase, reward, |W_out|;
- ``controller.log``'s status lines (``fly smp: ...``, as the console shows them).
"""

from __future__ import annotations

import errno
import html
import http.server
import json
import math
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from harness.runner.canvas_plot import PLOT_JS
from harness.runner.console import STATUS_PREFIXES

#: the page's poll period [s]
POLL_S = 0.25
#: reads of the logs at most this often, however many pages poll [s]
MIN_READ_INTERVAL_S = 0.1
#: height history kept for the plot: at most this many points (halved when full)
MAX_HISTORY = 3000
#: history spacing in sim time [s] (10 Hz of the vehicle's 36 Hz rows)
HISTORY_DT_S = 0.1

TRUTH_FIELDS = ("time_s", "north_m", "east_m", "down_m", "agl_m", "roll_rad", "pitch_rad",
                "yaw_rad", "thrust_cmd_norm", "armed", "mode", "on_ground", "crashed")  # fmt: skip
CONTROLLER_FIELDS = ("t_s", "phase", "smp_phase", "alt_sp_m", "reward", "w_out_norm",
                     "delay_steps", "halted", "cmd_thrust_norm")  # fmt: skip
SMP_PHASES = {-1.0: "delay bump", 0.0: "washout", 1.0: "learning", 2.0: "testing", 3.0: "done"}


class LivePortError(OSError):
    """The live view's port cannot be bound (in use, or not allowed)."""


def _num(text: str) -> float | str | None:
    try:
        v = float(text)
    except ValueError:
        return text or None
    return v if math.isfinite(v) else None


class CsvTail:
    """New complete rows of a CSV that another process appends to."""

    def __init__(self, path: Path, fields: tuple[str, ...]) -> None:
        self.path, self.fields = path, fields
        self._pos = 0
        self._index: dict[str, int] | None = None

    def read(self) -> list[dict[str, Any]]:
        try:
            with open(self.path, "rb") as f:
                f.seek(self._pos)
                chunk = f.read()
        except OSError:
            return []
        end = chunk.rfind(b"\n") + 1  # a row still being written waits for the next read
        self._pos += end
        lines = chunk[:end].decode("utf-8", "replace").splitlines()
        if self._index is None and lines:
            header = lines.pop(0).split(",")
            self._index = {k: header.index(k) for k in self.fields if k in header}
        rows = []
        for ln in lines:
            cells = ln.split(",")
            if len(cells) < 2:
                continue
            rows.append({k: _num(cells[i]) for k, i in (self._index or {}).items()
                         if i < len(cells)})  # fmt: skip
        return rows


class LiveState:
    """What the page shows, gathered from the run's files and progress reports."""

    def __init__(self, out_dir: Path, name: str, duration_s: float) -> None:
        self.name, self.duration_s = name, duration_s
        self.truth = CsvTail(out_dir / "truth.csv", TRUTH_FIELDS)
        self.controller = CsvTail(out_dir / "controller.csv", CONTROLLER_FIELDS)
        self.controller_log = out_dir / "controller.log"
        self._log_pos = 0
        self._lock = threading.Lock()
        self._last_read = -math.inf
        self.t_s: float | None = None
        self.rtf: float | None = None
        self._progress: tuple[float, float] | None = None  # (sim, wall) of the previous line
        self.pose: dict[str, Any] = {}
        self.learner: dict[str, Any] = {}
        self.status: list[str] = []
        self.hist_t: list[float] = []
        self.hist_alt: list[float | None] = []
        self.hist_sp: list[float | None] = []
        self._hist_dt = HISTORY_DT_S
        self._sp: float | None = None
        self.finished: str | None = None
        self.polls = 0

    def progress(self, t_s: float) -> None:
        """The vehicle's progress line (``sitl run``'s progress hook, once per sim second)."""
        now = time.perf_counter()
        with self._lock:
            if self._progress is not None and now > self._progress[1]:
                self.rtf = (t_s - self._progress[0]) / (now - self._progress[1])
            self._progress = (t_s, now)
            self.t_s = t_s

    def finish(self, verdict: str) -> None:
        with self._lock:
            self.finished = verdict

    def _read_log(self) -> None:
        try:
            with open(self.controller_log, "rb") as f:
                f.seek(self._log_pos)
                chunk = f.read()
        except OSError:
            return
        end = chunk.rfind(b"\n") + 1
        self._log_pos += end
        for ln in chunk[:end].decode("utf-8", "replace").splitlines():
            if ln.strip().startswith(STATUS_PREFIXES):
                self.status = [*self.status, ln.strip()][-8:]

    def _refresh(self) -> None:
        for row in self.controller.read():
            self.learner = row
            if isinstance(row.get("alt_sp_m"), float):
                self._sp = row["alt_sp_m"]
        for row in self.truth.read():
            t = row.get("time_s")
            if not isinstance(t, float):
                continue
            self.pose = row
            if not self.hist_t or t >= self.hist_t[-1] + self._hist_dt - 1e-9:
                self.hist_t.append(t)
                self.hist_alt.append(row.get("agl_m"))
                self.hist_sp.append(self._sp)
                if len(self.hist_t) >= MAX_HISTORY:  # keep every other point, twice the spacing
                    self.hist_t, self.hist_alt = self.hist_t[::2], self.hist_alt[::2]
                    self.hist_sp = self.hist_sp[::2]
                    self._hist_dt *= 2
        self._read_log()

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            self.polls += 1
            now = time.perf_counter()
            if now - self._last_read >= MIN_READ_INTERVAL_S:
                self._last_read = now
                self._refresh()
            ln = self.learner
            phase = ln.get("smp_phase")
            return {
                "name": self.name, "duration_s": self.duration_s, "t_s": self.t_s,
                "rtf": self.rtf, "finished": self.finished, "pose": dict(self.pose),
                "learner": {
                    "phase": SMP_PHASES.get(phase, ln.get("phase")) if phase is not None
                    else ln.get("phase"),
                    "reward": ln.get("reward"), "w_out_norm": ln.get("w_out_norm"),
                    "delay_steps": ln.get("delay_steps"), "halted": ln.get("halted"),
                    "setpoint_m": ln.get("alt_sp_m"), "thrust": ln.get("cmd_thrust_norm"),
                    "session": ln.get("phase"), "status": list(self.status),
                },
                "history": {"t": list(self.hist_t), "alt": list(self.hist_alt),
                            "setpoint": list(self.hist_sp)},
            }  # fmt: skip


class _Handler(http.server.BaseHTTPRequestHandler):
    state: LiveState  # set on the server's subclass

    def do_GET(self) -> None:  # http.server's name
        path = self.path.split("?", 1)[0]
        if path == "/state.json":
            body = json.dumps(self.server.state.snapshot(), allow_nan=False).encode()  # type: ignore[attr-defined]
            ctype = "application/json"
        elif path in ("/", "/index.html"):
            name = html.escape(self.server.state.name)  # type: ignore[attr-defined]
            body = _PAGE.replace("@NAME@", name).encode()
            ctype = "text/html; charset=utf-8"
        else:
            self.send_error(404)
            return
        self.send_response(200)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, format: str, *args: Any) -> None:  # quiet
        pass


class LiveView:
    """The live page's server: ``start()`` binds ``host:port`` (0: a free port) and serves from
    a daemon thread; ``url``; ``close()``. A port that cannot be bound is :class:`LivePortError`."""

    def __init__(self, state: LiveState, port: int = 0, host: str = "127.0.0.1") -> None:
        self.state = state
        try:
            self._server = http.server.ThreadingHTTPServer((host, port), _Handler)
        except OSError as exc:
            why = ("already in use" if exc.errno == errno.EADDRINUSE
                   else exc.strerror or str(exc))  # fmt: skip
            raise LivePortError(
                exc.errno,
                f"live view: cannot listen on {host}:{port}: {why} (choose another "
                "--live-port, or 0 for a free one)",
            ) from None
        self._server.daemon_threads = True
        self._server.state = state  # type: ignore[attr-defined]
        self._thread = threading.Thread(
            target=self._server.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True,
            name="sitl-live-view",
        )  # fmt: skip
        self._thread.start()

    @property
    def port(self) -> int:
        return self._server.server_address[1]

    @property
    def url(self) -> str:
        host = self._server.server_address[0]
        return f"http://{host}:{self.port}/"

    def hook(self, then: Callable[..., None] | None = None) -> Callable[..., None]:
        """A ``sitl run`` progress hook that feeds the view (and calls ``then``, if given)."""

        def on_progress(t_s: float, handles: Any) -> None:
            self.state.progress(t_s)
            if then is not None:
                then(t_s, handles)

        return on_progress

    def close(self, summary_json: Path | None = None, linger_s: float = 2 * POLL_S) -> None:
        """Stop serving; first, if a page is watching, let it fetch the run's verdict (from
        ``summary_json``) for ``linger_s``."""
        verdict = "ended"
        try:
            if summary_json is not None:
                verdict = json.loads(summary_json.read_text()).get("verdict", verdict)
        except (OSError, ValueError):
            pass
        self.state.finish(verdict)
        if self.state.polls:
            time.sleep(linger_s)
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(2.0)


def start_live(scenario: Any, paths: Any, port: int = 0) -> LiveView:
    """The live view of a ``sitl run`` of ``scenario`` into ``paths`` (a RunPaths), serving;
    its URL printed on stderr."""
    view = LiveView(LiveState(paths.out_dir, scenario.name, scenario.duration_s), port)
    tunnel = f"ssh -L {view.port}:127.0.0.1:{view.port} HOST"
    print(f"sitl run: live view: {view.url} (local only; from elsewhere: {tunnel})",
          file=sys.stderr, flush=True)  # fmt: skip
    return view


_PAGE = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>@NAME@ - live</title>
<link rel="icon" href="data:,">
<style>
body{font:13px system-ui,sans-serif;margin:8px;background:#fafafa;color:#222}
canvas{background:#fff;border:1px solid #ccc;margin:0 4px 4px 0}
#main{display:flex;gap:8px;flex-wrap:wrap}.box{font-family:monospace;white-space:pre}
</style></head><body>
<h3>@NAME@ <span id="clock"></span></h3>
<div id="main"><div><canvas id="alt" width="640" height="220"></canvas><br>
<canvas id="xy" width="300" height="300" title="north-east track (top view)"></canvas></div>
<div><b>pose</b><div id="pose" class="box"></div><b>learner</b><div id="learner" class="box">
</div><div id="status" class="box" style="color:#555"></div></div></div>
<script>
"use strict";
@PLOT_JS@
const L = {polls: 0, errors: 0, state: null, points: 0};
window.live = L;
const f = (v, d) => (fin(v) ? v.toFixed(d) : "-");
const deg = v => (fin(v) ? (v * 180 / Math.PI).toFixed(1) + " deg" : "-");
const track = [];
function draw(s) {
  const p = s.pose, l = s.learner, h = s.history;
  document.getElementById("clock").textContent = (s.finished ? "finished: " + s.finished + ", "
    : "") + "t = " + f(s.t_s, 0) + " / " + s.duration_s + " s sim, " + f(s.rtf, 0) + "x real time";
  document.getElementById("pose").textContent =
    "t        " + f(p.time_s, 2) + " s\nnorth    " + f(p.north_m, 3) + " m\neast     " +
    f(p.east_m, 3) + " m\nheight   " + f(p.agl_m, 3) + " m (agl)\nroll     " + deg(p.roll_rad) +
    "\npitch    " + deg(p.pitch_rad) + "\nyaw      " + deg(p.yaw_rad) + "\nthrust   " +
    f(p.thrust_cmd_norm, 3) + "\nmode     " + (p.mode || "-") + (p.armed ? ", armed" : "");
  document.getElementById("learner").textContent =
    "phase    " + (l.phase || "-") + "\nsession  " + (l.session || "-") + "\nsetpoint " +
    f(l.setpoint_m, 2) + " m\nreward   " + f(l.reward, 4) + "\n|W_out|  " + f(l.w_out_norm, 4) +
    "\ndelay    " + f(l.delay_steps, 0) + " steps" + (l.halted ? "\nHALTED" : "");
  document.getElementById("status").textContent = l.status.join("\n");
  const t1 = Math.max(s.duration_s, h.t.length ? h.t[h.t.length - 1] : 1);
  const vr = valueRange([h.alt, h.setpoint]), [ylo, yhi] = padRange(Math.min(0, vr.lo), vr.hi);
  const ax = new Axes(document.getElementById("alt"), 0, t1, ylo, yhi);
  ax.clear(); ax.frame("height above ground [m] / setpoint (dashed)", " s");
  L.points = ax.line(h.t, h.alt, "#1f77b4");
  ax.line(h.t, h.setpoint, "#000", 0.8, [6, 4]);
  if (fin(p.time_s)) ax.vline(p.time_s, "#d62728", 1.5);
  if (fin(p.north_m) && fin(p.east_m)) track.push([p.east_m, p.north_m]);
  if (track.length > 2000) track.splice(0, track.length - 2000);
  const e = track.map(q => q[0]), n = track.map(q => q[1]);
  const re = valueRange([e]), rn = valueRange([n]);
  const c = [(re.lo + re.hi) / 2, (rn.lo + rn.hi) / 2];
  const half = Math.max(0.5, re.hi - re.lo, rn.hi - rn.lo) * 0.6;
  const xy = new Axes(document.getElementById("xy"), c[0] - half, c[0] + half, c[1] - half,
                      c[1] + half);
  xy.clear(); xy.frame("east [m] / north [m]", "");
  if (track.length) {
    xy.line(e, n, "#1f77b4", 1);
    xy.points([e[e.length - 1]], [n[n.length - 1]], "#d62728", 5);
  }
}
async function poll() {
  try {
    const r = await fetch("state.json", {cache: "no-store"});
    L.state = await r.json(); L.polls++;
    draw(L.state);
    if (L.state.finished) return;
  } catch (err) {
    L.errors++;  // the run ended and its server closed
    document.getElementById("clock").textContent += " (run over: the server has closed)";
    return;
  }
  setTimeout(poll, 250);
}
poll();
</script></body></html>
""".replace("@PLOT_JS@", PLOT_JS)
