"""JSBSim aircraft models of smp-sitl (point FGFDMExec's aircraft path at AIRCRAFT_DIR)."""

from __future__ import annotations

import pathlib

AIRCRAFT_DIR: pathlib.Path = pathlib.Path(__file__).resolve().parent
DEFAULT_AIRCRAFT = "smp_quad"

__all__ = ["AIRCRAFT_DIR", "DEFAULT_AIRCRAFT"]
