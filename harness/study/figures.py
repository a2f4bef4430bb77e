"""Paper-style figures of a sweep (Berthold & Hafner, Figs. 2-5), matplotlib Agg.

- ``fig2_learning.png``: one learning run: altitude vs setpoint, thrust command, |W_out|.
- ``fig3_test.png``: the test interval of that run, the perturbations (events) marked in red.
- ``fig4_pca.png``: first two principal components of the reservoir states during its test
  (from ``controller.states.npz`` written by ``fly smp``), coloured by time, halts marked.
- ``fig5_runs.png``: test altitude profiles of a sample of runs overlaid (top) and the test RMSE
  of every run (bottom; the overlaid ones in red, failed ones marked).

Inputs are the run directories of ``sitl run`` (truth.csv, controller.csv, summary.json).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from harness.study.runner import read_truth


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _summary(run: Path) -> dict | None:
    try:
        return json.loads((run / "summary.json").read_text())
    except (OSError, ValueError):
        return None


def _events(run: Path) -> list[dict]:
    return (_summary(run) or {}).get("events", [])


def _perturbations(events: list[dict]) -> list[tuple[float, float]]:
    out = []
    for e in events:
        if e.get("type") in ("controller_pause", "controller_stop"):
            t0 = float(e["t_s"])
            t1 = float(e.get("end_s", t0))  # summary.json's events carry their end time
            out.append((t0, t1))
    return out


def _test_start(run: Path) -> float | None:
    for c in (_summary(run) or {}).get("criteria", []):
        if c.get("metric") == "rmse_alt_m" and c.get("window_s"):
            return float(c["window_s"][0])
    return None


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig2_learning(run: Path, out: Path, setpoint_m: float) -> Path | None:
    truth = read_truth(run / "truth.csv")
    ctl = read_truth(run / "controller.csv", ("t_s", "cmd_thrust_norm", "w_out_norm"))
    if truth is None or ctl is None:
        return None
    plt = _plt()
    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    ax[0].plot(truth["time_s"], truth["agl_m"], lw=0.6, label="height above ground")
    ax[0].axhline(setpoint_m, color="k", ls="--", lw=0.8, label="setpoint")
    ax[0].set_ylabel("altitude [m]")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].plot(ctl["t_s"], ctl["cmd_thrust_norm"], lw=0.3)
    ax[1].set_ylabel("thrust command")
    if "w_out_norm" in ctl:
        ax[2].plot(ctl["t_s"], ctl["w_out_norm"], lw=0.8)
    ax[2].set_ylabel("|W_out|")
    ax[2].set_xlabel("time [s]")
    t0 = _test_start(run)
    for a in ax:
        if t0 is not None:
            a.axvline(t0, color="g", lw=0.8)
    fig.suptitle(f"Fig. 2: a learning run ({run.name}); green: learning clamped, test starts")
    return _save(plt, fig, out / "fig2_learning.png")


def fig3_test(run: Path, out: Path, setpoint_m: float) -> Path | None:
    truth = read_truth(run / "truth.csv")
    t0 = _test_start(run)
    if truth is None or t0 is None:
        return None
    plt = _plt()
    m = truth["time_s"] >= t0
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(truth["time_s"][m], truth["agl_m"][m], lw=0.8)
    ax.axhline(setpoint_m, color="k", ls="--", lw=0.8)
    for a, b in _perturbations(_events(run)):
        ax.axvspan(a, b, color="r", alpha=0.25)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("altitude [m]")
    ax.set_title(f"Fig. 3: test of {run.name}; red: controller halted (last command held)")
    return _save(plt, fig, out / "fig3_test.png")


def fig4_pca(run: Path, out: Path) -> Path | None:
    npz = run / "controller.states.npz"
    if not npz.exists():
        return None
    d = np.load(npz)
    m = d["phase"] == 2.0
    if m.sum() < 3:
        return None
    r = d["r"][m].astype(float)
    t = d["t_s"][m]
    r = r - r.mean(axis=0)
    _, _, vt = np.linalg.svd(r, full_matrices=False)
    pcs = r @ vt[:2].T
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 5))
    sc = ax.scatter(pcs[:, 0], pcs[:, 1], c=t, s=2, cmap="viridis")
    for a, b in _perturbations(_events(run)):
        k = (t >= a) & (t < b + 3.0)
        ax.plot(pcs[k, 0], pcs[k, 1], color="r", lw=0.8)
    fig.colorbar(sc, ax=ax, label="time [s]")
    ax.set_xlabel("PC 1")
    ax.set_ylabel("PC 2")
    ax.set_title("Fig. 4: reservoir states in the test\n(red: halts and 3 s after)", fontsize=10)
    return _save(plt, fig, out / "fig4_pca.png")


def fig5_runs(
    results: list[dict], out: Path, setpoint_m: float, n_overlay: int = 10
) -> Path | None:
    rs = sorted(results, key=lambda r: r["seed"])
    if not rs:
        return None
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(9, 7))
    overlay = [r for r in rs if r.get("out_dir")][:n_overlay]
    shown = set()
    for r in overlay:
        run = Path(r["out_dir"])
        truth = read_truth(run / "truth.csv")
        w = r.get("test_window_s")
        if truth is None or not w:
            continue
        m = (truth["time_s"] >= w[0]) & (truth["time_s"] <= w[1])
        ax[0].plot(truth["time_s"][m] - w[0], truth["agl_m"][m], lw=0.6)
        shown.add(r["seed"])
    ax[0].axhline(setpoint_m, color="k", ls="--", lw=0.8)
    ax[0].set_xlabel("time in test [s]")
    ax[0].set_ylabel("altitude [m]")
    ax[0].set_title(f"Fig. 5: test altitude of {len(shown)} runs (top), test RMSE of all (bottom)")
    x = np.arange(len(rs))
    y = np.array([r["test_rmse_m"] if r.get("test_rmse_m") is not None else np.nan for r in rs])
    colors = ["r" if r["seed"] in shown else "0.4" for r in rs]
    ax[1].bar(x, np.nan_to_num(y, nan=0.0), color=colors)
    pos = y[np.isfinite(y) & (y > 0)]
    mark_y = float(pos.min()) if pos.size else 0.0
    for i, r in enumerate(rs):
        if not r["passed"]:
            ax[1].text(i, mark_y, "x", ha="center", va="bottom", color="k", fontsize=9)
    ax[1].set_yscale("log" if np.nanmax(y, initial=0) > 10 * np.nanmin(y, initial=1) else "linear")
    ax[1].set_xlabel("run (x: failed)")
    ax[1].set_ylabel("test RMSE [m]")
    return _save(plt, fig, out / "fig5_runs.png")


def write_figures(results: list[dict], out: Path, setpoint_m: float) -> list[Path]:
    """All four figures; Figs. 2-4 from the first passed run (else the first run)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rs = sorted(results, key=lambda r: r["seed"])
    best = next((r for r in rs if r["passed"] and r.get("out_dir")), rs[0] if rs else None)
    paths: list[Path | None] = []
    if best is not None and best.get("out_dir"):
        run = Path(best["out_dir"])
        paths += [fig2_learning(run, out, setpoint_m), fig3_test(run, out, setpoint_m)]
        paths.append(fig4_pca(run, out))
    paths.append(fig5_runs(rs, out, setpoint_m))
    return [p for p in paths if p is not None]
