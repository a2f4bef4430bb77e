"""``report.html``: a sweep on one self-contained page (no network, no library).

From the content of ``sweep.json`` (:func:`harness.study.cli.build_sweep_doc`): the success rate
and failure modes, a table with one row per seed (verdict, the failure mode the sweep classified
and why, take-off time, test RMSE, wall time, a link to the run's ``replay.html``) and the
paper's distributions (Figs. 2-5 style): histograms of the take-off time and of the test RMSE
(passed and failed runs stacked), and both per seed. Plots are drawn by the canvas kit
``replay.html`` uses (:mod:`harness.runner.canvas_plot`); the table is plain HTML.
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from harness.runner.canvas_plot import PLOT_JS, script_json

#: histogram bins (at most; fewer for few runs)
MAX_BINS = 20


def _finite(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def histogram(passed: Sequence[float | None], failed: Sequence[float | None]) -> dict[str, Any]:
    """Shared bin edges of both groups' finite values and each group's counts."""
    vals = [v for v in (*passed, *failed) if v is not None]
    if not vals:
        return {"edges": [0.0, 1.0], "passed": [0], "failed": [0]}
    bins = max(1, min(MAX_BINS, math.ceil(math.sqrt(len(vals))) + 1))
    lo, hi = min(vals), max(vals)
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    edges = np.linspace(lo, hi, bins + 1)

    def counts(xs: Sequence[float | None]) -> list[int]:
        return np.histogram([x for x in xs if x is not None], edges)[0].astype(int).tolist()

    return {"edges": [round(float(e), 6) for e in edges], "passed": counts(passed),
            "failed": counts(failed)}  # fmt: skip


def replay_link(run: Mapping[str, Any], out: Path) -> str | None:
    """The run's replay.html relative to the report (``None`` if the run wrote none)."""
    d = Path(run.get("out_dir") or out / f"seed-{int(run['seed']):04d}")
    if not d.is_absolute():
        d = out / d
    page = d / "replay.html"
    if not page.is_file():
        return None
    return Path(os.path.relpath(page, out)).as_posix()


def report_data(doc: Mapping[str, Any], out: Path) -> dict[str, Any]:
    """What the page shows (also what its tests compare against)."""
    runs = sorted(doc.get("runs", []), key=lambda r: r["seed"])
    rows = []
    for r in runs:
        rows.append({
            "seed": int(r["seed"]), "passed": bool(r.get("passed")),
            "mode": r.get("failure_mode") or "", "detail": r.get("detail") or "",
            "takeoff": _finite(r.get("takeoff_time_s")), "rmse": _finite(r.get("test_rmse_m")),
            "wall": _finite(r.get("wall_time_s")), "replay": replay_link(r, out),
        })  # fmt: skip
    ok = [r for r in rows if r["passed"]]
    bad = [r for r in rows if not r["passed"]]
    return {
        "rows": rows,
        "takeoff_hist": histogram([r["takeoff"] for r in ok], [r["takeoff"] for r in bad]),
        "rmse_hist": histogram([r["rmse"] for r in ok], [r["rmse"] for r in bad]),
    }


def _fmt(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}g}"


def _quart(d: Mapping[str, Any] | None, unit: str) -> str:
    if not d or not d.get("n"):
        return "n/a"
    return (f"median {d['median']:.3g} {unit} (IQR {d['q1']:.3g}..{d['q3']:.3g}, "
            f"{d['n']} runs)")  # fmt: skip


def _table(rows: Sequence[Mapping[str, Any]]) -> str:
    e = html.escape
    out = ["<table id='runs'><thead><tr><th>seed</th><th>verdict</th><th>failure mode</th>"
           "<th>take-off [s]</th><th>test RMSE [m]</th><th>wall [s]</th><th>replay</th>"
           "<th>why</th></tr></thead><tbody>"]  # fmt: skip
    for r in rows:
        verdict = "pass" if r["passed"] else "fail"
        link = f"<a class='replay' href='{e(r['replay'])}'>replay</a>" if r["replay"] else "-"
        out.append(
            f"<tr class='{verdict}' data-seed='{r['seed']}'><td>{r['seed']}</td>"
            f"<td class='verdict'>{verdict.upper()}</td><td class='mode'>{e(r['mode'])}</td>"
            f"<td>{_fmt(r['takeoff'])}</td><td>{_fmt(r['rmse'])}</td><td>{_fmt(r['wall'])}</td>"
            f"<td>{link}</td><td class='why'>{e(r['detail'])}</td></tr>"
        )
    out.append("</tbody></table>")
    return "\n".join(out)


def render_report(doc: Mapping[str, Any], out: Path) -> str:
    data = report_data(doc, out)
    agg = doc.get("aggregate", {})
    name = str(doc.get("scenario", {}).get("name", "sweep"))
    rate = agg.get("success_rate")
    modes = ", ".join(f"{k} {v}" for k, v in (agg.get("failure_modes") or {}).items() if v)
    summary = (
        f"<p id='summary'>passed <b>{agg.get('passed', 0)}/{agg.get('runs', 0)}</b>"
        + (f" ({100 * rate:.0f} %)" if rate is not None else "")
        + f"; failures: {html.escape(modes or 'none')}<br>"
        f"take-off: {_quart(agg.get('takeoff_time_s'), 's')}<br>"
        f"test RMSE: {_quart(agg.get('test_rmse_m'), 'm')}; passed runs: "
        f"{_quart(agg.get('test_rmse_m_passed'), 'm')}</p>"
    )
    return (
        _PAGE.replace("@TITLE@", html.escape(name))
        .replace("@SUMMARY@", summary)
        .replace("@TABLE@", _table(data["rows"]))
        .replace("@DATA@", script_json(data))
        .replace("@PLOT_JS@", PLOT_JS)
    )


def write_report(doc: Mapping[str, Any], out: Path) -> Path:
    """Write ``out/report.html`` for the sweep ``doc`` (sweep.json's content) run into ``out``."""
    out = Path(out)
    path = out / "report.html"
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(render_report(doc, out), encoding="utf-8")
    tmp.replace(path)
    return path


_PAGE = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>@TITLE@ - sweep report</title>
<style>
body{font:13px system-ui,sans-serif;margin:8px;background:#fafafa;color:#222}
canvas{background:#fff;border:1px solid #ccc;margin:0 4px 4px 0}
table{border-collapse:collapse;margin-top:8px}td,th{border:1px solid #ddd;padding:2px 6px}
tr.pass .verdict{color:#2a7d2a;font-weight:bold}tr.fail .verdict{color:#c0392b;font-weight:bold}
td.why{color:#666;max-width:40em}
</style></head><body>
<h3>@TITLE@: sweep report</h3>
@SUMMARY@
<div id="plots"></div>
<p style="color:#666">green: passed runs, red: failed (stacked in histograms); dashed: median</p>
@TABLE@
<script id="data" type="application/json">@DATA@</script>
<script>
"use strict";
@PLOT_JS@
const D = JSON.parse(document.getElementById("data").textContent);
const OK = "#2ca02c", BAD = "#d62728";
const REP = {rows: D.rows.length, plots: {}};
window.report = REP;
function canvas(label) {
  const cv = document.createElement("canvas");
  cv.width = 440; cv.height = 200; cv.title = label;
  document.getElementById("plots").appendChild(cv);
  return cv;
}
function hist(key, h, label) {
  const top = Math.max(1, ...h.passed.map((c, k) => c + h.failed[k]));
  const ax = new Axes(canvas(label), h.edges[0], h.edges[h.edges.length - 1], 0, top * 1.08);
  ax.clear(); ax.frame(label + ": runs", "");
  ax.bars(h.edges, h.passed, OK);
  ax.bars(h.edges, h.failed, BAD, h.passed);
  REP.plots[key] = h.passed.concat(h.failed).reduce((a, b) => a + b, 0);
}
function perSeed(key, field, label) {
  const xs = D.rows.map(r => r.seed), ys = D.rows.map(r => r[field]);
  const vr = valueRange([ys]), [ylo, yhi] = padRange(vr.lo, vr.hi);
  const x0 = xs.length ? xs[0] - 0.5 : 0, x1 = xs.length ? xs[xs.length - 1] + 0.5 : 1;
  const ax = new Axes(canvas(label + " per seed"), x0, x1, ylo, yhi);
  ax.clear(); ax.frame(label + " per seed", "");
  const v = ys.filter(fin).sort((a, b) => a - b);
  if (v.length) {
    const m = v[Math.floor(v.length / 2)] / 2 + v[Math.ceil(v.length / 2) - 1] / 2;
    ax.line([x0, x1], [m, m], "#888", 1, [5, 4]);
  }
  REP.plots[key] = ax.points(xs, ys, D.rows.map(r => r.passed ? OK : BAD), 4);
  if (!vr.n) { ax.g.fillStyle = "#999"; ax.g.fillText("no run has a value", 180, 100); }
}
hist("takeoff_hist", D.takeoff_hist, "take-off time [s]");
hist("rmse_hist", D.rmse_hist, "test RMSE [m]");
perSeed("takeoff_seed", "takeoff", "take-off time [s]");
perSeed("rmse_seed", "rmse", "test RMSE [m]");
REP.ready = true;
</script></body></html>
"""
