"""The autopilot dialects the simulated vehicle speaks, by flavour name (the one place that
knows every dialect; the commander and the server only see
:class:`~harness.autopilot.conventions.AutopilotConventions`)."""

from __future__ import annotations

from harness.autopilot.ardupilot import ArduCopterConventions
from harness.autopilot.conventions import AutopilotConventions
from harness.autopilot.px4 import Px4Conventions


def conventions_for(flavor: str) -> AutopilotConventions:
    """``"px4"`` or ``"ardupilot"`` -> a fresh conventions object."""
    table = {"px4": Px4Conventions, "ardupilot": ArduCopterConventions}
    try:
        return table[flavor]()
    except KeyError:
        raise ValueError(f"unknown autopilot flavor {flavor!r}; choose px4 or ardupilot") from None


FLAVORS = ("px4", "ardupilot")
