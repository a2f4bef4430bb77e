"""The ``[controller]`` table: the controller command line and its schedule flag."""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from harness.scenario.validation import _describe, _Validator

#: flags that ``sitl run`` adds to the controller command line itself
RUNNER_CONTROLLER_FLAGS = ("--connect", "--log", "--duration")
#: controller flags that carry a constant setpoint (checked against ``[[setpoints]]``)
SETPOINT_FLAGS = {
    "--setpoint-alt": "alt_m",
    "--setpoint-north": "north_m",
    "--setpoint-east": "east_m",
}


@dataclass(frozen=True)
class ControllerConfig:
    command: tuple[str, ...]
    schedule_flag: str | None = None


def _parse_command(v: _Validator, value: Any, path: tuple[Any, ...]) -> tuple[str, ...]:
    if isinstance(value, str):
        try:
            argv = shlex.split(value)
        except ValueError as exc:
            raise v.error(path, f"cannot split the command line: {exc}", value) from None
    elif isinstance(value, list):
        argv = [v.string(a, (*path, i)) for i, a in enumerate(value)]
    else:
        raise v.error(path, f"expected a string or an array of strings, got {_describe(value)}")
    if not argv:
        raise v.error(path, 'expected a non-empty command line, e.g. "fly pid --setpoint-alt 2"')
    for arg in argv:
        flag = arg.split("=", 1)[0]
        if flag in RUNNER_CONTROLLER_FLAGS:
            raise v.error(
                path,
                f"{flag} is set by sitl run itself; remove it from the command",
                value if isinstance(value, str) else None,
            )
    return tuple(argv)


def _command_setpoint(argv: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for i, arg in enumerate(argv):
        flag, _, inline = arg.partition("=")
        if flag in SETPOINT_FLAGS:
            text = inline if inline else (argv[i + 1] if i + 1 < len(argv) else "")
            try:
                out[SETPOINT_FLAGS[flag]] = float(text)
            except ValueError:
                continue
    return out


def parse_controller(
    v: _Validator, data: dict[str, Any]
) -> tuple[tuple[str, ...], str | None, dict[str, float]]:
    """``(argv, schedule_flag, setpoint given by the command's flags)``."""
    ctl = v.table(data["controller"], ("controller",), ("command", "schedule_flag"), ("command",))
    argv = _parse_command(v, ctl["command"], ("controller", "command"))
    schedule_flag = ctl.get("schedule_flag")
    if schedule_flag is not None:
        schedule_flag = v.string(
            schedule_flag, ("controller", "schedule_flag"), pattern=r"--[A-Za-z0-9][A-Za-z0-9-]*"
        )
    cmd_sp = _command_setpoint(argv)
    return argv, schedule_flag, cmd_sp
