"""``sitl vehicle``: its options, the :class:`~harness.vehicle.VehicleConfig` they describe, and
the lines the vehicle prints about itself at its start and end.

``sitl vehicle`` (:func:`vehicle_command`) and the in-process run (:mod:`harness.runner.inprocess`,
which parses the very command line ``sitl run`` would exec) build the vehicle here, so both ways
of running a scenario fly the same vehicle.

Exit status of ``sitl vehicle``: 0 it ran to its end (or was stopped), 2 usage or configuration
error (also a port in use).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TextIO

EXIT_OK, EXIT_USAGE = 0, 2


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _non_negative_float(text: str) -> float:
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _param_assignment(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(
            f"expected NAME=VALUE (e.g. COM_OF_LOSS_T=2.0), got {text!r}"
        )
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"value of {name} must be a number, got {value!r}"
        ) from None


def add_vehicle_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "vehicle",
        help="run the simulated PX4-compatible vehicle",
        description=(
            "Run the JSBSim quadrotor as a MAVLink 2 vehicle that behaves like PX4 SITL "
            "instance 0 (system 1, component 1). Connect MAVSDK to udpin://0.0.0.0:14540, "
            "QGroundControl or MAVProxy to UDP 14550."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--aircraft", default="smp_quad", help="JSBSim model in aircraft/")
    p.add_argument(
        "--flavor",
        choices=["px4", "ardupilot"],
        default="px4",
        help="autopilot dialect: px4 (PX4 SITL: udpout 14540/14550, streams by default) or "
        "ardupilot (ArduCopter 4.x SITL: tcpin 5760, mode numbers, GUID_OPTIONS, streams only "
        "on request, PreArm reports)",
    )
    p.add_argument(
        "--no-default-link",
        action="store_true",
        help="ardupilot: do not open the default tcpin://0.0.0.0:5760, only the --mavlink links",
    )
    p.add_argument(
        "--clock",
        choices=["realtime", "lockstep"],
        default="realtime",
        help="realtime: paced at --speed x wall clock; lockstep: wait for the controller's "
        "setpoint after each control tick",
    )
    p.add_argument(
        "--speed",
        type=_non_negative_float,
        default=1.0,
        help="simulation speed as a multiple of wall clock (PX4_SIM_SPEED_FACTOR); in lockstep it "
        "paces the free-running phases; 0 = as fast as possible",
    )
    p.add_argument(
        "--lockstep-start",
        choices=["free-run", "wait"],
        default="free-run",
        help="lockstep before the first setpoint: free-run like PX4, or hold tick 0 until a "
        "controller answers (deterministic from tick 0; `sitl run` uses it)",
    )
    p.add_argument(
        "--lockstep-timeout",
        type=_positive_float,
        default=0.5,
        metavar="WALL_S",
        help="lockstep: wall seconds to wait for a setpoint before advancing with the last one",
    )
    p.add_argument(
        "--lockstep-spin",
        type=_non_negative_float,
        default=0.002,
        metavar="WALL_S",
        help="lockstep: wall seconds to busy-poll for the setpoint before blocking (0 = block at "
        "once; `sitl sweep` uses 0 when its runs keep every CPU busy)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of every random generator")
    p.add_argument(
        "--mavlink",
        action="append",
        metavar="URL",
        help="MAVLink link in MAVSDK syntax (udpin://, udpout://, tcpin://, tcpout://, "
        "serial://); repeatable. Default px4: udpout://127.0.0.1:14540 and "
        "udpout://127.0.0.1:14550 (replaced by --mavlink); ardupilot: tcpin://0.0.0.0:5760 "
        "plus every --mavlink",
    )
    p.add_argument("--physics-hz", type=_positive_float, default=360.0, help="physics rate [Hz]")
    p.add_argument("--control-hz", type=_positive_float, default=36.0, help="control tick [Hz]")
    p.add_argument(
        "--duration", type=_positive_float, metavar="SIM_S", help="stop after this much sim time"
    )
    p.add_argument("--signing-key", type=Path, metavar="FILE", help="MAVLink 2 signing key file")
    p.add_argument("--truth-csv", type=Path, metavar="FILE", help="write ground truth per tick")
    p.add_argument("--tlog", type=Path, metavar="FILE", help="write all MAVLink traffic (.tlog)")
    p.add_argument(
        "--param",
        action="append",
        type=_param_assignment,
        default=[],
        metavar="NAME=VALUE",
        help="set a vehicle parameter at start, e.g. COM_OBL_RC_ACT=4; repeatable",
    )
    p.add_argument(
        "--noise-free",
        action="store_true",
        help="zero every sensor noise, bias walk and drift (the SIM_* parameters still apply)",
    )
    p.add_argument(
        "--scenario",
        type=Path,
        metavar="FILE",
        help="run the vehicle-executed events of this scenario file's [[events]] timeline "
        "(perturbations, sensor/actuator/link faults; see docs/scenarios.md)",
    )
    p.add_argument(
        "--instance",
        type=int,
        metavar="N",
        help="run as vehicle N of several, with the firmware's conventions: px4 (px4 -i N) "
        "MAV_SYS_ID N+1, offboard link to UDP 14540+N from local port 14580+N, ground station "
        "14550 from 18570+N, start 3N m north of home; ardupilot (-I N) TCP 5760+10N, "
        "SYSID_THISMAV N+1. A second vehicle with the same N fails naming the port",
    )
    p.add_argument(
        "--home",
        type=_home,
        default=_home_from_env(),
        metavar="LAT,LON,ALT",
        help="start point (home): latitude, longitude [deg], ground altitude AMSL [m] (default "
        "PX4_HOME_LAT/PX4_HOME_LON/PX4_HOME_ALT, as PX4 SITL reads them, else 52.5134,13.3266,50)",
    )
    p.add_argument(
        "--progress",
        action="store_true",
        help="print 'progress t_s=... rtf=...' to stdout once per sim second",
    )
    p.add_argument(
        "--camera-out",
        metavar="URL",
        help="simulate the downward camera and stream its frames to udpout://HOST:PORT "
        "(read by `fly --state-source vision --camera udpin://HOST:PORT`)",
    )
    p.add_argument(
        "--camera-config",
        type=Path,
        metavar="FILE",
        help="camera settings and effects timeline: TOML [camera] or JSON (see "
        "harness/sensors/camera.py load_camera_file)",
    )
    p.set_defaults(func=vehicle_command)


def _home(text: str) -> tuple[float, float, float]:
    """``LAT,LON,ALT``: a start point on the earth (the FDM starts there, on the ground)."""
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        msg = f"expected LAT,LON,ALT (3 numbers), got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None
    if not (abs(lat) <= 89.0 and abs(lon) <= 180.0 and -400.0 <= alt <= 9000.0):
        raise argparse.ArgumentTypeError(
            f"LAT in [-89, 89], LON in [-180, 180], ALT in [-400, 9000] m, got {text!r}"
        )
    return lat, lon, alt


def _home_from_env() -> tuple[float, float, float] | None:
    """PX4 SITL's PX4_HOME_LAT/LON/ALT (all three, or none: the default start point)."""
    values = [os.environ.get(f"PX4_HOME_{k}") for k in ("LAT", "LON", "ALT")]
    if not all(values):
        return None
    try:
        return _home(",".join(values))
    except argparse.ArgumentTypeError:
        return None  # a bad environment falls back to the default start point


def vehicle_command(args: argparse.Namespace) -> int:
    # Imported here so that `sitl --help` stays fast and a broken optional part cannot break it.
    from harness.vehicle import main_loop

    try:
        config = build_config(args)
    except VehicleSetupError as exc:
        print(f"sitl vehicle: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    announce(args, config, sys.stderr)
    try:
        result = main_loop(config, progress=args.progress)
    except OSError as exc:  # e.g. a port in use (the message names it)
        what = f"{exc.strerror}: {exc.filename}" if exc.filename else (exc.strerror or exc)
        print(f"sitl vehicle: error: {what}", file=sys.stderr)
        return EXIT_USAGE
    report(result, sys.stderr)
    return EXIT_OK


class VehicleSetupError(ValueError):
    """Options that do not make a vehicle: the message, for ``sitl vehicle: error: ...``."""


def build_config(args: argparse.Namespace, links: tuple | None = None):
    """The vehicle ``args`` describe (scenario events, links, key, clock, sensors, camera).

    ``links``: replace the links of ``--mavlink``/``--flavor`` (the in-process run's in-memory
    link). Raises :class:`VehicleSetupError`.
    """
    # Imported here so that `sitl --help` stays fast and a broken optional part cannot break it.
    from harness.clock import ClockConfig, ClockMode, LockstepStart
    from harness.dynamics.fdm import FdmConfig
    from harness.events.engine import EventEngine
    from harness.scenario import ScenarioError, load_scenario
    from harness.sensors import SensorSuiteConfig
    from harness.vehicle import ARDUPILOT_SITL_LINKS, PX4_SITL_LINKS, VehicleConfig
    from harness.vehicle_instances import InstanceError
    from link_protocol.signing_keys import read_signing_key

    events = ()
    if args.scenario is not None:
        try:
            events = load_scenario(args.scenario).events
        except ScenarioError as exc:
            raise VehicleSetupError(exc.one_line()) from None
    user_links = tuple(args.mavlink or ())
    instance = _instance(args)
    params = {**(instance.params() if instance else {}), **dict(args.param)}
    if links is None and instance is not None and (args.flavor == "ardupilot" or not user_links):
        # the instance's own links (PX4: --mavlink replaces them, ArduPilot: adds to them)
        try:
            if args.flavor == "ardupilot":
                own = () if args.no_default_link else instance.open_links()
                links = (*own, *user_links)
            else:
                links = instance.open_links()
        except InstanceError as exc:
            raise VehicleSetupError(str(exc)) from None
    if args.flavor == "ardupilot":
        links = links or (() if args.no_default_link else ARDUPILOT_SITL_LINKS) + user_links
    else:
        links = links or user_links or PX4_SITL_LINKS
    try:
        key = read_signing_key(args.signing_key) if args.signing_key else None
        config = VehicleConfig(
            fdm=FdmConfig(
                aircraft=args.aircraft, physics_hz=args.physics_hz, **_origin(args, instance)
            ),
            clock=ClockConfig(
                mode=ClockMode(args.clock),
                speed=args.speed,
                control_hz=args.control_hz,
                physics_hz=args.physics_hz,
                lockstep_timeout_wall_s=args.lockstep_timeout,
                lockstep_spin_wall_s=args.lockstep_spin,
                lockstep_start=LockstepStart(args.lockstep_start),
            ),
            sensors=SensorSuiteConfig.noise_free() if args.noise_free else SensorSuiteConfig(),
            links=links,
            flavor=args.flavor,
            seed=args.seed,
            signing_key=key,
            duration_s=args.duration,
            truth_csv=args.truth_csv,
            tlog=args.tlog,
            params=params,
            plugins=(EventEngine(events, seed=args.seed),),
        )
    except (ValueError, OSError, KeyError) as exc:
        raise VehicleSetupError(str(exc)) from None
    if args.camera_out is not None or args.camera_config is not None:
        try:
            config.plugins = (*config.plugins, _camera_plugin(args))
        except (ValueError, OSError, TypeError) as exc:
            raise VehicleSetupError(f"camera: {exc}") from None
    return config


def _origin(args: argparse.Namespace, instance=None) -> dict[str, float]:
    """The FdmConfig start point: ``--home`` (or the default one), moved to where
    ``instance`` starts."""
    from harness.dynamics.fdm import FdmConfig

    home = getattr(args, "home", None)
    if home is None and (instance is None or instance.number == 0):
        return {}
    d = FdmConfig()
    lat, lon, alt = home or (d.origin_lat_deg, d.origin_lon_deg, d.origin_alt_msl_m)
    if instance is not None:
        lat, lon = instance.home(lat, lon)
    return {"origin_lat_deg": lat, "origin_lon_deg": lon, "origin_alt_msl_m": alt}


def _instance(args: argparse.Namespace):
    """``--instance N`` as a :class:`~harness.vehicle_instances.Instance`, or None."""
    from harness.vehicle_instances import Instance, InstanceError

    number = getattr(args, "instance", None)
    if number is None:
        return None
    try:
        return Instance(number, args.flavor)
    except InstanceError as exc:
        raise VehicleSetupError(str(exc)) from None


def _camera_plugin(args: argparse.Namespace):
    from harness.camera_stream import CameraPlugin
    from harness.sensors.camera import CameraConfig, load_camera_file

    cfg, schedule = (
        load_camera_file(args.camera_config) if args.camera_config else (CameraConfig(), [])
    )
    plugin = CameraPlugin(cfg, args.camera_out, seed=args.seed, schedule=schedule)
    print(
        f"sitl vehicle: camera {cfg.width}x{cfg.height} at {cfg.rate_hz:g} Hz sim time -> "
        f"{args.camera_out or '(not sent)'}",
        file=sys.stderr,
    )
    return plugin


def announce(args: argparse.Namespace, config, out: TextIO) -> None:
    """The vehicle's first lines: what it simulates, its clock, its links."""
    speed = "as fast as possible" if args.speed == 0 else f"{args.speed:g}x wall clock"
    print(
        f"sitl vehicle: {args.aircraft} ({args.flavor}), {args.clock} clock ({speed}), physics "
        f"{args.physics_hz:g} Hz, control {args.control_hz:g} Hz, seed {args.seed}",
        file=out,
    )
    instance = getattr(args, "instance", None)
    if instance is not None:
        sysid = int(config.params.get("SYSID_THISMAV" if args.flavor == "ardupilot" else
                                      "MAV_SYS_ID", instance + 1))  # fmt: skip
        print(f"sitl vehicle: instance {instance}, MAVLink system id {sysid}", file=out)
    for url in config.links:
        print(f"sitl vehicle: MAVLink on {getattr(url, 'description', url)}", file=out)


def report(result, out: TextIO) -> None:
    """The vehicle's last lines: where and how it stopped, its non-zero MAVLink counters."""
    print(
        f"sitl vehicle: stopped at t={result.sim_time_s:.2f} s sim after "
        f"{result.wall_time_s:.2f} s wall ({result.realtime_factor:.1f}x real time), "
        f"crashed={result.crashed}; lockstep timeouts {result.lockstep_timeouts}, "
        f"free-run waits {result.free_run_waits}",
        file=out,
    )
    # every MAVLink counter that is not zero (input dropped or refused, junk senders, errors)
    counters = " ".join(
        f"{k}={v}" for k, v in sorted(result.stats.items()) if isinstance(v, int) and v
    )
    print(f"sitl vehicle: mavlink counters: {counters}", file=out)
