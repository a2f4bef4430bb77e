"""``plots/*.png`` of a run (matplotlib, Agg canvas, no global pyplot state)."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from harness.scenario.metrics import MissingData, RunData

XLABEL = "sim time [s]"


def _figure(nrows: int = 1, height: float = 4.0) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, height * nrows / 1.3 if nrows > 1 else height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def _col(data: RunData, name: str) -> np.ndarray | None:
    col = data.truth.get(name)
    return col if col is not None and col.dtype.kind == "f" else None


def _mark_events(
    ax: Any, events: Sequence[dict[str, Any]], truth_marks: Sequence[tuple[float, str]]
) -> None:
    for i, ev in enumerate(events):
        t0, t1 = ev["t_s"], ev.get("end_s", ev["t_s"])
        colour = f"C{(i % 6) + 3}"
        if t1 > t0:
            ax.axvspan(t0, t1, color=colour, alpha=0.15, label=ev.get("label") or ev["type"])
        else:
            ax.axvline(t0, color=colour, ls="--", lw=1, label=ev.get("label") or ev["type"])
    seen: set[str] = set()
    for t, text in truth_marks:
        label = text if text not in seen else None
        seen.add(text)
        ax.axvline(t, color="0.4", ls=":", lw=1, label=label)


def _finish(
    ax: Any,
    ylabel: str,
    events: Sequence[dict[str, Any]],
    truth_marks: Sequence[tuple[float, str]],
    xlabel: str | None = None,
) -> None:
    """Events marked, labels, grid and legend: what every axis of every plot gets."""
    _mark_events(ax, events, truth_marks)
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")


def truth_event_marks(data: RunData) -> list[tuple[float, str]]:
    """(time, label) of every non-empty entry of truth.csv's ``event`` column."""
    ev = data.truth.get("event")
    t = _col(data, "time_s")
    if ev is None or t is None or ev.dtype.kind != "U":
        return []
    return [(float(t[i]), str(ev[i])) for i in np.flatnonzero(np.char.str_len(ev) > 0)]


def write_plots(
    data: RunData, out_dir: Path, events: Sequence[dict[str, Any]] = (), title: str = ""
) -> list[Path]:
    """Write altitude, thrust, attitude and lateral plots; returns the files written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    t = _col(data, "time_s")
    if t is None or t.size == 0:
        return []
    marks = truth_event_marks(data)
    sp_alt, sp_n, sp_e = data.setpoints.at(t)
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        if title:
            fig.suptitle(title)
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=100)
        written.append(path)

    # altitude vs setpoint
    fig, (ax,) = _figure()
    ref = "height above ground" if data.alt_reference == "agl" else "up from start point"
    with contextlib.suppress(MissingData):
        ax.plot(t, data.alt_m(), label=f"altitude, {ref} (truth)")
    ax.step(t, sp_alt, where="post", color="k", ls="--", lw=1, label="setpoint")
    other = _col(data, "alt_m" if data.alt_reference == "agl" else "agl_m")
    if other is not None:
        name = "up from start point" if data.alt_reference == "agl" else "height above ground"
        ax.plot(t, other, lw=0.8, alpha=0.6, label=name)
    _finish(ax, "altitude [m]", events, marks, XLABEL)
    save(fig, "altitude")

    # thrust
    fig, (ax,) = _figure()
    thr = _col(data, "thrust_cmd_norm")
    if thr is not None:
        ax.plot(t, thr, label="thrust command", lw=1.2)
    for k in range(1, 5):
        m = _col(data, f"motor{k}_norm")
        if m is not None:
            ax.plot(t, m, lw=0.7, alpha=0.7, label=f"motor {k}")
    _finish(ax, "normalised [0..1]", events, marks, XLABEL)
    save(fig, "thrust")

    # attitude
    fig, axes = _figure(3)
    for ax, (name, cmd) in zip(
        axes,
        (("roll_rad", "roll_cmd_rad"), ("pitch_rad", "pitch_cmd_rad"), ("yaw_rad", "yaw_cmd_rad")),
        strict=True,
    ):
        v = _col(data, name)
        if v is not None:
            ax.plot(t, np.degrees(v), label=name.split("_")[0])
        c = _col(data, cmd)
        if c is not None:
            ax.plot(t, np.degrees(c), ls="--", lw=0.8, label="command")
        _finish(ax, f"{name.split('_')[0]} [deg]", events, marks)
    axes[-1].set_xlabel(XLABEL)
    save(fig, "attitude")

    # lateral position
    fig, axes = _figure(2)
    for ax, (name, sp) in zip(axes, (("north_m", sp_n), ("east_m", sp_e)), strict=True):
        v = _col(data, name)
        if v is not None:
            ax.plot(t, v, label=name.split("_")[0])
        ax.step(t, sp, where="post", color="k", ls="--", lw=1, label="setpoint")
        _finish(ax, f"{name.split('_')[0]} [m]", events, marks)
    axes[-1].set_xlabel(XLABEL)
    save(fig, "lateral")
    return written
