"""Failure injection with visible effects (issue 20, item 4): each failure changes what the
vehicle publishes (read back from the run's .tlog with pymavlink), the autopilot's estimate, the
physics in truth.csv, and triggers its failsafe.

The vehicle runs in this process on the real JSBSim model and flies by itself: a script plugin
arms it and commands a take-off through the commander (as MAV_CMD_COMPONENT_ARM_DISARM and
MAV_CMD_NAV_TAKEOFF would), so the position-controlled HOLD flies on the estimate the failures
degrade. Failures go in through the engine's MAV_CMD_INJECT_FAILURE handler or the scenario
timeline.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from harness.clock import ClockConfig, ClockMode
from harness.events.engine import EventEngine
from harness.scenario import loads_scenario
from harness.scenario.metrics import mode_names, read_csv_columns
from harness.sensors import SensorSuiteConfig
from harness.vehicle import SimulatedVehicle, VehicleConfig, VehiclePlugin

NAN = math.nan
S_MAG, S_GPS, S_BATTERY = 4, 32, 0x2000000
PX4_LAND = (4 << 16) | (6 << 24)
PX4_RTL = (4 << 16) | (5 << 24)
HEADER = (
    '[scenario]\nname = "t"\nduration_s = {d}\n[controller]\ncommand = "fly pid --setpoint-alt 2"\n'
)


class Script(VehiclePlugin):
    """Runs ``steps`` (time, f(vehicle, now_s)) and records truth and estimate every tick."""

    def __init__(self, steps) -> None:
        self.steps = sorted(steps, key=lambda s: s[0])
        self.rows: list[tuple[float, object, object]] = []
        self._truth = None

    def on_tick_start(self, now_s, truth):
        self._truth = truth
        while self.steps and self.steps[0][0] <= now_s + 1e-9:
            self.steps.pop(0)[1](self.vehicle, now_s)

    def filter_estimate(self, now_s, estimate):
        self.rows.append((now_s, self._truth, estimate))
        return estimate


def command(cmd: int, *params: float):
    def run(v, now_s):
        p = [*params, *[NAN] * (7 - len(params))]
        assert v.commander.handle_command(now_s, cmd, p, v.fdm.state()) == 0, cmd

    return run


def inject(unit: int, failure: int, instance: int = 0):
    def run(v, now_s):
        assert v.plugins[0].inject_failure(unit, failure, instance) == 0

    return run


PX4_TAKEOFF = [(2.0, command(400, 1)), (2.1, command(22, NAN, 0, 0, NAN, NAN, NAN, NAN))]
AP_TAKEOFF = [(2.5, command(176, 1, 4, 0, 0, 0, 0, 0)), (2.6, command(400, 1, 0, 0, 0, 0, 0, 0)),
              (2.7, command(22, 0, 0, 0, 0, 0, 0, 2.5))]  # fmt: skip


class Flight:
    """One in-process flight: the script's rows, truth.csv's columns and marks, the tlog."""

    def __init__(self, tmp_path: Path, steps, duration_s: float, params=None, flavor="px4",
                 events: str = "", seed: int = 1, noise_free: bool = False) -> None:  # fmt: skip
        sc = loads_scenario(HEADER.format(d=duration_s) + events)
        self.script = Script((AP_TAKEOFF if flavor == "ardupilot" else PX4_TAKEOFF) + steps)
        cfg = VehicleConfig(
            clock=ClockConfig(mode=ClockMode.REALTIME, speed=0.0),
            sensors=SensorSuiteConfig.noise_free() if noise_free else SensorSuiteConfig(),
            links=("udpout://127.0.0.1:9",),
            seed=seed,
            duration_s=duration_s,
            truth_csv=tmp_path / "truth.csv",
            tlog=tmp_path / "vehicle.tlog",
            params=params or {},
            flavor=flavor,
            plugins=(EventEngine(sc.events, seed=seed), self.script),
        )
        self.vehicle = SimulatedVehicle(cfg)
        self.vehicle.run()
        self.truth = read_csv_columns(tmp_path / "truth.csv")
        self.modes = mode_names(self.truth["mode"])
        self.marks = [(float(t), m) for t, e in zip(self.truth["time_s"], self.truth["event"],
                                                    strict=True)
                      if str(e) not in ("", "nan") for m in str(e).split("|")]  # fmt: skip
        self.msgs = _read_tlog(tmp_path / "vehicle.tlog")

    def mark_time(self, text: str) -> float:
        return next(t for t, m in self.marks if m == text)

    def rows(self, t0: float, t1: float):
        return [r for r in self.script.rows if t0 <= r[0] < t1]

    def sent(self, mtype: str, t0: float = 0.0, t1: float = math.inf):
        return [m for t, m in self.msgs if m.get_type() == mtype and t0 <= t < t1]

    def mode_at(self, t_s: float) -> str:
        return str(self.modes[np.searchsorted(self.truth["time_s"], t_s)])


def _read_tlog(path: Path) -> list[tuple[float, object]]:
    """(sim time, message) of every frame the vehicle sent (system 1)."""
    log = mavutil.mavlink_connection(str(path), dialect="common")
    out = []
    while (m := log.recv_match()) is not None:
        if m.get_srcSystem() == 1 and m.get_type() != "BAD_DATA":
            out.append((m._timestamp, m))
    return out


def _xy_error(row) -> float:
    _, truth, est = row
    return math.hypot(*(est.pos_ned_m[:2] - truth.pos_ned_m[:2]))


# ---------------------------------------------------------------------------------------------
# GPS


def test_gps_off_dead_reckons_then_descends_and_recovers(tmp_path):
    f = Flight(tmp_path, [(15.0, inject(4, 1)), (30.0, inject(4, 0))], 34.0)
    # the estimate dead-reckons for EKF2_NOAID_TOUT (5 s), then the position is invalid
    assert max(_xy_error(r) for r in f.rows(14.0, 15.0)) < 0.1
    drift = [_xy_error(r) for r in f.rows(19.5, 20.0)]
    assert 0.05 < max(drift) < 3.0, drift
    assert f.mark_time("inject:gps:off") == pytest.approx(15.0, abs=0.03)
    assert f.mark_time("estimate:xy_invalid") == pytest.approx(20.0, abs=0.03)
    # position loss in HOLD: Descend (AUTO.LAND), level, on the held estimate; lands, disarms
    assert f.mode_at(19.9) == "HOLD" and f.mode_at(20.1) == "LAND"
    assert f.mark_time("failsafe:descend") == pytest.approx(20.0, abs=0.03)
    held = {tuple(np.round(r[2].pos_ned_m[:2], 9)) for r in f.rows(20.1, 30.0)}
    assert len(held) == 1  # EKF2's fake position: the estimate holds where it was
    t = f.truth["time_s"]
    assert f.truth["on_ground"][(t > 27) & (t < 30)].all()
    assert not f.truth["armed"][(t > 28) & (t < 30)].any()
    assert not f.truth["crashed"].any()
    # what a ground station sees
    fixes = f.sent("GPS_RAW_INT", 0.0, 15.0)
    assert fixes and all(m.fix_type == 3 and m.satellites_visible == 12 for m in fixes)
    lost = f.sent("GPS_RAW_INT", 16.1, 30.0)
    assert lost and all(m.fix_type == 0 and m.satellites_visible == 0 for m in lost)
    health = [(m.onboard_control_sensors_health & S_GPS) for m in f.sent("SYS_STATUS", 17.1, 30)]
    assert health and not any(health)
    assert all(m.onboard_control_sensors_health & S_GPS for m in f.sent("SYS_STATUS", 1, 15))
    assert f.sent("GLOBAL_POSITION_INT", 15.0, 19.9)  # still valid while dead-reckoning
    assert not f.sent("GLOBAL_POSITION_INT", 20.1, 30.0)
    assert len(f.sent("LOCAL_POSITION_NED", 20.1, 30.0)) > 300  # the lockstep clock goes on
    assert any(m.custom_mode == PX4_LAND for m in f.sent("HEARTBEAT", 20.0, 21.0))
    texts = [m.text for m in f.sent("STATUSTEXT")]
    assert "Failsafe: no position estimate, descending" in texts
    # GPS back (ok): the estimate resets onto it, the global position is published again
    assert f.mark_time("estimate:xy_valid") == pytest.approx(30.0, abs=0.03)
    assert max(_xy_error(r) for r in f.rows(30.1, 34.0)) < 0.1
    assert f.sent("GLOBAL_POSITION_INT", 30.1, 34.0)
    assert all(m.fix_type == 3 for m in f.sent("GPS_RAW_INT", 30.2, 34.0))


def test_gps_wrong_is_rejected_then_reset_onto_and_hold_flies_the_jump(tmp_path):
    f = Flight(tmp_path, [(10.0, inject(4, 4))], 26.0)
    wrong = f.sent("GPS_RAW_INT", 10.2, 26.0)
    assert wrong and all(m.fix_type == 3 for m in wrong)
    # EKF2 rejects a 70 m jump at its gate, then resets onto the GPS after 7 s of rejections
    assert max(_xy_error(r) for r in f.rows(10.0, 16.9)) < 0.2
    assert f.mark_time("estimate:reset_to_gps") == pytest.approx(17.0, abs=0.15)
    row = f.rows(17.2, 17.25)[0]
    jump = row[2].pos_ned_m[:2] - row[1].pos_ned_m[:2]
    assert jump == pytest.approx([50.0, 50.0], abs=1.0)
    # HOLD keeps the (now wrong) estimate where it was: the vehicle really flies 70 m away
    _, truth_end, _ = f.rows(25.9, 26.0)[0]
    assert truth_end.pos_ned_m[:2] == pytest.approx([-50.0, -50.0], abs=3.0)


def test_gps_stuck_pins_the_estimate_while_the_vehicle_drifts(tmp_path):
    push = ('[[events]]\nt_s = 12.0\nduration_s = 1.5\ntype = "push"\n'
            'params = { force_n = 3.0, direction = "east" }\n')  # fmt: skip
    healthy = Flight(tmp_path, [], 30.0, events=push)
    stuck = Flight(tmp_path, [(10.0, inject(4, 2))], 30.0, events=push)
    fixes = stuck.sent("GPS_RAW_INT", 10.2, 30.0)
    assert len({(m.lat, m.lon) for m in fixes}) == 1  # the receiver repeats one fix
    assert abs(healthy.rows(29.9, 30.0)[0][1].pos_ned_m[1]) < 0.3  # HOLD brings it back
    # the estimate is pinned to the stuck fix: HOLD cannot close its loop, the vehicle drifts
    est_e = [r[2].pos_ned_m[1] for r in stuck.rows(18.0, 30.0)]
    truth_e = [r[1].pos_ned_m[1] for r in stuck.rows(18.0, 30.0)]
    assert np.ptp(est_e) < 0.2 and np.ptp(truth_e) > 0.8, (np.ptp(est_e), np.ptp(truth_e))


# ---------------------------------------------------------------------------------------------
# barometer, compass


def test_baro_wrong_is_reset_onto_and_the_vehicle_descends(tmp_path):
    f = Flight(tmp_path, [(10.0, inject(3, 4))], 22.0)
    assert f.mark_time("estimate:reset_to_baro") == pytest.approx(17.0, abs=0.2)
    _, truth, est = f.rows(17.3, 17.35)[0]
    assert -est.pos_ned_m[2] - (-truth.pos_ned_m[2]) == pytest.approx(20.0, abs=1.5)
    # HOLD believes it is 20 m too high: it flies down to the ground
    t = f.truth["time_s"]
    assert f.truth["alt_m"][(t > 15) & (t < 17)].min() > 2.0
    assert f.truth["alt_m"][(t > 20) & (t < 22)].max() < 0.5


def test_baro_off_height_from_gps_and_health(tmp_path):
    f = Flight(tmp_path, [(10.0, inject(3, 1))], 30.0)
    assert all(not (m.onboard_control_sensors_health & 8) for m in f.sent("SYS_STATUS", 11.1, 30))
    alt_err = [-r[2].pos_ned_m[2] + r[1].pos_ned_m[2] for r in f.rows(12.0, 30.0)]
    assert 0.01 < np.std(alt_err) < 0.5  # GPS height: noisier than the healthy estimate's
    t = f.truth["time_s"]
    assert np.abs(f.truth["alt_m"][(t > 12) & (t < 30)] - 2.5).max() < 1.0  # still holding


def test_compass_off_health_fields_and_heading_drift(tmp_path):
    f = Flight(tmp_path, [(10.0, inject(2, 1))], 30.0, seed=3, noise_free=True)
    assert all(m.onboard_control_sensors_health & S_MAG for m in f.sent("SYS_STATUS", 1, 10))
    assert not any(m.onboard_control_sensors_health & S_MAG for m in f.sent("SYS_STATUS", 10.1))
    imu = f.sent("HIGHRES_IMU", 10.1, 30.0)
    assert imu and all(m.fields_updated & 0x1C0 == 0 and m.xmag == 0.0 for m in imu)

    def yaw_err(t):
        _, truth, est = f.rows(t, t + 0.03)[0]
        return math.remainder(est.euler_rad[2] - truth.euler_rad[2], math.tau)

    drift10, drift20 = yaw_err(20.0) - yaw_err(10.0), yaw_err(30.0 - 0.03) - yaw_err(10.0)
    assert abs(drift20) > 1e-3  # the heading drifts at a constant (gyro-bias) rate
    assert drift20 == pytest.approx(2 * drift10, rel=0.01)


# ---------------------------------------------------------------------------------------------
# motors, battery


def test_motor_off_yaws_and_sinks(tmp_path):
    f = Flight(tmp_path, [(10.0, inject(101, 1, 1))], 14.0)
    t = f.truth["time_s"]
    after = (t > 10.0) & (t < 11.5)
    assert (f.truth["motor1_norm"][(t > 10.05) & (t < 14)] == 0.0).all()
    assert (f.truth["motor2_norm"][after] > 0.0).any()
    assert np.abs(f.truth["r_radps"][after]).max() > 2.0  # the lost torque spins it
    assert f.truth["alt_m"][after].min() < 1.0  # and it falls from 2.5 m
    assert np.abs(f.truth["r_radps"][(t > 8) & (t < 10)]).max() < 0.2
    assert f.mark_time("inject:motor1:off") == pytest.approx(10.0, abs=0.03)


def test_px4_battery_low_critical_emergency_return_then_land(tmp_path):
    events = '[[events]]\nt_s = 10.0\ntype = "battery"\nparams = { remaining_pct = 7.2 }\n'
    f = Flight(tmp_path, [], 70.0, params={"COM_LOW_BAT_ACT": 3}, events=events)
    t_low, t_crit = f.mark_time("battery:low"), f.mark_time("battery:critical")
    t_emerg = f.mark_time("battery:emergency")
    assert t_low == pytest.approx(10.0, abs=0.03) and 10.0 < t_crit < 15.0 < t_emerg < 60.0
    assert f.mode_at(t_crit - 0.1) == "HOLD" and f.mode_at(t_crit + 0.1) == "RTL"
    assert f.mode_at(t_emerg + 0.1) == "LAND"
    assert f.mark_time("failsafe:rtl") == t_crit and f.mark_time("failsafe:land") == t_emerg
    states = [m.charge_state for m in f.sent("BATTERY_STATUS")]
    assert states[0] == 1 and {2, 3, 4} <= set(states)
    assert all(m.battery_remaining <= 7 for m in f.sent("BATTERY_STATUS", 10.5))
    health = [bool(m.onboard_control_sensors_health & S_BATTERY) for m in f.sent("SYS_STATUS")]
    assert health[0] and not health[-1]
    texts = [m.text for m in f.sent("STATUSTEXT")]
    assert any(x.startswith("Low battery level!") for x in texts)
    assert "Failsafe: battery critical, returning" in texts


def test_px4_battery_failure_lands_with_com_low_bat_act_2(tmp_path):
    f = Flight(tmp_path, [(10.0, inject(100, 1))], 24.0, params={"COM_LOW_BAT_ACT": 2})
    assert f.mark_time("battery:emergency") == pytest.approx(10.0, abs=0.06)
    assert f.mode_at(10.2) == "LAND"
    assert all(m.battery_remaining == 0 for m in f.sent("BATTERY_STATUS", 10.1))
    t = f.truth["time_s"]
    assert f.truth["on_ground"][t > 20].all() and not f.truth["armed"][t > 22].any()


def test_ardupilot_low_voltage_and_gps_loss(tmp_path):
    """ArduCopter: SIM_BATT_VOLTAGE below BATT_LOW_VOLT for BATT_LOW_TIMER -> BATT_FS_LOW_ACT
    2 (RTL, mode 6); then GPS off (SIM_GPS_DISABLE) -> the EKF failsafe lands (mode 9)."""
    params = {"SIM_BATT_VOLTAGE": 10.0, "BATT_FS_LOW_ACT": 2}
    f = Flight(tmp_path, [(20.0, lambda v, now: v.params.set("SIM_GPS_DISABLE", 1))], 34.0,
               params=params, flavor="ardupilot")  # fmt: skip
    t_low = f.mark_time("battery:low")
    assert t_low == pytest.approx(2.6 + 10.0, abs=0.1)  # armed at 2.6 s + BATT_LOW_TIMER
    assert f.mode_at(t_low + 0.1) == "RTL"
    assert {m.custom_mode for m in f.sent("HEARTBEAT", t_low + 0.1, 20.0)} == {6}  # RTL
    assert f.mark_time("inject:gps:off") == pytest.approx(20.0, abs=0.03)
    assert f.mark_time("failsafe:descend") == pytest.approx(25.0, abs=0.05)
    assert f.mode_at(25.1) == "LAND"
    assert {m.custom_mode for m in f.sent("HEARTBEAT", 25.1, 34.0)} == {9}  # LAND
    texts = [m.text for m in f.sent("STATUSTEXT")]
    assert any(x.startswith("Battery 1 is low 9.") for x in texts) and "EKF Failsafe" in texts


# ---------------------------------------------------------------------------------------------
# from the scenario timeline; determinism


def test_failure_event_from_the_timeline_is_seeded_and_ends_with_ok(tmp_path):
    events = ('[[events]]\nt_s = 10.0\nuntil_s = 18.0\ntype = "failure"\n'
              'params = { unit = "gps", failure = "off" }\nlabel = "gps cut"\n')  # fmt: skip
    runs = []
    for i, seed in enumerate((4, 4, 5)):
        (tmp_path / str(i)).mkdir()
        runs.append(Flight(tmp_path / str(i), [], 20.0, events=events, seed=seed))
    a, b, c = ([r[2].pos_ned_m.tolist() for r in f.script.rows] for f in runs)
    assert a == b and a != c
    f = runs[0]
    assert f.mark_time("gps cut:start") == f.mark_time("inject:gps:off") == pytest.approx(10.0)
    assert f.mark_time("inject:gps:ok") == pytest.approx(18.0, abs=0.03)
    assert f.mark_time("estimate:xy_invalid") == pytest.approx(15.0, abs=0.03)


@pytest.mark.parametrize(
    ("params", "key", "text"),
    [
        ('unit = "battery", failure = "stuck"', "events[0].params.failure",
         "unit 'battery' cannot fail 'stuck' here; it has off"),
        ('unit = "gps", instance = 2', "events[0].params.instance", "a gps has one instance"),
        ('unit = "airspeed"', "events[0].params.unit", "expected one of 'gyro'"),
    ],
)  # fmt: skip
def test_a_failure_the_vehicle_does_not_have_is_refused_naming_file_line_key(params, key, text):
    from harness.scenario import ScenarioError

    events = f'[[events]]\nt_s = 1.0\ntype = "failure"\nparams = {{ {params} }}\n'
    with pytest.raises(ScenarioError) as exc:
        loads_scenario(HEADER.format(d=10) + events, file="s.toml")
    msg = exc.value.one_line()
    assert f"s.toml:9: {key}" in msg and text in msg, msg
