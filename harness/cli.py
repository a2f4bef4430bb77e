"""``sitl``: the simulated vehicle (``sitl vehicle``), the scenario runner (``sitl run``, ``sitl
sweep``), the in-process tuning commands of ``fly smp`` (``sitl refine``, ``sitl screen``,
``sitl demo-fit``: :mod:`tuning`, which needs the simulator and so belongs to ``sitl``) and a
centred-sticks ground station for autopilot-flown scenarios (``sitl gcs``: :mod:`harness.gcs`).

Exit status: 0 success, 1 a run or criterion failed, 2 usage or configuration error (also an
``--out`` that holds files, without ``--force``), 3 ``sitl run`` ended before its scenario's end
(incomplete; see :mod:`harness.runner.cli`).
"""

from __future__ import annotations

import argparse
import sys

from harness import __version__
from harness.gcs import add_gcs_parser
from harness.runner.cli import add_run_parser
from harness.study import add_sweep_parser
from harness.vehicle_cli import add_vehicle_parser, vehicle_command  # noqa: F401 - re-export
from link_protocol.cli_usage import SubcommandParser
from tuning.cli import add_tuning_parsers

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    parser = SubcommandParser(
        prog="sitl", description="smp-sitl: JSBSim quadrotor SITL speaking PX4 MAVLink"
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    add_vehicle_parser(sub)
    add_run_parser(sub)
    add_sweep_parser(sub)
    add_tuning_parsers(sub)
    add_gcs_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
