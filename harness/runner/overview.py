"""``overview.png``: the one picture of a run a person opens first.

Altitude against its setpoint, the thrust command and the learner's reward on one time axis, the
learning phases shaded, the scenario's events (the controller halts among them) marked, and the
verdict of every criterion in the title, so a glance says what happened and what was judged.
The detailed plots stay in ``plots/``; this page is their summary.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from harness.runner.plots import XLABEL, _col, _figure, _mark_events, truth_event_marks
from harness.runner.replay import phase_spans
from harness.scenario.metrics import MissingData, RunData

#: phase name -> shade (the replay page's colours, in the same order)
PHASE_COLOURS = ("#fde2c4", "#d6eadf", "#dbe4f6", "#f1d6ef", "#eeeeee")


def criteria_title(
    name: str, verdict: str, criteria: Sequence[Mapping[str, Any]], width: int = 150
) -> str:
    """``NAME: VERDICT`` and one ``PASS``/``FAIL`` entry per criterion, wrapped to the figure."""
    head = f"{name}: {verdict}" if name else verdict
    lines: list[str] = []
    for c in criteria:
        item = f"{c['verdict'].upper()} {c['expr']}"
        if lines and len(lines[-1]) + len(item) + 5 <= width:
            lines[-1] += "  |  " + item
        else:
            lines.append(item)
    return "\n".join([head, *lines])


def _shade_phases(ax: Any, spans: Sequence[tuple[float, float, str]], labelled: set[str]) -> None:
    order: list[str] = []
    for t0, t1, name in spans:
        if name not in order:
            order.append(name)
        colour = PHASE_COLOURS[order.index(name) % len(PHASE_COLOURS)]
        label = name if name not in labelled else None
        labelled.add(name)
        ax.axvspan(t0, t1, color=colour, lw=0, label=label, zorder=0)


def write_overview(
    data: RunData,
    path: Path,
    events: Sequence[Mapping[str, Any]] = (),
    title: str = "",
) -> Path | None:
    """Write ``overview.png`` at ``path``; ``None`` when truth.csv has no rows."""
    t = _col(data, "time_s")
    if t is None or t.size == 0:
        return None
    marks = truth_event_marks(data)
    spans = phase_spans(data.controller)
    ctl = data.controller or {}
    ct, reward = ctl.get("t_s"), ctl.get("reward")
    has_reward = (
        ct is not None and reward is not None and ct.dtype.kind == "f" and reward.dtype.kind == "f"
    )
    fig, axes = _figure(3 if has_reward else 2, height=3.2)
    labelled: set[str] = set()

    ax = axes[0]
    _shade_phases(ax, spans, labelled)
    with contextlib.suppress(MissingData):
        ax.plot(t, data.alt_m(), lw=1.2, label="altitude (truth)")
    ax.step(t, data.setpoints.at(t)[0], where="post", color="k", ls="--", lw=1, label="setpoint")
    ax.set_ylabel("altitude [m]")

    ax = axes[1]
    _shade_phases(ax, spans, labelled)
    thrust = _col(data, "thrust_cmd_norm")
    if thrust is not None:
        ax.plot(t, thrust, lw=0.8, color="C1", label="thrust command")
    ax.set_ylabel("thrust [0..1]")

    if has_reward:
        ax = axes[2]
        _shade_phases(ax, spans, labelled)
        ax.plot(ct, reward, lw=0.6, color="C2", label="reward")
        finite = reward[np.isfinite(reward)]
        if finite.size:  # a few exploration spikes would flatten the rest
            lo, hi = np.percentile(finite, [0.5, 99.5])
            pad = 0.1 * (hi - lo) or 1.0
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel("reward")

    # the vehicle's own marks of the scenario's events ("halt 3 s:start") repeat the spans
    names = tuple(str(e.get("label") or e.get("type", "")) for e in events)
    marks = [(ts, text) for ts, text in marks if not names or not text.startswith(names)]
    for ax in axes:
        _mark_events(ax, list(events), marks)
        ax.grid(True, alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles, strict=True))  # one entry per label
        if unique:
            ax.legend(unique.values(), unique.keys(), loc="upper right", fontsize="x-small", ncol=3)
    axes[-1].set_xlabel(XLABEL)
    if title:
        fig.suptitle(title, fontsize="small")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    tmp.replace(path)
    return path
