"""Scenario TOML loading and validation: every error names file, key and (where known) line."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from toml_text import toml_value

from harness.scenario import ScenarioError, load_scenario, loads_scenario

ROOT = Path(__file__).resolve().parents[1]
PID_HOVER = ROOT / "scenarios" / "pid_hover.toml"

MINIMAL = """\
[scenario]
name = "mini"
duration_s = 20

[controller]
command = "fly pid --setpoint-alt 1.5"
"""


def err(source: str, file: str = "s.toml") -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        loads_scenario(source, file=file)
    return info.value


def test_pid_hover_loads():
    s = load_scenario(PID_HOVER)
    assert s.name == "pid_hover"
    assert s.duration_s == 90.0
    assert s.vehicle.clock == "lockstep"
    assert s.vehicle.physics_hz == 360 and s.vehicle.control_hz == 36
    assert s.controller.command == ("fly", "pid", "--setpoint-alt", "2.0")
    assert float(s.setpoints.alt_m[0]) == 2.0
    texts = [c.text for c in s.criteria]
    assert "rmse_alt_m < 0.05 over [30, 90]" in texts
    assert "not crashed" in texts
    assert len(s.sha256) == 64


def test_minimal_defaults_and_setpoint_from_command():
    s = loads_scenario(MINIMAL)
    assert s.seed == 0
    assert s.vehicle.aircraft == "smp_quad" and s.vehicle.clock == "lockstep"
    assert s.vehicle.physics_hz == 360.0 and s.vehicle.control_hz == 36.0
    assert float(s.setpoints.alt_m[0]) == 1.5
    assert s.events == () and s.criteria == ()


def test_command_as_list_and_criteria_as_strings():
    src = MINIMAL.replace(
        'command = "fly pid --setpoint-alt 1.5"',
        'command = ["fly", "pid", "--setpoint-alt", "1.5"]',
    )
    src = 'criteria = ["not crashed", "max_tilt_deg < 20"]\n' + src
    s = loads_scenario(src)
    assert s.controller.command[-1] == "1.5"
    assert [c.metric for c in s.criteria] == ["crashed", "max_tilt_deg"]


def test_missing_key_names_file_and_key():
    e = err(MINIMAL.replace("duration_s = 20\n", ""), file="scenarios/x.toml")
    assert e.file == "scenarios/x.toml" and e.key == "scenario"
    assert "duration_s" in str(e) and str(e).startswith("scenarios/x.toml:1:")
    e = err(MINIMAL.replace('command = "fly pid --setpoint-alt 1.5"', ""))
    assert e.key == "controller" and "command" in e.message and e.line == 5


def test_wrong_type_names_key_line_and_expectation():
    e = err(MINIMAL.replace("duration_s = 20", 'duration_s = "long"'))
    assert e.key == "scenario.duration_s"
    assert e.line == 3
    assert "expected a number > 0" in e.message and "'long' (string)" in e.message


def test_out_of_range():
    e = err(MINIMAL.replace("duration_s = 20", "duration_s = -1"))
    assert e.key == "scenario.duration_s" and "> 0" in e.message
    e = err(MINIMAL + "[vehicle]\nphysics_hz = 360\ncontrol_hz = 50\n")
    assert e.key == "vehicle.control_hz" and "integer multiple" in e.message and e.line == 9


def test_unknown_keys_are_errors():
    e = err(MINIMAL + '[vehicle]\nclock = "lockstep"\nwnd = 3\n')
    assert e.key == "vehicle.wnd" and e.line == 9
    assert "unknown key" in e.message and "clock" in e.message
    e = err(MINIMAL + "[extras]\nx = 1\n")
    assert e.key == "extras" and e.line == 7
    e = err("seed = 3\n" + MINIMAL)
    assert e.key == "seed" and "[scenario]" in e.message and e.line == 1


def test_bad_toml_reports_line_and_column():
    e = err(MINIMAL.replace("duration_s = 20", "duration_s = = 20"), file="bad.toml")
    assert e.file == "bad.toml" and e.line == 3 and e.column is not None
    assert "invalid TOML" in e.message
    assert str(e).startswith("bad.toml:3:")


def test_bad_choice_and_clock_speed():
    e = err(MINIMAL + '[vehicle]\nclock = "fast"\n')
    assert e.key == "vehicle.clock" and "'lockstep'" in e.message
    e = err(MINIMAL + "[vehicle]\nspeed = 2\n")
    assert e.key == "vehicle.speed" and "realtime" in e.message
    assert loads_scenario(MINIMAL + '[vehicle]\nclock = "realtime"\nspeed = 2\n').vehicle.speed == 2


def test_vehicle_params_and_noise_free():
    s = loads_scenario(MINIMAL + "[vehicle]\nnoise_free = true\nparams = { COM_OBL_RC_ACT = 4 }\n")
    assert s.vehicle.noise_free and s.vehicle.params == {"COM_OBL_RC_ACT": 4.0}
    e = err(MINIMAL + "[vehicle]\nparams = { com_x = 4 }\n")
    assert e.key == "vehicle.params.com_x"
    e = err(MINIMAL + "[vehicle]\nnoise_free = 1\n")
    assert e.key == "vehicle.noise_free"


def test_runner_owned_controller_flags_rejected():
    e = err(MINIMAL.replace("--setpoint-alt 1.5", "--setpoint-alt 1.5 --connect udpin://x:1"))
    assert e.key == "controller.command" and "--connect" in e.message


def test_setpoints_schedule():
    src = MINIMAL.replace("fly pid --setpoint-alt 1.5", "fly pid")
    src += "[[setpoints]]\nt_s = 0\nalt_m = 1\n[[setpoints]]\nt_s = 10\nalt_m = 2\nnorth_m = 1\n"
    e = err(src)
    assert e.key == "controller.schedule_flag"
    s = loads_scenario(
        src.replace(
            'command = "fly pid"', 'command = "fly pid"\nschedule_flag = "--setpoint-schedule"'
        )
    )
    alt, north, east = s.setpoints.at([0.0, 9.99, 10.0, 15.0])
    assert list(alt) == [1, 1, 2, 2] and list(north) == [0, 0, 1, 1] and list(east) == [0] * 4


def test_setpoints_errors():
    base = MINIMAL.replace("fly pid --setpoint-alt 1.5", "fly pid")
    e = err(base + "[[setpoints]]\nt_s = 1\nalt_m = 1\n")
    assert e.key == "setpoints[0].t_s" and e.line == 8
    e = err(base + "[[setpoints]]\nt_s = 0\n")
    assert e.key == "setpoints[0]" and "alt_m" in e.message
    e = err(base + "[[setpoints]]\nt_s = 0\nalt_m = 1\n[[setpoints]]\nt_s = 0\nalt_m = 1\n")
    assert e.key == "setpoints[1].t_s" and e.line == 11
    e = err(MINIMAL + "[[setpoints]]\nt_s = 0\nalt_m = 2\n")
    assert e.key == "setpoints[0].alt_m" and "--setpoint-alt" in e.message
    e = err(base)
    assert e.key == "setpoints"


def test_events_timeline():
    src = MINIMAL + (
        '[[events]]\nt_s = 5\nduration_s = 2\ntype = "marker"\nparams = { label = "gust" }\n'
        '[[events]]\nt_s = 8\ntype = "controller_kill"\n'
        '[[criteria]]\nexpr = "settling_time_s < 3 over [events[0].end, end]"\n'
    )
    s = loads_scenario(src)
    assert [(e.type, e.t_s, e.end_s) for e in s.events] == [
        ("marker", 5, 7),
        ("controller_kill", 8, 8),
    ]
    assert s.events[1].params == {"signal": "KILL"}
    assert s.criteria[0].window == (7.0, 20.0)


@pytest.mark.parametrize(
    ("event", "key", "words"),
    [
        ('t_s = 1\ntype = "tornado"', "events[0].type", "unknown event type 'tornado'"),
        ('t_s = 1\ntype = "marker"\ncolour = 1', "events[0].colour", "unknown key"),
        ('t_s = 30\ntype = "marker"', "events[0].t_s", "<= 20"),
        ('t_s = 1\nduration_s = 30\ntype = "marker"', "events[0].duration_s", "after the run"),
        ('t_s = 5\nuntil_s = 4\ntype = "marker"', "events[0].until_s", "> 5"),
        ('t_s = 1\nduration_s = 1\nuntil_s = 2\ntype = "marker"', "events[0].until_s", "either"),
        ('t_s = 1\nduration_s = 1\ntype = "controller_kill"', "events[0]", "instantaneous"),
        ('t_s = 1\ntype = "controller_stop"', "events[0]", "needs duration_s"),
        (
            't_s = 1\ntype = "controller_kill"\nparams = { signal = "HUP" }',
            "events[0].params.signal",
            "'KILL'",
        ),
        ('type = "marker"', "events[0]", "t_s"),
    ],
)
def test_event_errors(event, key, words):
    e = err(MINIMAL + "[[events]]\n" + event + "\n")
    assert e.key == key
    assert words in e.message
    assert e.line is not None and e.line >= 7


def test_overlapping_controller_events():
    src = MINIMAL + (
        '[[events]]\nt_s = 2\nduration_s = 4\ntype = "controller_stop"\n'
        '[[events]]\nt_s = 3\ntype = "controller_kill"\n'
    )
    e = err(src)
    assert e.key == "events[1]" and "overlaps events[0]" in e.message


def test_criteria_errors_name_index_and_line():
    src = MINIMAL + '[[criteria]]\nexpr = "not crashed"\n[[criteria]]\nexpr = "rmse_alt < 1"\n'
    e = err(src)
    assert e.key == "criteria[1].expr" and e.line == 10 and "unknown metric 'rmse_alt'" in e.message
    e = err('criteria = ["not crashed",\n  "rmse_alt_m < 1 over [0, 99]"]\n' + MINIMAL)
    assert e.key == "criteria[1]" and e.line == 2 and "inside the run" in e.message
    e = err(MINIMAL + "[[criteria]]\nexpr = 3\n")
    assert e.key == "criteria[0].expr" and "string" in e.message


def test_unreadable_and_non_utf8(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "nope.toml")
    assert "nope.toml" in str(info.value)
    bad = tmp_path / "bin.toml"
    bad.write_bytes(b"\xff\xfe[scenario]")
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    assert "UTF-8" in str(info.value)


def test_error_is_one_line():
    e = err(MINIMAL.replace("duration_s = 20", "duration_s = [\n1,\n2]"))
    assert "\n" not in str(e)


# ------------------------------------------------------------------------------ fuzzing

_toml_scalars = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True),
    st.booleans(),
    st.text(max_size=20),
)
_values = st.recursive(
    _toml_scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(max_size=300))
def test_fuzz_arbitrary_text_only_raises_scenario_error(text):
    try:
        loads_scenario(text)
    except ScenarioError as exc:
        assert "\n" not in str(exc)


_SECTIONS = ["scenario", "vehicle", "controller", "setpoints", "events", "criteria"]
_KEYS = [
    "name",
    "duration_s",
    "seed",
    "command",
    "t_s",
    "alt_m",
    "type",
    "params",
    "expr",
    "clock",
    "physics_hz",
    "control_hz",
    "until_s",
    "label",
    "speed",
    "x",
]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.tuples(
            st.sampled_from(_SECTIONS),
            st.booleans(),
            st.lists(st.tuples(st.sampled_from(_KEYS), _values), max_size=5),
        ),
        max_size=6,
    ),
    st.sampled_from(["", MINIMAL]),
)
def test_fuzz_structured_documents_only_raise_scenario_error(sections, prefix):
    lines = [prefix]
    for name, is_array, items in sections:
        lines.append(f"[[{name}]]" if is_array else f"[{name}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in items]
    try:
        loads_scenario("\n".join(lines))
    except ScenarioError as exc:
        assert exc.file and "\n" not in str(exc)


@settings(max_examples=200, deadline=None)
@given(
    st.text(
        alphabet=st.sampled_from(list("abcdefmrst_ <>=!()[],.+-0123456789 overendnot")), max_size=60
    )
)
def test_fuzz_criteria_only_raise_scenario_error(expr):
    src = MINIMAL + f"[[criteria]]\nexpr = {toml_value(expr)}\n"
    try:
        loads_scenario(src)
    except ScenarioError as exc:
        assert exc.key == "criteria[0].expr"
