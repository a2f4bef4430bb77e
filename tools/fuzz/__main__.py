"""``python -m tools.fuzz --seed S --packets N --flavor px4|ardupilot`` (see :mod:`tools.fuzz`)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields
from pathlib import Path

from tools.fuzz.session import FuzzConfig, format_report, run


def main(argv: list[str] | None = None) -> int:
    d = {f.name: f.default for f in fields(FuzzConfig)}
    p = argparse.ArgumentParser(
        prog="python -m tools.fuzz",
        description="Send valid-CRC MAVLink packets with hostile field values to a real "
        "`sitl vehicle` and report tracebacks, counters, answers and the sim/wall ratio. "
        "Exit 1 if the vehicle raised, died, stopped answering or slowed down.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--seed", type=int, default=d["seed"], help="seed of the packet generator")
    p.add_argument("--packets", type=int, default=d["packets"], help="packets to send")
    p.add_argument("--flavor", choices=["px4", "ardupilot"], default=d["flavor"])
    p.add_argument("--link", choices=["udp", "tcp"], default=d["link"], help="vehicle link")
    p.add_argument("--rate", type=float, default=d["rate_hz"], help="packets per wall second")
    p.add_argument(
        "--speed",
        type=float,
        default=d["speed"],
        help="vehicle pace, x real time (0: as fast as it can, so sim/wall measures its CPU)",
    )
    p.add_argument(
        "--baseline", type=float, default=d["baseline_s"], help="unfuzzed wall seconds first"
    )
    p.add_argument(
        "--min-ratio",
        type=float,
        default=d["min_ratio"],
        help="fail when fuzzed sim/wall is below this fraction of the unfuzzed one (0: never)",
    )
    p.add_argument("--json", type=Path, metavar="FILE", help="also write the report as JSON")
    a = p.parse_args(argv)
    if a.packets < 1 or a.rate <= 0 or a.speed < 0 or a.baseline <= 0:
        p.error("--packets, --rate and --baseline must be positive, --speed >= 0")
    cfg = FuzzConfig(
        seed=a.seed,
        packets=a.packets,
        flavor=a.flavor,
        link=a.link,
        rate_hz=a.rate,
        speed=a.speed,
        baseline_s=a.baseline,
        min_ratio=a.min_ratio,
    )
    report = run(cfg, log=lambda text: print(f"fuzz: {text}", flush=True))
    print(format_report(report), flush=True)
    if a.json is not None:
        a.json.write_text(json.dumps(report.as_dict(), indent=1, default=str) + "\n")
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
