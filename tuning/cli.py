"""The tuning commands of ``sitl``: ``refine``, ``screen`` and ``demo-fit`` (:mod:`tuning`).

Only argument parsing lives here, so ``sitl vehicle`` and ``sitl run`` do not pay for importing
JSBSim, the learners and the policies: each command imports its module when it runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from link_protocol.cli_usage import int_at_least, positive_float

SEEDS = "A-B|A,B,..."
_ONE, _TWO = int_at_least(1), int_at_least(2)


def _refine(args: argparse.Namespace) -> int:
    from .refine import refine_command

    return refine_command(args)


def _screen(args: argparse.Namespace) -> int:
    from .screen import screen_command

    return screen_command(args)


def _demo_fit(args: argparse.Namespace) -> int:
    from .demo_fit import demo_fit_command

    return demo_fit_command(args)


def _add(p: argparse.ArgumentParser, options) -> None:
    """Plain options from a table: (flag, type, default, metavar, help)."""
    for flag, kind, default, metavar, text in options:
        p.add_argument(flag, type=kind, default=default, metavar=metavar, help=text)


def _add_sets(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="SmpConfig field override (repeatable; a:b:c for a tuple)",
    )


_REFINE_OPTIONS = (
    ("--updates", int_at_least(0), 8, "U", "policy updates"),
    ("--population", _TWO, 8, "K", "candidates per update"),
    ("--sigma0", positive_float, 0.3, "S", "x RMS of the initial weights (subspace: its units)"),
    ("--episode-s", positive_float, 30.0, "S", "episode length [s]"),
    ("--halt-at", float, 20.0, "T_S", "the default episode's one 2 s halt [s]"),
    ("--halts", str, None, "T:D,...", "episode halts (t_s:duration_s, comma separated); "
     "default: one 2 s halt at --halt-at"),
    ("--cost-from", float, 12.0, "T_S", "cost = altitude RMSE from here to the end [s]"),
    ("--handover", float, 0.0, "T_S", "episodes start in a PID hover and the primitive takes "
     "over at T_S (0: from the ground); the held-out test is then flown both ways"),
    ("--seeds-per-candidate", _ONE, 1, "M", "cost = mean over M episode seeds (the same M "
     "for every candidate of an update)"),
    ("--subspace", str, None, "NAMES", "search only these directions of the readout (comma "
     "separated: bias, alt, vel made from the states of one training episode flown with the EH "
     "weights; in_alt, in_vel through the direct readout of the inputs, which starts at 0; "
     "coordinate units: thrust 0.0003 at the mean state, 0.02 per m of altitude error, 0.01 per "
     "m/s), with --sigma0 in those units; default: all weights of W_out"),
    ("--workers", _ONE, 1, "W", "episodes flown in parallel"),
    ("--eval-seeds", str, "100-103", SEEDS, "held-out seeds of the before/after test"),
    ("--seed", int, 0, "N", "seed of the search's own sampling"),
    ("--out", Path, None, "REFINED.npz", "save the refined primitive here"),
)  # fmt: skip

_SCREEN_OPTIONS = (
    ("--seeds", str, "0-3", SEEDS, "one run per seed"),
    ("--units", _ONE, 100, "N", "reservoir size"),
    ("--duration", positive_float, 680.0, "S", "run length [s]"),
    ("--learn-s", positive_float, 547.0, "S", "learning phase [s]; the test follows"),
    ("--rmse-max", positive_float, 0.3, "M", "a run passes below this test RMSE [m]"),
    ("--workers", _ONE, 2, "W", "runs in parallel"),
)

_DEMO_FIT_OPTIONS = (
    ("--primitive", Path, None, "P.npz", "reservoir of this saved primitive (its W_out is "
     "replaced); default: a fresh one from --units, --seed and --set"),
    ("--units", _ONE, 100, "N", "reservoir size of a fresh one"),
    ("--seed", int, 0, "N", "seed of a fresh reservoir"),
    ("--demo-s", positive_float, 400.0, "S", "length of each demonstration flight [s]"),
    ("--demo-seeds", str, "900,901", SEEDS, "one demonstration flight per seed"),
    ("--ridge", positive_float, 1e-2, "R", "ridge regression's regulariser"),
    ("--eval-seeds", str, "100-103", SEEDS, "held-out seeds of the hover test"),
    ("--out", Path, None, "FITTED.npz", "save the fitted primitive here"),
)  # fmt: skip


_REFINE_HELP = "refine a learned fly smp primitive by episodic policy search (in process)"
_REFINE_DOC = (
    "Refine an EH-learned hover primitive (fly smp --save, or RUN_DIR/primitive.npz of a sitl "
    "run) by episodic policy search (PI^BB or diagonal CMA-ES) warm-started from its weights, "
    "flying the JSBSim vehicle in one process without MAVLink. An episode takes off (or takes "
    "over from a PID hover, --handover), holds 2 m and is halted; cost = altitude RMSE from "
    "--cost-from (+10 on a crash). The report (JSON on stdout) compares the paper-style test "
    "(three 3 s halts) on held-out seeds before and after; --out saves the refined primitive "
    "for fly smp --load."
)
_SCREEN_HELP = "the fly smp hover bootstrap over many seeds in process (tuning priors)"
_SCREEN_DOC = (
    "Fly fly smp's hover bootstrap (delay bump, learning, test with the halts of "
    "scenarios/hover_bootstrap.toml) against the JSBSim vehicle in one process without MAVLink, "
    "one run per seed, and judge each (take-off, test RMSE, crash): a tuning aid, not the judged "
    "path (sitl sweep is). One JSON line per seed on stdout, a summary on stderr."
)
_DEMO_FIT_HELP = "fit a fly smp readout to the PID baseline's demonstration (in process)"
_DEMO_FIT_DOC = (
    "The PID baseline flies (with 3 s halts every 25 s), a fly smp reservoir runs beside it, and "
    "its readout is the ridge regression of the PID's thrust on the reservoir states; the fitted "
    "primitive then flies the hover test on held-out seeds. JSON report on stdout; --out saves "
    "the primitive for fly smp --load."
)


def _command(subparsers, name: str, text: str, doc: str, options, func) -> argparse.ArgumentParser:
    p = subparsers.add_parser(name, help=text, description=doc)
    _add(p, options)
    p.set_defaults(func=func)
    return p


def add_refine_parser(subparsers) -> argparse.ArgumentParser:
    p = _command(subparsers, "refine", _REFINE_HELP, _REFINE_DOC, _REFINE_OPTIONS, _refine)
    p.add_argument("primitive", type=Path, metavar="PRIMITIVE.npz")
    p.add_argument("--method", choices=("pibb", "cma"), default="pibb")
    p.add_argument(
        "--train-seeds",
        choices=("fresh", "fixed"),
        default="fresh",
        help="episode seeds: new ones each update (fresh) or the same M for every update "
        "(fixed: one deterministic objective, so the mean's cost is comparable across updates "
        "and the best mean is kept)",
    )
    return p


def add_screen_parser(subparsers) -> argparse.ArgumentParser:
    p = _command(subparsers, "screen", _SCREEN_HELP, _SCREEN_DOC, _SCREEN_OPTIONS, _screen)
    p.add_argument("--noise-free", action="store_true", help="sensors without noise")
    _add_sets(p)
    return p


def add_demo_fit_parser(subparsers) -> argparse.ArgumentParser:
    p = _command(
        subparsers, "demo-fit", _DEMO_FIT_HELP, _DEMO_FIT_DOC, _DEMO_FIT_OPTIONS, _demo_fit
    )
    _add_sets(p)
    return p


def add_tuning_parsers(subparsers) -> None:
    """Add ``refine``, ``screen`` and ``demo-fit`` to the ``sitl`` sub-commands."""
    add_refine_parser(subparsers)
    add_screen_parser(subparsers)
    add_demo_fit_parser(subparsers)
