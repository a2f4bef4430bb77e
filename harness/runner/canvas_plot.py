"""The small canvas plotting kit shared by our self-contained HTML pages.

``replay.html`` (a run's replay), ``report.html`` (a sweep's report) and the live page of
``sitl run --live`` draw their plots with these ~60 lines of JavaScript: no library, no network.
:data:`PLOT_JS` is pasted into each page's ``<script>``; :func:`script_json` embeds the page's
data as a JSON script element.

``new Axes(canvas, xlo, xhi, ylo, yhi)`` maps data to pixels (50 px left for the y labels, 18 px
below for the x labels); ``frame``, ``line``, ``points``, ``bars``, ``vline`` draw on it;
``valueRange(arrays)`` gives the finite range of some arrays, ``padRange`` pads it by 8 %.
"""

from __future__ import annotations

import json
from typing import Any


def script_json(obj: Any) -> str:
    """``obj`` as JSON safe inside ``<script type="application/json">`` (no NaN, no ``</``)."""
    return json.dumps(obj, allow_nan=False, separators=(",", ":")).replace("</", "<\\/")


PLOT_JS = r"""
function fin(v) { return v !== null && v !== undefined && Number.isFinite(v); }
function valueRange(arrays) {
  let lo = Infinity, hi = -Infinity, n = 0;
  for (const a of arrays) for (const v of a) if (fin(v)) {
    lo = Math.min(lo, v); hi = Math.max(hi, v); n++; }
  return {lo, hi, n};
}
function padRange(lo, hi) {
  if (!Number.isFinite(lo) || !Number.isFinite(hi)) { lo = 0; hi = 1; }
  if (hi - lo < 1e-9) { lo -= 0.5; hi += 0.5; }
  const pad = (hi - lo) * 0.08;
  return [lo - pad, hi + pad];
}
class Axes {
  constructor(cv, xlo, xhi, ylo, yhi) {
    this.cv = cv; this.g = cv.getContext("2d");
    this.xlo = xlo; this.xhi = Math.max(xhi, xlo + 1e-9); this.ylo = ylo; this.yhi = yhi;
  }
  X(x) { return 50 + (x - this.xlo) / (this.xhi - this.xlo) * (this.cv.width - 60); }
  Y(v) {
    const H = this.cv.height;
    return H - 18 - (v - this.ylo) / (this.yhi - this.ylo) * (H - 26);
  }
  clear() { this.g.clearRect(0, 0, this.cv.width, this.cv.height); }
  frame(label, xunit) {
    const g = this.g, W = this.cv.width, H = this.cv.height;
    g.strokeStyle = "#ddd"; g.lineWidth = 1; g.strokeRect(50, 4, W - 60, H - 22);
    g.fillStyle = "#333";
    g.fillText(this.ylo.toPrecision(3), 2, H - 18); g.fillText(this.yhi.toPrecision(3), 2, 12);
    g.fillText(label, 100, H - 4);
    const f = v => (Math.abs(this.xhi - this.xlo) >= 10 ? v.toFixed(0) : v.toPrecision(3));
    g.fillText(f(this.xlo) + xunit, 50, H - 4); g.fillText(f(this.xhi) + xunit, W - 40, H - 4);
  }
  vline(x, colour, width, dash) {
    const g = this.g, px = this.X(x);
    g.strokeStyle = colour; g.lineWidth = width || 1; g.setLineDash(dash || []);
    g.beginPath(); g.moveTo(px, 4); g.lineTo(px, this.cv.height - 18); g.stroke();
    g.setLineDash([]);
  }
  line(xs, ys, colour, width, dash) {  // a polyline with gaps where a value is not finite
    const g = this.g;
    g.strokeStyle = colour; g.lineWidth = width || 1.2; g.setLineDash(dash || []);
    g.beginPath();
    let pen = false, n = 0;
    for (let i = 0; i < ys.length; i++) {
      if (!fin(ys[i]) || !fin(xs[i])) { pen = false; continue; }
      const x = this.X(xs[i]), y = this.Y(ys[i]);
      if (pen) g.lineTo(x, y); else g.moveTo(x, y);
      pen = true; n++;
    }
    g.stroke(); g.setLineDash([]);
    return n;
  }
  points(xs, ys, colours, r) {  // colours: one colour or one per point; returns points drawn
    const g = this.g;
    let n = 0;
    for (let i = 0; i < ys.length; i++) {
      if (!fin(ys[i]) || !fin(xs[i])) continue;
      g.fillStyle = Array.isArray(colours) ? colours[i] : colours;
      g.beginPath(); g.arc(this.X(xs[i]), this.Y(ys[i]), r || 4, 0, 2 * Math.PI); g.fill();
      n++;
    }
    return n;
  }
  bars(edges, counts, colour, base) {  // a histogram: counts[k] over [edges[k], edges[k+1]]
    const g = this.g;
    g.fillStyle = colour;
    for (let k = 0; k < counts.length; k++) {
      const b = base ? base[k] : 0;
      if (!counts[k]) continue;
      const x0 = this.X(edges[k]), x1 = this.X(edges[k + 1]);
      const y0 = this.Y(b), y1 = this.Y(b + counts[k]);
      g.fillRect(x0 + 1, y1, Math.max(1, x1 - x0 - 2), y0 - y1);
    }
  }
}
"""
