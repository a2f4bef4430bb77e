"""Python values as TOML text, for the scenario loader's fuzz tests (hypothesis builds the values,
this writes them into a scenario file; nan and +-inf as TOML spells them)."""

from __future__ import annotations

import json
import math
from typing import Any


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{ " + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + " }"


def tiny_smp_scenario(
    name: str, duration_s: float, learn_s: float, noise_free: bool = False, tail: str = ""
) -> str:
    """A few seconds of ``fly smp`` (N = 20, T = 1, 36-step washout) from the ground in lockstep,
    criterion "not crashed" plus ``tail`` (more ``[[events]]`` / ``[[criteria]]`` tables): a run
    of ~1 s wall for tests that need the whole launcher."""
    return f"""
[scenario]
name = "{name}"
seed = 0
duration_s = {duration_s}
alt_reference = "agl"

[vehicle]
clock = "lockstep"
noise_free = {toml_value(noise_free)}
params = {{ COM_DISARM_LAND = -1, COM_DISARM_PRFLT = -1, COM_OF_LOSS_T = 10 }}

[controller]
command = "fly smp --setpoint-alt 2.0 --units 20 --delay 1 --washout-steps 36 --learn-s {learn_s:g}"

[[setpoints]]
t_s = 0.0
alt_m = 2.0

[[criteria]]
expr = "not crashed"
{tail}"""
