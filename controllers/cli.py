"""``fly``: the controller process. One subcommand per policy (``fly pid``, later ``fly smp``).

The same process flies the simulated vehicle and a real PX4 or ArduPilot (ArduCopter) multirotor:
only ``--connect`` changes; the autopilot is detected from its HEARTBEAT.
All durations are vehicle time (from the autopilot's timestamps) unless marked "wall".

Exit status: 0 flight completed (landed and disarmed), 1 flight failed or aborted (no vehicle,
refused arming, Ctrl-C, controller error, safety violation, link loss), 2 usage error.
"""

from __future__ import annotations

import argparse
import sys

from link_protocol.cli_usage import SubcommandParser
from link_protocol.signing_keys import SigningKeyError, load_signing_key

from . import __version__
from .link.safety import SafetyLimits
from .link.session import EXIT_FAILED, EXIT_USAGE, SessionConfig, run_session
from .link.urls import DEFAULT_URL, UrlError, parse_url
from .policies import plugin_origin, plugin_problems, registry
from .vision.options import add_state_source_arguments, build_state_source


def _float_in(lo: float | None, hi: float | None, strict_lo: bool = False):
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if (
            v != v
            or (lo is not None and (v < lo or (strict_lo and v == lo)))
            or (hi is not None and v > hi)
        ):
            rng = f"{'(' if strict_lo else '['}{lo if lo is not None else '-inf'}, "
            rng += f"{hi if hi is not None else 'inf'}]"
            raise argparse.ArgumentTypeError(f"must be in {rng}, got {text}")
        return v

    return conv


def _url(text: str) -> str:
    try:
        parse_url(text)
    except UrlError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def common_parser() -> argparse.ArgumentParser:
    """Options shared by every policy subcommand: link, run, log, safety."""
    p = argparse.ArgumentParser(add_help=False)
    pos = _float_in(0.0, None, strict_lo=True)
    g = p.add_argument_group("link")
    g.add_argument(
        "--connect",
        type=_url,
        default=DEFAULT_URL,
        metavar="URL",
        help="vehicle link, MAVSDK syntax: udpin://HOST:PORT, udpout://HOST:PORT, "
        "tcpout://HOST:PORT, tcpin://HOST:PORT, serial://DEVICE[:BAUD] "
        f"(default {DEFAULT_URL})",
    )
    g.add_argument(
        "--signing-key",
        metavar="FILE",
        default=None,
        help="sign outgoing traffic (MAVLink 2 signing) with the key in FILE and ignore "
        "incoming messages not signed with it (RADIO_STATUS excepted): 32 raw bytes or 64 "
        "hex characters",
    )
    g.add_argument(
        "--rate-hz",
        type=pos,
        default=36.0,
        metavar="HZ",
        help="control rate: requested rate of the state streams; the controller steps "
        "once per LOCAL_POSITION_NED sample [Hz] (default 36)",
    )
    g.add_argument(
        "--system-id",
        type=int,
        default=255,
        metavar="ID",
        help="our MAVLink system id (default 255)",
    )
    g.add_argument(
        "--component-id",
        type=int,
        default=191,
        metavar="ID",
        help="our MAVLink component id (default 191, onboard computer)",
    )
    g.add_argument(
        "--heartbeat-timeout",
        type=pos,
        default=30.0,
        metavar="WALL_S",
        help="wall seconds to wait for the autopilot HEARTBEAT at start (default 30)",
    )
    g.add_argument(
        "--link-timeout",
        type=pos,
        default=3.0,
        metavar="S",
        help="no autopilot HEARTBEAT for this long (wall or vehicle seconds) = link "
        "lost -> LAND, exit 1 (default 3)",
    )
    g = p.add_argument_group("run")
    g.add_argument(
        "--duration",
        type=pos,
        default=None,
        metavar="S",
        help="vehicle seconds under policy control, then LAND and disarm (default: until Ctrl-C)",
    )
    g.add_argument(
        "--log",
        metavar="FILE.csv",
        default=None,
        help="controller log: one CSV row per step (vehicle time, estimate, commands, "
        "internal signals, events), flushed at least every wall second",
    )
    g.add_argument(
        "--preflight-timeout",
        type=pos,
        default=SessionConfig.preflight_timeout_s,
        metavar="S",
        help="vehicle seconds to become armable (on ground, pre-arm checks pass; an ArduCopter's "
        "EKF needs ~40 s after boot) (default %(default)g)",
    )
    g.add_argument(
        "--land-timeout",
        type=pos,
        default=60.0,
        metavar="S",
        help="vehicle seconds from LAND to disarmed before giving up (default 60)",
    )
    g.add_argument(
        "--allow-param-write",
        action="store_true",
        help="ArduPilot: if GUID_OPTIONS bit 3 is clear (SET_ATTITUDE_TARGET thrust = climb "
        "rate), set it with PARAM_SET and fly once the echo confirms it; without this flag fly "
        "refuses such a vehicle. Never touches ARMING_CHECK",
    )
    g.add_argument("-v", "--verbose", action="store_true", help="log every command ACK")
    d = SafetyLimits()
    g = p.add_argument_group("safety limits (enforced by the link layer)")
    g.add_argument(
        "--max-thrust",
        type=_float_in(0.0, 1.0),
        default=d.max_thrust_norm,
        metavar="NORM",
        help=f"thrust commands clamped to this [0..1] (default {d.max_thrust_norm:g})",
    )
    g.add_argument(
        "--max-tilt-deg",
        type=_float_in(0.0, 89.0, strict_lo=True),
        default=d.max_tilt_deg,
        metavar="DEG",
        help=f"commanded tilt clamped to this [deg] (default {d.max_tilt_deg:g})",
    )
    g.add_argument(
        "--abort-tilt-deg",
        type=_float_in(0.0, 180.0, strict_lo=True),
        default=d.abort_tilt_deg,
        metavar="DEG",
        help=f"measured tilt above this -> LAND [deg] (default {d.abort_tilt_deg:g})",
    )
    g.add_argument(
        "--ceiling-m",
        type=pos,
        default=d.ceiling_m,
        metavar="M",
        help=f"height above ground above this -> LAND [m] (default {d.ceiling_m:g})",
    )
    g.add_argument(
        "--max-distance-m",
        type=pos,
        default=d.max_distance_m,
        metavar="M",
        help="horizontal distance from the start point above this -> LAND [m] "
        f"(default {d.max_distance_m:g})",
    )
    add_state_source_arguments(p)
    return p


def build_parser() -> argparse.ArgumentParser:
    parser = SubcommandParser(
        prog="fly",
        description=__doc__.split("\n\n")[0] + " Runs on vehicle time: one controller step and "
        "one SET_ATTITUDE_TARGET per LOCAL_POSITION_NED sample.",
        epilog="Exit status: 0 ok, 1 flight failed or aborted, 2 usage error. "
        "Example: fly pid --connect udpin://0.0.0.0:14540 --setpoint-alt 2 --duration 60 "
        "--log pid.csv",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="policy", metavar="POLICY", required=True)
    common = common_parser()
    for name, entry in registry().items():
        sp = sub.add_parser(
            name, parents=[common], help=entry.help, description=entry.description or entry.help
        )
        entry.add_arguments(sp)
        sp.set_defaults(_entry=entry)
    return parser


def main(
    argv: list[str] | None = None, *, transport=None, policy=None, on_session=None, wall_clock=None
) -> int:
    """``fly ARGV``; returns the exit status.

    For the in-process run (``sitl run --in-process``, harness/runner/inprocess.py), which runs
    this very function: ``transport`` opens the in-memory link instead of ``--connect`` (and
    the caller owns the signals); ``policy`` is flown instead of the subcommand's own (its
    options still parse), e.g. an environment's actions; ``on_session`` gets the session once
    it is built (its state, e.g. the latest ``estimate``); ``wall_clock`` replaces
    ``time.monotonic`` for the session's wall-clock waits and link-loss timeout.
    """
    parser = build_parser()
    for problem in plugin_problems().values():  # the other policies still work
        print(f"fly: warning: {problem}", file=sys.stderr)
    args = parser.parse_args(argv)  # exits 2 on usage errors
    key = None
    if args.signing_key is not None:
        try:
            key = load_signing_key(args.signing_key)
        except SigningKeyError as exc:
            print(f"fly: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
    if args.abort_tilt_deg < args.max_tilt_deg:
        print("fly: error: --abort-tilt-deg must be >= --max-tilt-deg", file=sys.stderr)
        return EXIT_USAGE
    try:
        policy = args._entry.build(args) if policy is None else policy
        state_source = build_state_source(args)
    except (ValueError, OSError) as exc:
        print(f"fly {args.policy}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:
        origin = plugin_origin(args.policy)
        if origin is None:
            raise
        print(f"fly {args.policy}: error: the plug-in policy ({origin}) failed to build: "
              f"{type(exc).__name__}: {exc}", file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    cfg = SessionConfig(
        url=args.connect,
        control_rate_hz=args.rate_hz,
        duration_s=args.duration,
        heartbeat_timeout_wall_s=args.heartbeat_timeout,
        link_timeout_s=args.link_timeout,
        preflight_timeout_s=args.preflight_timeout,
        land_timeout_s=args.land_timeout,
        source_system=args.system_id,
        source_component=args.component_id,
        signing_key=key,
        limits=SafetyLimits(
            max_thrust_norm=args.max_thrust,
            max_tilt_deg=args.max_tilt_deg,
            abort_tilt_deg=args.abort_tilt_deg,
            ceiling_m=args.ceiling_m,
            max_distance_m=args.max_distance_m,
        ),
        log_path=args.log,
        verbose=args.verbose,
        allow_param_write=args.allow_param_write,
        state_source=state_source,
        transport=transport,
        handle_signals=transport is None,
        wall_clock=wall_clock,
    )
    try:
        return run_session(cfg, policy, on_session=on_session)
    except Exception as exc:
        print(f"fly: FAILED: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
