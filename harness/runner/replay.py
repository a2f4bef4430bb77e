"""``replay.html``: one self-contained page to replay a run in any browser, offline.

A 3-D trajectory (drag to turn it, wheel to zoom), time series of altitude / setpoint, thrust and
the learner's reward with the learning phases shaded and the events marked, and a time slider
(or play) that moves the vehicle along both. Our own ~200 lines of canvas JavaScript, no library
and no network: the page is ~50 bytes per plotted sample (about 0.3 MB for a 680 s run at
the 4000-sample cap), small enough for every run of a sweep to keep one.

Written after the run from :class:`RunData` (what the evaluation read), like run.mcap.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from harness.runner.canvas_plot import PLOT_JS, script_json
from harness.runner.mcap_log import event_entries
from harness.scenario.metrics import RunData

#: at most this many samples are plotted (evenly decimated; the slider steps through them)
MAX_POINTS = 4000
#: ``smp_phase`` codes of ``fly smp`` (controllers/policies/smp.py) -> names
SMP_PHASES = {-1.0: "delay bump", 0.0: "washout", 1.0: "learning", 2.0: "testing", 3.0: "done"}


def _series(col: np.ndarray | None, idx: np.ndarray, digits: int = 4) -> list[float | None] | None:
    """``col[idx]`` rounded, nan -> null; ``None`` if the column is absent or not numeric."""
    if col is None or col.dtype.kind != "f":
        return None
    vals = np.round(col[idx].astype(float), digits)
    return [v if math.isfinite(v) else None for v in vals.tolist()]


def phase_spans(ctl: Mapping[str, np.ndarray] | None) -> list[tuple[float, float, str]]:
    """(t0, t1, name) of the learner's phases (``smp_phase``), else of the controller
    session's (``phase``): consecutive rows with the same value."""
    if not ctl or "t_s" not in ctl or ctl["t_s"].dtype.kind != "f" or ctl["t_s"].size == 0:
        return []
    t = ctl["t_s"]
    col = ctl.get("smp_phase")
    if col is not None and col.dtype.kind == "f":
        names = [SMP_PHASES.get(float(v), "") if math.isfinite(v) else "" for v in col.tolist()]
    elif "phase" in ctl:
        names = [str(v) for v in ctl["phase"].tolist()]
    else:
        return []
    spans: list[tuple[float, float, str]] = []
    start = 0
    for i in range(1, len(names) + 1):
        if i == len(names) or names[i] != names[start]:
            if names[start]:
                end = float(t[i]) if i < len(names) else float(t[-1])
                spans.append((float(t[start]), end, names[start]))
            start = i
    return spans


def replay_data(
    data: RunData, events: Sequence[Mapping[str, Any]] = (), title: str = ""
) -> dict[str, Any]:
    """What the page plots (also what its tests compare against)."""
    truth = data.truth
    t = truth["time_s"]
    n = t.size
    step = max(1, math.ceil(n / MAX_POINTS))
    idx = np.arange(0, n, step)
    alt_name = "agl_m" if data.alt_reference == "agl" and "agl_m" in truth else "alt_m"
    sp_alt = data.setpoints.at(t[idx])[0] if n else np.array([])
    out: dict[str, Any] = {
        "title": title,
        "t": _series(t, idx, 3),
        "east": _series(truth.get("east_m"), idx),
        "north": _series(truth.get("north_m"), idx),
        "up": _series(-truth["down_m"], idx) if "down_m" in truth else None,
        "alt": _series(truth.get(alt_name), idx),
        "alt_label": "height above ground [m]" if alt_name == "agl_m" else "up from start [m]",
        "setpoint": _series(np.asarray(sp_alt, float), np.arange(idx.size)),
        "thrust": _series(truth.get("thrust_cmd_norm"), idx),
        "yaw": _series(truth.get("yaw_rad"), idx),
        "events": [
            {"t": round(ts, 3), "source": s, "text": x} for ts, s, x in event_entries(data, events)
        ],
        "phases": [{"t0": a, "t1": b, "name": nm} for a, b, nm in phase_spans(data.controller)],
        "reward": None,
        "reward_t": None,
    }  # fmt: skip
    ctl = data.controller or {}
    ct, rew = ctl.get("t_s"), ctl.get("reward")
    if ct is not None and rew is not None and ct.dtype.kind == "f" and rew.dtype.kind == "f":
        cidx = np.arange(0, ct.size, max(1, math.ceil(ct.size / MAX_POINTS)))
        out["reward"], out["reward_t"] = _series(rew, cidx), _series(ct, cidx, 3)
    return out


def write_replay(
    data: RunData, path: Path, events: Sequence[Mapping[str, Any]] = (), title: str = ""
) -> Path:
    t = data.truth.get("time_s")
    if t is None or t.dtype.kind != "f" or t.size == 0:
        raise ValueError("truth.csv has no rows: nothing to replay")
    page = _PAGE.replace("@TITLE@", html.escape(title or "run")).replace(
        "@DATA@", script_json(replay_data(data, events, title))
    )
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
    return path


_PAGE = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>@TITLE@ - replay</title>
<style>
body{font:13px system-ui,sans-serif;margin:8px;background:#fafafa;color:#222}
#top{display:flex;gap:8px;align-items:center;margin:4px 0}
#slider{flex:1}#main{display:flex;gap:8px;flex-wrap:wrap}
canvas{background:#fff;border:1px solid #ccc}#plots canvas{display:block;margin-bottom:4px}
#info{font-family:monospace;white-space:pre}
</style></head><body>
<h3 id="title">@TITLE@</h3>
<div id="top"><button id="play">play</button><input id="slider" type="range" min="0" value="0">
<span id="info"></span></div>
<div id="main"><canvas id="view3d" width="520" height="460" title="drag: turn, wheel: zoom">
</canvas><div id="plots"></div></div>
<script id="data" type="application/json">@DATA@</script>
<script>
"use strict";
@PLOT_JS@
const D = JSON.parse(document.getElementById("data").textContent);
const N = D.t.length, slider = document.getElementById("slider");
slider.max = N - 1;
const PHASE_COLOURS = ["#fde2c4", "#d6eadf", "#dbe4f6", "#f1d6ef", "#eeeeee"];
const R = {n: N, index: 0, az: -0.6, el: 0.5, zoom: 1, panels: []};
window.replay = R;
// ---- 3-D view: orthographic, ENU, z up ----
const c3 = document.getElementById("view3d"), g3 = c3.getContext("2d");
const P = [];
for (let i = 0; i < N; i++) P.push([D.east ? D.east[i] : 0, D.north ? D.north[i] : 0,
                                     D.up ? D.up[i] : (D.alt ? D.alt[i] : 0)]);
let lo = [Infinity, Infinity, 0], hi = [-Infinity, -Infinity, -Infinity];
for (const p of P) for (let k = 0; k < 3; k++) if (fin(p[k])) {
  lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); }
for (let k = 0; k < 3; k++) if (!Number.isFinite(lo[k])) { lo[k] = 0; hi[k] = 1; }
const mid = [0, 1, 2].map(k => (lo[k] + hi[k]) / 2);
const span = Math.max(0.5, ...[0, 1, 2].map(k => hi[k] - lo[k]));
function project(p) {
  const x = p[0] - mid[0], y = p[1] - mid[1], z = p[2] - mid[2];
  const ca = Math.cos(R.az), sa = Math.sin(R.az), ce = Math.cos(R.el), se = Math.sin(R.el);
  const xr = ca * x - sa * y, yr = sa * x + ca * y;
  const s = R.zoom * 0.8 * Math.min(c3.width, c3.height) / span;
  return [c3.width / 2 + s * xr, c3.height / 2 - s * (ce * z - se * yr)];
}
function line3(a, b, colour, w) {
  const p = project(a), q = project(b);
  g3.strokeStyle = colour; g3.lineWidth = w || 1;
  g3.beginPath(); g3.moveTo(p[0], p[1]); g3.lineTo(q[0], q[1]); g3.stroke();
}
function draw3d() {
  g3.clearRect(0, 0, c3.width, c3.height);
  const gs = Math.pow(10, Math.floor(Math.log10(span))) / 2, z0 = Math.min(0, lo[2]);
  const x0 = Math.floor((mid[0] - span) / gs) * gs, y0 = Math.floor((mid[1] - span) / gs) * gs;
  for (let k = 0; k <= 4 * span / gs; k++) {
    line3([x0 + k * gs, y0, z0], [x0 + k * gs, y0 + 2 * span, z0], "#eee");
    line3([x0, y0 + k * gs, z0], [x0 + 2 * span, y0 + k * gs, z0], "#eee");
  }
  line3([0, 0, z0], [gs, 0, z0], "#c00", 2); line3([0, 0, z0], [0, gs, z0], "#0a0", 2);
  const e = project([gs * 1.15, 0, z0]), nn = project([0, gs * 1.15, z0]);
  g3.fillStyle = "#555"; g3.fillText("E", e[0], e[1]); g3.fillText("N", nn[0], nn[1]);
  g3.strokeStyle = "#1f77b4"; g3.lineWidth = 1.2; g3.beginPath();
  let pen = false;
  for (let i = 0; i < N; i++) {
    if (!fin(P[i][0]) || !fin(P[i][1]) || !fin(P[i][2])) { pen = false; continue; }
    const q = project(P[i]);
    if (pen) g3.lineTo(q[0], q[1]); else g3.moveTo(q[0], q[1]);
    pen = true;
  }
  g3.stroke();
  const i = R.index, p = P[i];
  if (fin(p[0]) && fin(p[1]) && fin(p[2])) {
    line3(p, [p[0], p[1], z0], "#999");
    if (D.yaw && fin(D.yaw[i])) {
      const L = span * 0.08;  // heading: yaw from north towards east
      line3(p, [p[0] + L * Math.sin(D.yaw[i]), p[1] + L * Math.cos(D.yaw[i]), p[2]], "#d62728", 2);
    }
    const q = project(p);
    g3.fillStyle = "#d62728"; g3.beginPath(); g3.arc(q[0], q[1], 6, 0, 2 * Math.PI); g3.fill();
    R.marker = q;
  }
}
let drag = null;
c3.addEventListener("mousedown", ev => { drag = [ev.clientX, ev.clientY, R.az, R.el]; });
window.addEventListener("mouseup", () => { drag = null; });
window.addEventListener("mousemove", ev => {
  if (!drag) return;
  R.az = drag[2] + (ev.clientX - drag[0]) * 0.01;
  R.el = Math.max(-1.5, Math.min(1.5, drag[3] + (ev.clientY - drag[1]) * 0.01));
  draw3d();
});
c3.addEventListener("wheel", ev => {
  ev.preventDefault(); R.zoom *= ev.deltaY < 0 ? 1.1 : 1 / 1.1; draw3d(); }, {passive: false});
// ---- time series ----
const T0 = D.t[0], T1 = Math.max(D.t[N - 1], T0 + 1e-3);
function panel(label, lines) {
  const cv = document.createElement("canvas");
  cv.width = 640; cv.height = 150; cv.title = label;
  document.getElementById("plots").appendChild(cv);
  const vr = valueRange(lines.map(l => l.y)), [ylo, yhi] = padRange(vr.lo, vr.hi);
  const pn = {label, lines, cv, ax: new Axes(cv, T0, T1, ylo, yhi), ylo, yhi, points: vr.n};
  cv.addEventListener("click", ev => {
    const r = cv.getBoundingClientRect();
    const ts = T0 + (ev.clientX - r.left - 50) / (cv.width - 60) * (T1 - T0);
    let k = 0; while (k < N - 1 && D.t[k] < ts) k++;
    setIndex(k);
  });
  R.panels.push(pn);
  return pn;
}
function drawPanel(pn) {
  const ax = pn.ax, g = ax.g, H = pn.cv.height;
  ax.clear();
  D.phases.forEach((ph, k) => {
    g.fillStyle = PHASE_COLOURS[k % PHASE_COLOURS.length];
    g.fillRect(ax.X(ph.t0), 4, Math.max(1, ax.X(ph.t1) - ax.X(ph.t0)), H - 22);
    if (pn === R.panels[0]) { g.fillStyle = "#777"; g.fillText(ph.name, ax.X(ph.t0) + 2, 14); }
  });
  ax.frame(pn.label, " s");
  for (const ev of D.events) {
    ax.vline(ev.t, ev.source === "scenario" ? "#d62728" : "#999", 1, [3, 3]);
  }
  for (const l of pn.lines) ax.line(l.t, l.y, l.colour, l.width, l.dash);
  ax.vline(D.t[R.index], "#d62728", 1.5);
}
if (D.alt) panel(D.alt_label + " / setpoint (dashed)", [{t: D.t, y: D.alt, colour: "#1f77b4"},
  {t: D.t, y: D.setpoint, colour: "#000", width: 0.8, dash: [6, 4]}]);
if (D.thrust) panel("thrust command [0..1]", [{t: D.t, y: D.thrust, colour: "#ff7f0e"}]);
if (D.reward) panel("reward", [{t: D.reward_t, y: D.reward, colour: "#2ca02c"}]);
const evList = document.createElement("div");
evList.id = "events";
evList.textContent = D.events.map(e => e.t.toFixed(2) + " s  " + e.source + ": " + e.text)
  .join("\n");
evList.style.cssText = "font-family:monospace;white-space:pre;max-height:140px;overflow:auto";
document.getElementById("plots").appendChild(evList);
function setIndex(i) {
  R.index = Math.max(0, Math.min(N - 1, i | 0));
  slider.value = R.index;
  const alt = D.alt && fin(D.alt[R.index]) ? D.alt[R.index].toFixed(3) + " m" : "n/a";
  document.getElementById("info").textContent = "t = " + D.t[R.index].toFixed(2) + " s  alt " + alt;
  draw3d(); R.panels.forEach(drawPanel);
}
R.setIndex = setIndex;
slider.addEventListener("input", () => setIndex(+slider.value));
let timer = null;
document.getElementById("play").addEventListener("click", ev => {
  if (timer) { clearInterval(timer); timer = null; ev.target.textContent = "play"; return; }
  ev.target.textContent = "pause";
  const stepN = Math.max(1, Math.round(N / 600));
  timer = setInterval(() => setIndex(R.index >= N - 1 ? 0 : R.index + stepN), 33);
});
setIndex(0);
R.ready = true;
</script></body></html>
"""
_PAGE = _PAGE.replace("@PLOT_JS@", PLOT_JS)  # the canvas kit shared with report.html
