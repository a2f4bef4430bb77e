"""Command-line values the tuning commands share: the saved primitive, halts, seed lists and
``--set FIELD=VALUE`` overrides of :class:`~controllers.policies.smp.SmpConfig`.

Bad values raise :class:`TuningInputError` naming the value and the expected form; the commands
turn it into one ``sitl <command>: error: ...`` line (exit 2).
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace
from pathlib import Path

from controllers.policies.smp import SmpConfig, SmpPolicy


class TuningInputError(ValueError):
    """A tuning command's argument that cannot be used (the message names it and what to give)."""


def load_primitive(path: Path) -> SmpPolicy:
    """The saved primitive as a frozen policy; :class:`TuningInputError` naming the file if it is
    missing or not a primitive."""
    if not path.is_file():
        raise TuningInputError(
            f"{path}: no such file; give a primitive saved by `fly smp --save FILE.npz` "
            "(`sitl run` of a fly smp scenario writes RUN_DIR/primitive.npz)"
        )
    try:
        return SmpPolicy(SmpConfig(load_path=str(path)))
    except (OSError, ValueError, KeyError) as exc:
        raise TuningInputError(f"{path}: not a saved primitive ({exc})") from None


def parse_halts(text: str | None, halt_at_s: float) -> tuple[tuple[float, float], ...]:
    """``--halts T:D,...``; none given: one 2 s halt at ``halt_at_s``."""
    if not text:
        return ((halt_at_s, 2.0),)
    try:
        halts = tuple(tuple(float(x) for x in h.split(":")) for h in text.split(","))
    except ValueError:
        halts = ()
    if not halts or any(len(h) != 2 or h[1] <= 0 for h in halts):
        raise TuningInputError(
            f"--halts {text!r}: expected T_S:DURATION_S[,T_S:DURATION_S...] with durations > 0"
        )
    return halts  # type: ignore[return-value]


def parse_seeds(text: str) -> list[int]:
    """``"A-B"`` (inclusive) or ``"A,B,..."``."""
    try:
        if "-" in text:
            a, b = text.split("-")
            seeds = list(range(int(a), int(b) + 1))
        else:
            seeds = [int(s) for s in text.split(",")]
    except ValueError:
        msg = f"seeds {text!r}: expected A-B (inclusive) or A,B,... (integers)"
        raise TuningInputError(msg) from None
    if not seeds:
        raise TuningInputError(f"seeds {text!r}: the range is empty (A-B needs A <= B)")
    return seeds


def apply_sets(cfg: SmpConfig, items: list[str]) -> SmpConfig:
    """``--set FIELD=VALUE`` overrides of an SmpConfig: ``a:b:c`` is a tuple of floats, a flag
    takes 0/1 or true/false, else the value takes the field's current type (float when it is
    ``None``)."""
    fields = [f.name for f in dataclasses.fields(SmpConfig)]
    for item in items:
        k, sep, v = item.partition("=")
        if not sep or k not in fields:
            raise TuningInputError(
                f"--set {item}: expected FIELD=VALUE with FIELD an SmpConfig field "
                f"({', '.join(fields)})"
            )
        cur = getattr(cfg, k)
        try:
            if isinstance(cur, bool):
                if v.lower() not in ("0", "1", "true", "false"):
                    raise TuningInputError(f"--set {item}: {k} is a flag, give 0/1 or true/false")
                val = v.lower() in ("1", "true")
            else:
                val = (
                    tuple(float(x) for x in v.split(":"))
                    if ":" in v
                    else (type(cur)(v) if cur is not None else float(v))
                )
            cfg = replace(cfg, **{k: val})
        except TuningInputError:
            raise
        except ValueError as exc:
            raise TuningInputError(f"--set {item}: {exc}") from None
    return cfg
