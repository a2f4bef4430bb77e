"""Each vehicle-executed injection shows its effect: in-process vehicle, no controller process.

A small pilot plugin flies the vehicle instead of ``fly pid``: level attitude, thrust from a
vertical PD on ground truth (so nothing corrects lateral effects). A capture plugin after the
event engine records what the autopilot publishes (estimate, sensor readings) next to truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.clock import ClockConfig, ClockMode
from harness.dynamics.state import InnerLoopCommand, YawMode
from harness.events.engine import EventEngine
from harness.scenario import loads_scenario
from harness.scenario.metrics import read_csv_columns
from harness.sensors import SensorSuiteConfig
from harness.vehicle import SimulatedVehicle, VehicleConfig, VehiclePlugin

HEADER = """
[scenario]
name = "t"
duration_s = {duration}
[controller]
command = "fly pid --setpoint-alt 2"
"""


class Pilot(VehiclePlugin):
    """Level attitude, thrust = hover + PD on the true height (ground truth, not the estimate)."""

    def __init__(self, alt_m: float = 2.0) -> None:
        self.alt_m = alt_m
        self.truth = None

    def on_tick_start(self, now_s, truth):
        self.truth = truth

    def filter_command(self, now_s, command):
        s = self.truth
        h, vz = -float(s.pos_ned_m[2]), -float(s.vel_ned_mps[2])
        thrust = min(max(0.627 + 0.08 * (self.alt_m - h) - 0.08 * vz, 0.5), 0.8)
        return InnerLoopCommand(thrust_norm=thrust, yaw_mode=YawMode.ANGLE)


class Capture(VehiclePlugin):
    def __init__(self) -> None:
        self.rows: list[dict] = []
        self._row: dict = {}

    def on_tick_start(self, now_s, truth):
        self._row = {"t": now_s, "truth": truth}

    def filter_readings(self, now_s, readings):
        self._row["readings"] = readings
        return readings

    def filter_estimate(self, now_s, estimate):
        self._row["estimate"] = estimate
        return estimate

    def filter_command(self, now_s, command):
        self._row["command"] = command
        self.rows.append(self._row)
        return command


def fly(tmp_path, events_toml: str, duration_s: float, seed: int = 0, noise_free: bool = True,
        pilot: bool = True, params: dict | None = None):  # fmt: skip
    sc = loads_scenario(HEADER.format(duration=duration_s) + events_toml)
    capture = Capture()
    plugins = ([Pilot()] if pilot else []) + [EventEngine(sc.events, seed=seed), capture]
    cfg = VehicleConfig(
        clock=ClockConfig(mode=ClockMode.REALTIME, speed=0.0),
        sensors=SensorSuiteConfig.noise_free() if noise_free else SensorSuiteConfig(),
        links=("udpout://127.0.0.1:9",),
        seed=seed,
        duration_s=duration_s,
        truth_csv=tmp_path / "truth.csv",
        params=params or {},
        plugins=tuple(plugins),
    )
    vehicle = SimulatedVehicle(cfg)
    vehicle.run()
    return capture.rows, read_csv_columns(tmp_path / "truth.csv"), vehicle


def _window(rows, t0, t1):
    return [r for r in rows if t0 <= r["t"] < t1]


def _marks(truth) -> list[tuple[float, str]]:
    return [(float(t), str(e)) for t, e in zip(truth["time_s"], truth["event"], strict=True)
            if str(e) not in ("", "nan")]  # fmt: skip


# ---------------------------------------------------------------------------------------------
# sensor faults


@pytest.mark.parametrize("distribution", ["gaussian", "uniform"])
def test_altitude_noise_std_matches_sigma(tmp_path, distribution):
    rows, truth, _ = fly(tmp_path, f"""
[[events]]
t_s = 2.0
until_s = 30.0
type = "sensor_noise"
params = {{ channel = "alt", std = 0.2, distribution = "{distribution}" }}
label = "noise"
""", 30.0, params={"SIM_BARO_RND": 0.0})  # fmt: skip
    w = _window(rows, 2.0, 30.0)
    est = np.array([-r["estimate"].pos_ned_m[2] + r["truth"].pos_ned_m[2] for r in w])
    baro = np.array([r["readings"].baro.alt_m + r["truth"].pos_ned_m[2] for r in w
                     if r["readings"].baro is not None])  # fmt: skip
    rng = [r["readings"].rangefinder for r in w if r["readings"].rangefinder is not None]
    assert est.size > 900
    assert np.std(est) == pytest.approx(0.2, rel=0.08)
    assert abs(np.mean(est)) < 0.03
    assert np.std(baro) == pytest.approx(0.2, rel=0.15)
    clean = [r for r in _window(rows, 0.5, 2.0)]
    assert all(r["estimate"].pos_ned_m[2] == r["truth"].pos_ned_m[2] for r in clean)
    assert len(rng) > 50
    if distribution == "uniform":
        assert np.max(np.abs(est)) <= 0.2 * math.sqrt(3) + 1e-9
    marks = _marks(truth)
    assert marks[0][1] == "noise:start" and abs(marks[0][0] - 2.0) < 0.03
    assert marks[-1][1] == "noise:end"


@pytest.mark.parametrize(
    ("fault", "params", "check"),
    [
        ("sensor_bias", "bias = 0.5", lambda d, m, t: np.allclose(d, 0.5)),
        ("sensor_drift", "rate_per_s = 0.1", lambda d, m, t: np.allclose(d, 0.1 * (t - 2.0))),
        ("sensor_stuck", "value = 7.0", lambda d, m, t: np.allclose(m, 7.0)),
        ("sensor_freeze", "", lambda d, m, t: np.ptp(m) == 0 and np.ptp(d) > 0.1),
        ("sensor_clamp", "max = 0.5", lambda d, m, t: m.max() <= 0.5 and np.ptp(d) > 0.1),
        ("sensor_scale", "gain = 2.0", lambda d, m, t: np.allclose(m, 2 * (m - d))),
        ("sensor_spikes", "magnitude = 3.0, probability = 0.2",
         lambda d, m, t: 0.12 < np.mean(np.abs(d) > 2.9) < 0.28),
        ("sensor_delay", "delay_s = 0.5", None),
    ],
)  # fmt: skip
def test_estimate_altitude_faults(tmp_path, fault, params, check):
    rows, _, _ = fly(tmp_path, f"""
[[events]]
t_s = 2.0
until_s = 6.0
type = "{fault}"
params = {{ channel = "estimate.alt"{', ' + params if params else ''} }}
""", 7.0)  # fmt: skip
    w = _window(rows, 2.0, 6.0)
    t = np.array([r["t"] for r in w])
    meas = np.array([-r["estimate"].pos_ned_m[2] for r in w])
    true = np.array([-r["truth"].pos_ned_m[2] for r in w])
    d = meas - true
    if fault == "sensor_delay":
        # the value reported at t is the one measured at t - 0.5 s
        idx = {round(x, 4): h for x, h in zip(t, true, strict=True)}
        late = [(m, idx.get(round(x - 0.5, 4))) for x, m in zip(t, meas, strict=True) if x > 2.6]
        assert all(abs(m - h) < 1e-9 for m, h in late if h is not None) and len(late) > 100
    else:
        assert check(d, meas, t), (d[:5], meas[:5])
    after = _window(rows, 6.0, 7.0)
    assert all(r["estimate"].pos_ned_m[2] == r["truth"].pos_ned_m[2] for r in after)


def test_rangefinder_dropout_and_baro_channel(tmp_path):
    rows, _, _ = fly(tmp_path, """
[[events]]
t_s = 2.0
until_s = 4.0
type = "sensor_dropout"
params = { channel = "rangefinder.distance" }
[[events]]
t_s = 2.0
until_s = 4.0
type = "sensor_bias"
params = { channel = "baro.alt", bias = -3.0 }
""", 5.0, params={"SIM_BARO_RND": 0.0})  # fmt: skip
    during = _window(rows, 2.0, 4.0)
    assert all(r["readings"].rangefinder is None for r in during)
    assert sum(r["readings"].rangefinder is not None for r in _window(rows, 4.0, 5.0)) >= 8
    for r in during:
        if r["readings"].baro is not None:
            assert r["readings"].baro.alt_m + r["truth"].pos_ned_m[2] == pytest.approx(
                -3.0, abs=0.1
            )
    # the estimate is untouched by raw-sensor faults
    assert all(r["estimate"].pos_ned_m[2] == r["truth"].pos_ned_m[2] for r in during)


def test_setpoint_offset_shifts_what_the_controller_sees(tmp_path):
    rows, _, _ = fly(tmp_path, """
[[events]]
t_s = 2.0
until_s = 4.0
type = "setpoint_offset"
params = { alt_m = 0.5, east_m = -1.0 }
""", 5.0)  # fmt: skip
    for r in _window(rows, 2.0, 4.0):
        e, s = r["estimate"], r["truth"]
        assert e.pos_ned_m[2] - s.pos_ned_m[2] == pytest.approx(0.5)
        assert e.pos_ned_m[1] - s.pos_ned_m[1] == pytest.approx(1.0)


# ---------------------------------------------------------------------------------------------
# forces, atmosphere, actuators


def _lateral_speed(rows, t0, t1):
    w = _window(rows, t0, t1)
    return max(math.hypot(r["truth"].vel_ned_mps[0], r["truth"].vel_ned_mps[1]) for r in w)


def test_motor_at_70_percent_tilts_the_vehicle_without_a_controller(tmp_path):
    rows, _, _ = fly(tmp_path, """
[[events]]
t_s = 6.0
type = "motor_fault"
params = { motor = 1, thrust_scale = 0.7 }
label = "motor1 70%"
""", 10.0)  # fmt: skip

    def tilt(r):
        roll, pitch = r["truth"].euler_rad[:2]
        return math.degrees(math.acos(min(1.0, math.cos(roll) * math.cos(pitch))))

    before = max(tilt(r) for r in _window(rows, 4.0, 6.0))
    after = max(tilt(r) for r in _window(rows, 6.0, 10.0))
    assert before < 0.5
    assert after > 2.0, after
    assert _lateral_speed(rows, 6.0, 10.0) > 3 * _lateral_speed(rows, 4.0, 6.0) + 0.05


def test_wind_shifts_the_vehicle(tmp_path):
    rows, _, v = fly(tmp_path, """
[[events]]
t_s = 4.0
until_s = 9.0
type = "wind"
params = { speed_mps = 6.0, from_deg = 0.0 }
""", 10.0)  # fmt: skip
    vn_end = float(_window(rows, 8.9, 9.0)[0]["truth"].vel_ned_mps[0])
    assert vn_end < -0.5  # blown south (wind from the north)
    assert _lateral_speed(rows, 3.0, 4.0) < 0.05
    assert v.fdm.get_property("atmosphere/wind-north-fps") == 0.0  # restored at the end


def test_push_and_impulse_move_the_vehicle(tmp_path):
    rows, truth, _ = fly(tmp_path, """
[[events]]
t_s = 4.0
duration_s = 1.0
type = "push"
params = { force_n = 3.0, direction = "east" }
[[events]]
t_s = 7.0
type = "impulse"
params = { impulse_ns = 1.4, azimuth_deg = 0.0 }
label = "kick north"
""", 9.0)  # fmt: skip
    ve = float(_window(rows, 5.0, 5.03)[0]["truth"].vel_ned_mps[1])
    assert 1.2 < ve < 2.3  # F t / m = 3 N x 1 s / 1.4 kg = 2.1 m/s minus drag
    dvn = (float(_window(rows, 7.2, 7.23)[0]["truth"].vel_ned_mps[0])
           - float(_window(rows, 6.9, 6.93)[0]["truth"].vel_ned_mps[0]))  # fmt: skip
    assert 0.6 < dvn < 1.1  # J / m = 1.0 m/s
    assert "kick north" in [m for _, m in _marks(truth)]


def test_gust_payload_turbulence_thrust_clamp(tmp_path):
    rows, truth, v = fly(tmp_path, """
[[events]]
t_s = 2.0
duration_s = 2.0
type = "gust"
params = { magnitude_mps = 5.0, direction = "west", rise_s = 0.5, decay_s = 0.5 }
[[events]]
t_s = 5.0
until_s = 7.0
type = "payload"
params = { mass_kg = 0.5 }
[[events]]
t_s = 7.5
until_s = 8.5
type = "thrust_clamp"
params = { max_norm = 0.55 }
""", 9.0)  # fmt: skip
    ve = min(float(r["truth"].vel_ned_mps[1]) for r in _window(rows, 2.0, 5.0))
    assert ve < -0.3
    t = truth["time_s"]
    thrust = truth["thrust_cmd_norm"]
    assert np.all(thrust[(t >= 7.5 - 1e-6) & (t < 8.5 - 1e-6)] <= 0.55)
    assert np.mean(thrust[(t >= 6.0) & (t < 7.0)]) > np.mean(thrust[(t >= 3.5) & (t < 4.5)]) + 0.01
    assert v.fdm.mass_kg == pytest.approx(1.4, abs=0.05)  # payload dropped at the end


def test_turbulence_moves_a_vehicle_in_wind(tmp_path):
    base = """
[[events]]
t_s = 1.0
type = "wind"
params = { speed_mps = 5.0 }
"""
    turb = (
        base
        + """
[[events]]
t_s = 3.0
until_s = 12.0
type = "turbulence"
params = { model = "milspec", wind_20ft_mps = 15.0, severity = 6 }
"""
    )
    calm, _, _ = fly(tmp_path, base, 12.0)
    rough, _, _ = fly(tmp_path, turb, 12.0)
    rough2, _, _ = fly(tmp_path, turb, 12.0)

    def accel_std(rows):
        return np.std([r["truth"].accel_ned_mps2[1] for r in _window(rows, 4.0, 12.0)])

    assert accel_std(rough) > 2 * accel_std(calm)
    # JSBSim's turbulence generator is seeded from the scenario seed: repeatable
    assert [r["truth"].pos_ned_m.tolist() for r in rough] == [
        r["truth"].pos_ned_m.tolist() for r in rough2
    ]


# ---------------------------------------------------------------------------------------------
# determinism, SIM_* parameters


def test_events_are_deterministic_under_the_seed(tmp_path):
    events = """
[[events]]
t_s = 1.0
until_s = 5.0
type = "sensor_noise"
params = { channel = "alt", std = 0.1 }
[[events]]
t_s = 1.0
until_s = 5.0
type = "sensor_spikes"
params = { channel = "imu.accel_z", magnitude = 2.0 }
"""
    a, _, _ = fly(tmp_path, events, 5.0, seed=4, noise_free=False)
    b, _, _ = fly(tmp_path, events, 5.0, seed=4, noise_free=False)
    c, _, _ = fly(tmp_path, events, 5.0, seed=5, noise_free=False)

    def trace(rows):
        return [(r["estimate"].pos_ned_m[2], r["readings"].imu.accel_frd_mps2[2]) for r in rows]

    assert trace(a) == trace(b)
    assert trace(a) != trace(c)


def test_sim_parameters_set_wind_motors_payload(tmp_path):
    sim = {"SIM_WIND_E": 3.0, "SIM_PAYLOAD_KG": 0.2, "SIM_ENGINE_FAIL": 2, "SIM_ENGINE_MUL": 0.5}
    _, _, v = fly(tmp_path, "", 3.0, params=sim)
    fps = 1 / 0.3048
    assert v.fdm.get_property("atmosphere/wind-east-fps") == pytest.approx(3.0 * fps)
    assert v.fdm.mass_kg == pytest.approx(1.6, abs=0.05)
    assert v.fdm.get_property("fcs/smp/motor-gain-2") == pytest.approx(0.5)
    v.params.set("SIM_WIND_E", 0.0)
    v.params.set("SIM_ENGINE_FAIL", 0)
    assert v.fdm.get_property("atmosphere/wind-east-fps") == 0.0
    assert v.fdm.get_property("fcs/smp/motor-gain-2") == pytest.approx(1.0)


def test_an_interval_restores_what_a_lasting_event_set(tmp_path):
    _, _, v = fly(tmp_path, """
[[events]]
t_s = 1.0
type = "wind"
params = { speed_mps = 2.0, from_deg = 90.0 }
[[events]]
t_s = 2.0
duration_s = 1.0
type = "wind"
params = { speed_mps = 8.0 }
[[events]]
t_s = 1.0
type = "motor_fault"
params = { motor = 3, thrust_scale = 0.5 }
[[events]]
t_s = 2.0
duration_s = 1.0
type = "motor_fault"
params = { motor = 3, thrust_scale = 0.0 }
""", 4.0)  # fmt: skip
    assert v.fdm.get_property("atmosphere/wind-east-fps") == pytest.approx(-2.0 / 0.3048)
    assert v.fdm.get_property("fcs/smp/motor-gain-3") == pytest.approx(0.5)
