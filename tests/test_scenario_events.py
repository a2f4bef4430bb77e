"""Scenario events: validation of the vehicle-executed types, exit 2 messages, loader fuzzing."""

from __future__ import annotations

import contextlib
import json
import string

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from toml_text import toml_value

from harness.cli import main as run_main
from harness.scenario import EVENT_TYPES, ScenarioError, loads_scenario

BASE = """[scenario]
name = "t"
duration_s = 30
[controller]
command = "fly pid --setpoint-alt 2"
"""


def load(events: str):
    return loads_scenario(BASE + events, file="s.toml")


def err(events: str) -> str:
    with pytest.raises(ScenarioError) as exc:
        load(events)
    return exc.value.one_line()


def test_every_vehicle_type_loads_with_defaults_or_required_params():
    required = {
        "sensor_noise": "std = 0.1", "sensor_bias": "bias = 1", "sensor_drift": "rate_per_s = 1",
        "sensor_spikes": "magnitude = 1", "sensor_delay": "delay_s = 0.2",
        "sensor_clamp": "max = 3", "sensor_scale": "gain = 2", "push": "force_n = 2",
        "impulse": "impulse_ns = 1", "wind": "speed_mps = 3", "gust": "magnitude_mps = 3",
        "payload": "mass_kg = 0.2", "setpoint_offset": "alt_m = 0.5",
        # the scripted flight (issue 19)
        "mode": 'name = "HOLD"', "goto": "north_m = 1, east_m = 2, alt_m = 3",
        "orbit": "radius_m = 5", "change_speed": "speed_mps = 2",
        "position_setpoint": "north_m = 1, east_m = 2, alt_m = 3",
        # failure injection (issue 20)
        "failure": 'unit = "gps"', "battery": "remaining_pct = 20",
    }  # fmt: skip
    for i, (name, etype) in enumerate(sorted(EVENT_TYPES.items())):
        span = "" if etype.span == "instant" else "duration_s = 2\n"
        params = f"params = {{ {required[name]} }}\n" if name in required else ""
        sc = load(f'[[events]]\nt_s = {i % 20}\n{span}type = "{name}"\n{params}')
        assert sc.events[0].type == name
        json.dumps([e.to_json() for e in sc.events], allow_nan=False)  # summary.json-safe


@pytest.mark.parametrize(
    ("events", "where", "expected"),
    [
        ('[[events]]\nt_s = 1\nduration_s = 1\ntype = "sensor_nois"',
         "s.toml:9: events[0].type", "unknown event type 'sensor_nois'; known types: "),
        ('[[events]]\nt_s = 1\nduration_s = 1\ntype = "sensor_noise"\nparams = { std = -1 }',
         "s.toml:10: events[0].params.std", "expected a number >= 0, got -1"),
        ('[[events]]\nt_s = 1\nduration_s = 1\ntype = "sensor_noise"\nparams = { std = 1, '
         'channel = "mag" }', "events[0].params.channel", "expected one of 'alt', 'north'"),
        ('[[events]]\nt_s = 1\nduration_s = 1\ntype = "push"\nparams = { force_n = 1, n = 2 }',
         "events[0].params.n", "unknown key; allowed here: force_n, direction, azimuth_deg"),
        ('[[events]]\nt_s = 1\ntype = "push"\nparams = { force_n = 1 }',
         "events[0]", "event type 'push' needs duration_s or until_s"),
        ('[[events]]\nt_s = 1\nduration_s = 1\ntype = "impulse"\nparams = { impulse_ns = 1 }',
         "events[0]", "'impulse' is instantaneous"),
        ('[[events]]\nt_s = 25\nduration_s = 10\ntype = "controller_pause"',
         "events[0].duration_s", "event ends at 35 s, after the run's duration_s (30)"),
        ('[[events]]\nt_s = 31\ntype = "marker"', "events[0].t_s",
         "expected a number >= 0 and <= 30"),
        ('[[events]]\nt_s = -1\ntype = "marker"', "events[0].t_s", "expected a number >= 0"),
        ('[[events]]\nt_s = 5\nduration_s = 5\ntype = "controller_pause"\n'
         '[[events]]\nt_s = 8\nduration_s = 5\ntype = "controller_pause"',
         "s.toml:11: events[1].t_s", "overlaps events[0] (controller_pause at 5-10 s)"),
        ('[[events]]\nt_s = 5\ntype = "motor_fault"\nparams = { motor = 2 }\n'
         '[[events]]\nt_s = 5\ntype = "motor_fault"\nparams = { motor = 2 }',
         "events[1].t_s", "overlaps events[0] (motor_fault"),
        ('[[events]]\nt_s = 5\nduration_s = 5\ntype = "sensor_clamp"\n'
         'params = { min = 3, max = 1 }', "events[0].params.max", "expected max > min"),
        ('[[events]]\nt_s = 5\nduration_s = 5\ntype = "sensor_clamp"',
         "events[0].params", "sensor_clamp needs min, max or both"),
        ('[[events]]\nt_s = 5\nduration_s = 5\ntype = "motor_fault"\nparams = { motor = 5 }',
         "events[0].params.motor", "expected an integer >= 1 and <= 4, got 5"),
        ('[[events]]\nt_s = 5\nduration_s = 5\ntype = "motor_fault"\nparams = { motor = 1.5 }',
         "events[0].params.motor", "expected an integer"),
        ('[[events]]\nt_s = 5\nduration_s = 5\ntype = "setpoint_offset"',
         "events[0].params", "setpoint_offset needs a non-zero alt_m"),
        ('[[events]]\nt_s = 5\nduration_s = 5\ntype = "link_fault"\nparams = { loss = 1.5 }',
         "events[0].params.loss", "expected a number >= 0 and <= 1, got 1.5"),
        ('[[events]]\nt_s = 5\ntype = "wind"', "events[0].params",
         "missing required parameter 'speed_mps' for event type 'wind'"),
    ],
)  # fmt: skip
def test_bad_events_name_file_line_index_key_and_expectation(events, where, expected):
    text = err(events)
    assert text.startswith("s.toml:") and where in text and expected in text, text


def test_overlapping_events_that_can_coexist_are_fine():
    sc = load(
        '[[events]]\nt_s = 5\nduration_s = 5\ntype = "sensor_noise"\nparams = { std = 0.1 }\n'
        '[[events]]\nt_s = 6\nduration_s = 5\ntype = "sensor_bias"\nparams = { bias = 0.1 }\n'
        '[[events]]\nt_s = 6\nduration_s = 2\ntype = "controller_pause"\n'
        '[[events]]\nt_s = 10\nduration_s = 2\ntype = "controller_pause"\n'  # back to back
        '[[events]]\nt_s = 7\nduration_s = 2\ntype = "push"\nparams = { force_n = 1 }\n'
        '[[events]]\nt_s = 7\nduration_s = 2\ntype = "push"\nparams = { force_n = 1 }\n'
    )
    assert len(sc.events) == 6


def test_setpoint_offsets_move_the_metrics_reference():
    sc = load('[[events]]\nt_s = 5\nuntil_s = 10\ntype = "setpoint_offset"\n'
              'params = { alt_m = 0.5, east_m = 1 }\n')  # fmt: skip
    rows = sc.metric_setpoints.to_json()
    assert [(r["t_s"], r["alt_m"], r["east_m"]) for r in rows] == [
        (0.0, 2.0, 0.0), (5.0, 2.5, 1.0), (10.0, 2.0, 0.0)]  # fmt: skip
    assert sc.setpoints.to_json() == [{"t_s": 0.0, "alt_m": 2.0, "north_m": 0.0, "east_m": 0.0}]


def test_sitl_run_exits_2_with_one_line_and_no_traceback(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(BASE + '[[events]]\nt_s = 1\nduration_s = 1\ntype = "gusty"\n')
    assert run_main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    out = capsys.readouterr().err.strip().splitlines()
    assert len(out) == 1 and f"{path}:9: events[0].type: unknown event type 'gusty'" in out[0]


# ---------------------------------------------------------------------------------------------
# fuzzing: no input makes the loader raise anything but ScenarioError


KEYS = st.sampled_from(["t_s", "duration_s", "until_s", "type", "params", "label", "x"])
PARAM_KEYS = st.sampled_from(sorted({p for t in EVENT_TYPES.values() for p in t.params} | {"zz"}))
SCALARS = st.one_of(
    st.integers(-(2**63), 2**63 - 1), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(), st.text(max_size=12), st.sampled_from(sorted(EVENT_TYPES)),
)  # fmt: skip
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(PARAM_KEYS, inner, max_size=3),
    max_leaves=6,
)
EVENTS = st.lists(st.dictionaries(KEYS, VALUES, max_size=6), max_size=4)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(events=EVENTS, duration=SCALARS)
def test_fuzz_structured_events_never_crash_the_loader(events, duration):
    text = BASE.replace("duration_s = 30", f"duration_s = {toml_value(duration)}")
    for e in events:
        text += "[[events]]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in e.items())
    try:
        sc = loads_scenario(text, file="f.toml")
    except ScenarioError as exc:
        line = exc.one_line()
        assert line.startswith("f.toml") and "\n" not in line
    else:
        assert all(0 <= e.t_s <= e.end_s <= sc.duration_s for e in sc.events)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=string.printable, max_size=300))
def test_fuzz_raw_text_never_crashes_the_loader(text):
    with contextlib.suppress(ScenarioError):
        loads_scenario(text, file="f.toml")


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 400), st.text(alphabet='[]{}=".,\n#0123456789abcdefgtsy_', max_size=20))
def test_fuzz_mutated_library_file_never_crashes_the_loader(pos, junk):
    from pathlib import Path

    src = (Path(__file__).resolve().parents[1] / "scenarios" / "hover_gust.toml").read_text()
    pos = min(pos, len(src))
    with contextlib.suppress(ScenarioError):
        loads_scenario(src[:pos] + junk + src[pos:], file="f.toml")
