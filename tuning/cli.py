"""The tuning commands of ``sitl``: ``refine``, ``screen`` and ``demo-fit`` (:mod:`tuning`).

Only argument parsing lives here, so ``sitl vehicle`` and ``sitl run`` do not pay for importing
JSBSim, the learners and the policies: each command imports its module when it runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _int_at_least(low: int):
    def conv(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return conv


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _refine(args: argparse.Namespace) -> int:
    from .refine import refine_command

    return refine_command(args)


def _screen(args: argparse.Namespace) -> int:
    from .screen import screen_command

    return screen_command(args)


def _demo_fit(args: argparse.Namespace) -> int:
    from .demo_fit import demo_fit_command

    return demo_fit_command(args)


def add_refine_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "refine",
        help="refine a learned fly smp primitive by episodic policy search (in process)",
        description="Refine an EH-learned hover primitive (fly smp --save, or RUN_DIR/"
        "primitive.npz of a sitl run) by episodic policy search (PI^BB or diagonal CMA-ES) "
        "warm-started from its weights, flying the JSBSim vehicle in one process without "
        "MAVLink. An episode takes off (or takes over from a PID hover, --handover), holds "
        "2 m and is halted; cost = altitude RMSE from --cost-from (+10 on a crash). The report "
        "(JSON on stdout) compares the paper-style test (three 3 s halts) on held-out seeds "
        "before and after; --out saves the refined primitive for fly smp --load.",
    )
    p.add_argument("primitive", type=Path, metavar="PRIMITIVE.npz")
    p.add_argument("--method", choices=("pibb", "cma"), default="pibb")
    p.add_argument("--updates", type=_int_at_least(0), default=8)
    p.add_argument("--population", type=_int_at_least(2), default=8)
    p.add_argument(
        "--sigma0", type=_positive_float, default=0.3, help="x RMS of the initial weights"
    )
    p.add_argument("--episode-s", type=_positive_float, default=30.0, metavar="S")
    p.add_argument("--halt-at", type=float, default=20.0, metavar="T_S")
    p.add_argument(
        "--halts",
        default=None,
        metavar="T:D,...",
        help="episode halts (t_s:duration_s, comma separated); default: one 2 s halt at --halt-at",
    )
    p.add_argument("--cost-from", type=float, default=12.0, metavar="T_S")
    p.add_argument(
        "--handover",
        type=float,
        default=0.0,
        metavar="T_S",
        help="episodes start in a PID hover and the primitive takes over at T_S (0: from the "
        "ground); the held-out test is then flown both from the ground and handed over",
    )
    p.add_argument(
        "--seeds-per-candidate",
        type=_int_at_least(1),
        default=1,
        metavar="M",
        help="cost = mean over M episode seeds (the same M for every candidate of an update)",
    )
    p.add_argument(
        "--train-seeds",
        choices=("fresh", "fixed"),
        default="fresh",
        help="episode seeds: new ones each update (fresh) or the same M for every update "
        "(fixed: one deterministic objective, so the mean's cost is comparable across updates "
        "and the best mean is kept)",
    )
    p.add_argument(
        "--subspace",
        default=None,
        metavar="NAMES",
        help="search only these directions of the readout (comma separated: bias, alt, vel "
        "made from the states of one training episode flown with the EH weights; in_alt, in_vel "
        "through the direct readout of the inputs, which starts at 0; coordinate units: thrust "
        "0.0003 at the mean state, 0.02 per m of altitude error, 0.01 per m/s), with --sigma0 "
        "in those units; default: all weights of W_out",
    )
    p.add_argument("--workers", type=_int_at_least(1), default=1, help="episodes flown in parallel")
    p.add_argument("--eval-seeds", default="100-103", metavar="A-B|A,B,...")
    p.add_argument("--seed", type=int, default=0, help="seed of the search's own sampling")
    p.add_argument("--out", type=Path, default=None, metavar="REFINED.npz")
    p.set_defaults(func=_refine)
    return p


def add_screen_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "screen",
        help="the fly smp hover bootstrap over many seeds in process (tuning priors)",
        description="Fly fly smp's hover bootstrap (delay bump, learning, test with the halts "
        "of scenarios/hover_bootstrap.toml) against the JSBSim vehicle in one process without "
        "MAVLink, one run per seed, and judge each (take-off, test RMSE, crash): a tuning aid, "
        "not the judged path (sitl sweep is). One JSON line per seed on stdout, a summary on "
        "stderr.",
    )
    p.add_argument("--seeds", default="0-3", metavar="A-B|A,B,...")
    p.add_argument("--units", type=_int_at_least(1), default=100, metavar="N")
    p.add_argument("--duration", type=_positive_float, default=680.0, metavar="S")
    p.add_argument("--learn-s", type=_positive_float, default=547.0, metavar="S")
    p.add_argument("--rmse-max", type=_positive_float, default=0.3, metavar="M")
    p.add_argument("--workers", type=_int_at_least(1), default=2)
    p.add_argument("--noise-free", action="store_true", help="sensors without noise")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="SmpConfig field override (repeatable; a:b:c for a tuple)",
    )
    p.set_defaults(func=_screen)
    return p


def add_demo_fit_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "demo-fit",
        help="fit a fly smp readout to the PID baseline's demonstration (in process)",
        description="The PID baseline flies (with 3 s halts every 25 s), a fly smp reservoir "
        "runs beside it, and its readout is the ridge regression of the PID's thrust on the "
        "reservoir states; the fitted primitive then flies the hover test on held-out seeds. "
        "JSON report on stdout; --out saves the primitive for fly smp --load.",
    )
    p.add_argument(
        "--primitive",
        type=Path,
        default=None,
        metavar="P.npz",
        help="reservoir of this saved primitive (its W_out is replaced); default: a fresh one "
        "from --units, --seed and --set",
    )
    p.add_argument("--units", type=_int_at_least(1), default=100, metavar="N")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    p.add_argument("--demo-s", type=_positive_float, default=400.0, metavar="S")
    p.add_argument("--demo-seeds", default="900,901", metavar="A-B|A,B,...")
    p.add_argument("--ridge", type=_positive_float, default=1e-2)
    p.add_argument("--eval-seeds", default="100-103", metavar="A-B|A,B,...")
    p.add_argument("--out", type=Path, default=None, metavar="FITTED.npz")
    p.set_defaults(func=_demo_fit)
    return p


def add_tuning_parsers(subparsers) -> None:
    """Add ``refine``, ``screen`` and ``demo-fit`` to the ``sitl`` sub-commands."""
    add_refine_parser(subparsers)
    add_screen_parser(subparsers)
    add_demo_fit_parser(subparsers)
