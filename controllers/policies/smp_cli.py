"""``fly smp``'s command line: its options (:func:`add_arguments`), the policy built from them
(:func:`build`) and its registration as the ``smp`` subcommand (:data:`ENTRY`).

Registration: importing this module (which :mod:`controllers.policies.smp` does) registers the
``smp`` subcommand; it is picked up when ``"controllers.policies.smp"`` is listed in
``controllers.policies.BUILTIN_MODULES``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from . import PolicyEntry, register
from .smp_config import SmpConfig
from .smp_policy import SmpPolicy
from .smp_relearn import parse_window

#: the numeric reservoir flags: (SmpConfig field, metavar, help); ``--scaling`` is the other
_RESERVOIR_NUMBER_FLAGS = (
    ("gain", "G", "g, spectral radius / gain"),
    ("connectivity", "P", "probability of a recurrent connection"),
    ("input_weight_scale", "S", "W_in ~ N(0, S)"),
    ("feedback_scale", "S", "W_f ~ U(-S, S)"),
    ("bias_scale", "S", "W_bias = S U(-1, 1)"),
    ("state_noise", "S", "state noise U(-S, S) (paper 0.1; authors' code 0.01-0.05)"),
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = SmpConfig()
    g = p.add_argument_group("SMP (reservoir + exploratory Hebbian learning on thrust)")
    g.add_argument(
        "--setpoint-alt",
        type=float,
        default=d.alt_sp_m,
        metavar="M",
        help="height above ground the reward refers to [m]",
    )
    g.add_argument(
        "--units",
        type=int,
        default=d.n_units,
        metavar="N",
        help="reservoir size N (paper: 20 or 100)",
    )
    g.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of reservoir, bump and exploration (default: $SITL_SEED, which sitl run "
        "sets to the run's seed, else 0)",
    )
    g.add_argument(
        "--thrust-offset",
        type=float,
        default=d.thrust_offset,
        metavar="NORM",
        help="thrust offset prior bridging the dead band [0..1]",
    )
    g.add_argument(
        "--delay",
        default=str(d.delay_steps),
        metavar="T|auto",
        help="reward delay T in control steps, or 'auto' to bump and estimate it",
    )
    g.add_argument(
        "--online-delay",
        action="store_true",
        help="keep estimating T in flight (exploration noise x vertical acceleration, sliding "
        "cross-correlation) and learn with the latest T; the bump or --delay gives the first",
    )
    g.add_argument(
        "--online-delay-window-s",
        type=float,
        default=d.online_delay_window_s,
        metavar="S",
        help="sliding window of the online delay estimate [s] (default: %(default)s)",
    )
    g.add_argument("--washout-steps", type=int, default=d.washout_steps)
    g.add_argument(
        "--explore-ramp-s",
        type=float,
        default=d.exploration_ramp_s,
        metavar="S",
        help="ramp exploration down to 0 over the last S seconds of learning "
        "(default: %(default)s)",
    )
    g.add_argument(
        "--eligibility-window",
        type=int,
        default=d.eligibility_window,
        metavar="W",
        help="credit the lags T-W+1..T (averaged) instead of T alone (default: %(default)s)",
    )
    g.add_argument(
        "--learn-s",
        type=float,
        default=d.learning_s,
        metavar="S",
        help="learning phase duration [s]; then learning is clamped (testing)",
    )
    g.add_argument(
        "--constant-eta",
        action="store_true",
        help="no eta annealing (the paper's constant learning rate)",
    )
    g.add_argument(
        "--eta", type=float, default=None, help="EH learning rate eta_0 (default 2e-4 x 100/N)"
    )
    g.add_argument("--sigma", type=float, default=d.sigma, help="exploration noise sigma on thrust")
    g.add_argument(
        "--input-scales",
        default=",".join(f"{x:g}" for x in d.input_scales or ()),
        metavar="P,V,A",
        help="divisors of the reservoir inputs (p [m], v [m/s], a [m/s^2])",
    )
    g.add_argument(
        "--lateral",
        choices=("pid", "smp"),
        default=d.lateral,
        help="pid: learn thrust, PID roll/pitch (default); smp: learn roll/pitch, PID thrust",
    )
    g.add_argument("--lateral-sigma", type=float, default=d.lateral_sigma, metavar="RAD")
    g.add_argument("--lateral-eta", type=float, default=None)
    g.add_argument("--tau", type=float, default=d.tau, help="hover reservoir leak rate tau (prior)")
    r = p.add_argument_group("reservoir (ReservoirConfig; both primitives)")
    r.add_argument(
        "--scaling",
        choices=("spectral", "paper"),
        default=d.scaling,
        help="lambda = g / measured spectral radius (authors' code) or g / sqrt(pN) (paper)",
    )
    for field, metavar, text in _RESERVOIR_NUMBER_FLAGS:
        r.add_argument(
            "--" + field.replace("_", "-"), type=float, default=getattr(d, field),
            metavar=metavar, help=text,
        )  # fmt: skip
    g.add_argument(
        "--anneal-steps",
        type=float,
        default=None,
        metavar="STEPS",
        help="eta annealing eta_0 / (1 + t/STEPS) (default 4000; see --constant-eta)",
    )
    g.add_argument(
        "--direct-readout",
        action="store_true",
        help="hover readout on [r; u; 1], EH learning the direct input weights with W_out "
        "(a variant; the paper reads out r only)",
    )
    g.add_argument(
        "--weight-norm-bound",
        type=float,
        default=None,
        metavar="B",
        help="bound |W_out| of the hover readout: eta x (1 - |W_out| / B), 0 beyond B "
        "(default: unbounded, the paper's rule)",
    )
    g.add_argument(
        "--halt",
        action="append",
        default=[],
        metavar="T_S:DUR_S",
        help="halt the controller at T_S for DUR_S seconds, holding the last command "
        "(repeatable; the in-controller variant of the controller_pause event)",
    )
    g.add_argument(
        "--relearn",
        action="append",
        default=[],
        metavar="T_S[:DUR_S]",
        help="re-enable learning at T_S sim seconds (for DUR_S, default: to the end), after the "
        "bootstrap or on a --load'ed primitive, with the eta annealing restarted (repeatable)",
    )
    g.add_argument(
        "--relearn-eta",
        type=float,
        default=None,
        metavar="E",
        help="eta_0 while relearning (default: the primitive's eta_0)",
    )
    g.add_argument(
        "--relearn-sigma",
        type=float,
        default=None,
        metavar="S",
        help="exploration sigma while relearning (default: the primitive's sigma)",
    )
    g.add_argument(
        "--states",
        default=None,
        metavar="FILE.npz",
        help="write reservoir states at the end (default with --log: LOG stem + .states.npz)",
    )
    g.add_argument(
        "--load",
        default=None,
        metavar="FILE.npz",
        help="fly a saved primitive frozen (no learning)",
    )
    g.add_argument(
        "--save",
        default=None,
        metavar="FILE.npz",
        help="save the primitive (weights + configuration) at the end",
    )


def _halts(items: list[str]) -> tuple[tuple[float, float], ...]:
    out = []
    for item in items:
        t0, _, dur = str(item).partition(":")
        try:
            out.append((float(t0), float(dur)))
        except ValueError:
            raise SystemExit(f"fly smp: --halt {item!r}: expected T_S:DUR_S") from None
    return tuple(out)


def build(args: argparse.Namespace) -> SmpPolicy:
    delay = None if str(args.delay).lower() == "auto" else int(args.delay)
    scales = tuple(float(x) for x in str(args.input_scales).split(","))
    if len(scales) != 3 or min(scales) <= 0:
        raise SystemExit("fly smp: --input-scales: expected three positive numbers P,V,A")
    try:
        relearn = tuple(parse_window(item) for item in args.relearn)
    except ValueError as exc:
        raise SystemExit(f"fly smp: {exc}") from None
    log = getattr(args, "log", None)
    states = args.states
    save = args.save
    if log:
        stem = Path(log).with_suffix("")
        states = states or f"{stem}.states.npz"
        save = save or str(Path(log).parent / "primitive.npz")
    try:
        config = SmpConfig(
            alt_sp_m=args.setpoint_alt,
            n_units=args.units,
            seed=args.seed if args.seed is not None else int(os.environ.get("SITL_SEED", "0")),
            thrust_offset=args.thrust_offset,
            delay_steps=delay,
            washout_steps=args.washout_steps,
            eligibility_window=args.eligibility_window,
            exploration_ramp_s=args.explore_ramp_s,
            learning_s=args.learn_s,
            annealed=not args.constant_eta,
            eta=args.eta,
            sigma=args.sigma,
            input_scales=scales,  # type: ignore[arg-type]
            anneal_steps=args.anneal_steps,
            weight_norm_bound=args.weight_norm_bound,
            direct_readout=args.direct_readout,
            tau=args.tau,
            lateral=args.lateral,
            lateral_sigma=args.lateral_sigma,
            lateral_eta=args.lateral_eta,
            halts=_halts(args.halt),
            relearn=relearn,
            online_delay=args.online_delay,
            online_delay_window_s=args.online_delay_window_s,
            relearn_eta=args.relearn_eta,
            relearn_sigma=args.relearn_sigma,
            states_path=states,
            thrust_max=getattr(args, "max_thrust", 1.0),
            load_path=args.load,
            save_path=save,
            **{field: getattr(args, field) for field in SmpConfig.RESERVOIR_FIELDS},
        )
    except ValueError as exc:
        raise SystemExit(f"fly smp: {exc} (see fly smp --help)") from None
    return SmpPolicy(config)


ENTRY = register(
    PolicyEntry(
        name="smp",
        help="neural sensorimotor primitive: learn hover thrust online from scratch (EH)",
        description="Bootstrap hover with a reservoir readout on thrust learned by exploratory "
        "Hebbian learning (W_out = 0 at the start), PID lateral hold; or fly a saved primitive.",
        add_arguments=add_arguments,
        build=build,
    )
)
