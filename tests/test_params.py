"""ParameterTable: PX4 names, types, bounds, callbacks, bytewise wire encoding."""

import math

import pytest

from harness.autopilot.params import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParamError,
    ParameterTable,
    ParamSpec,
    decode_wire,
    encode_wire,
)


def test_px4_defaults_present_and_typed():
    p = ParameterTable.px4_defaults()
    assert p["COM_OF_LOSS_T"] == 1.0
    assert p["COM_DISARM_PRFLT"] == 10.0
    assert p["SYS_FAILURE_EN"] == 0
    assert p["MAV_SYS_ID"] == 1
    assert p.spec("COM_OBL_RC_ACT").param_type == MAV_PARAM_TYPE_INT32
    assert p.spec("MPC_LAND_SPEED").param_type == MAV_PARAM_TYPE_REAL32
    for name in (
        "SIM_BARO_RND",
        "SIM_GPS_NOISE",
        "SIM_ACC_RND",
        "SIM_GYR_RND",
        "SIM_WIND_N",
        "SIM_WIND_E",
        "SIM_WIND_D",
        "MPC_THR_HOVER",
        "COM_DISARM_LAND",
        "NAV_DLL_ACT",
    ):
        assert name in p
    assert all(len(n) <= 16 for n in p)
    assert len(set(p.names())) == len(p)


def test_set_validates_range_type_and_finiteness():
    p = ParameterTable.px4_defaults()
    assert p.set("COM_OF_LOSS_T", 2.5) == 2.5
    with pytest.raises(ParamError, match="outside"):
        p.set("COM_OF_LOSS_T", -1.0)
    with pytest.raises(ParamError, match="finite"):
        p.set("COM_OF_LOSS_T", math.nan)
    with pytest.raises(ParamError, match="integer"):
        p.set("COM_OBL_RC_ACT", 1.5)
    with pytest.raises(ParamError, match="unknown"):
        p.set("NO_SUCH_PARAM", 1.0)
    assert p["COM_OF_LOSS_T"] == 2.5  # failed sets leave the value alone


def test_callbacks_exact_prefix_and_all():
    p = ParameterTable.px4_defaults()
    seen = []
    p.on_change("SIM_WIND_N", lambda n, v: seen.append(("exact", n, v)))
    p.on_change("SIM_*", lambda n, v: seen.append(("prefix", n, v)))
    p.on_change(None, lambda n, v: seen.append(("all", n, v)))
    p.set("SIM_WIND_N", 3.0)
    p.set("SIM_WIND_N", 3.0)  # unchanged: no callback
    p.set("COM_OF_LOSS_T", 0.5)
    assert seen == [
        ("exact", "SIM_WIND_N", 3.0),
        ("prefix", "SIM_WIND_N", 3.0),
        ("all", "SIM_WIND_N", 3.0),
        ("all", "COM_OF_LOSS_T", 0.5),
    ]
    with pytest.raises(ParamError):
        p.on_change("NOPE", lambda n, v: None)


def test_index_and_name_lookup():
    p = ParameterTable.px4_defaults()
    for i, name in enumerate(p):
        assert p.name_at(i) == name
        assert p.index_of(name) == i
    with pytest.raises(ParamError):
        p.name_at(len(p))


@pytest.mark.parametrize("value", [0, 1, 7, 4001, -1, 2**31 - 1])
def test_int32_bytewise_round_trip(value):
    wire = encode_wire(MAV_PARAM_TYPE_INT32, value)
    assert decode_wire(MAV_PARAM_TYPE_INT32, wire) == value


def test_bad_spec_rejected():
    with pytest.raises(ValueError):
        ParameterTable([ParamSpec("A_VERY_LONG_PARAM_NAME", MAV_PARAM_TYPE_REAL32, 0, 0, 1)])
    with pytest.raises(ValueError):
        ParameterTable([ParamSpec("X", MAV_PARAM_TYPE_REAL32, 5, 0, 1)])
