"""The vehicle's and the metrics' fast paths give exactly what the straightforward code gives.

Each test runs a reference implementation (the code before the speed-up, kept here) beside the
production one on the same inputs and compares bit for bit: same seed, same trajectory is a
project rule, so "close" is not good enough.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pytest

from harness.clock import ClockConfig
from harness.dynamics.fdm import QuadrotorFdm
from harness.dynamics.frames import euler_to_quat, offset_lat_lon_deg
from harness.dynamics.state import InnerLoopCommand, replace_state
from harness.recording import TruthRecorder
from harness.scenario.metrics import read_csv_columns
from harness.sensors.estimator import EstimatorConfig, EstimatorModel
from harness.sensors.imu import ImuConfig, ImuModel
from harness.study.cli import _pin_worker, lockstep_spin_for, pin_cpus_for


@pytest.fixture(scope="module")
def states():
    """A few real FDM states with the vehicle lifting off (non-trivial vectors)."""
    fdm = QuadrotorFdm()
    out = []
    for k in range(40):
        fdm.command(InnerLoopCommand(thrust_norm=0.8, roll_rad=0.05 * math.sin(k)))
        fdm.step(10)
        out.append(fdm.state())
    return out


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _imu_reference(model: ImuModel, rng: np.random.Generator, state):
    """ImuModel.sample before batching: four 3-element normal() calls."""
    c = model.config
    if c.gyro_bias_walk_std_radps > 0.0:
        model.gyro_bias_radps += rng.normal(0.0, c.gyro_bias_walk_std_radps, 3)
    if c.accel_bias_walk_std_mps2 > 0.0:
        model.accel_bias_mps2 += rng.normal(0.0, c.accel_bias_walk_std_mps2, 3)
    gyro = state.rates_frd_radps + model.gyro_bias_radps
    accel = state.specific_force_frd_mps2 + model.accel_bias_mps2
    if c.gyro_noise_std_radps > 0.0:
        gyro = gyro + rng.normal(0.0, c.gyro_noise_std_radps, 3)
    if c.accel_noise_std_mps2 > 0.0:
        accel = accel + rng.normal(0.0, c.accel_noise_std_mps2, 3)
    return gyro, accel


@pytest.mark.parametrize(
    "config", [ImuConfig(), ImuConfig(accel_bias_walk_std_mps2=0.0), ImuConfig(0.0, 0.0, 0.0, 0.0)]
)
def test_imu_batched_draws_are_the_separate_draws(states, config):
    fast = ImuModel(dataclasses.replace(config), np.random.default_rng(7))
    ref = ImuModel(dataclasses.replace(config), np.random.default_rng(7))
    ref_rng = np.random.default_rng(7)
    for st in states:
        r = fast.sample(st)
        gyro, accel = _imu_reference(ref, ref_rng, st)
        assert _same(r.gyro_frd_radps, gyro) and _same(r.accel_frd_mps2, accel)
    assert _same(fast.gyro_bias_radps, ref.gyro_bias_radps)
    # the generators are in the same place afterwards
    assert fast._rng.random() == ref_rng.random()


def _estimate_reference(model, rng, error, last_t, truth):
    """EstimatorModel.sample before the plain-float rewrite (numpy on 9-element arrays)."""
    c = model.config
    dt = 0.0 if last_t is None else truth.time_s - last_t
    if dt <= 0.0:
        dt = 1.0 / 36.0
    sigma, tc = np.array(model._sigmas()), c.correlation_time_s
    phi = math.exp(-dt / tc) if tc > 0 else 0.0  # gauss_markov_step as it was
    error = phi * error + math.sqrt(1.0 - phi * phi) * sigma * rng.standard_normal(9)
    d_pos, d_vel, d_att = error[0:3], error[3:6], error[6:9]
    euler = truth.euler_rad + d_att
    lat, lon = offset_lat_lon_deg(truth.lat_deg, truth.lon_deg, d_pos[0], d_pos[1])
    est = replace_state(
        truth,
        pos_ned_m=truth.pos_ned_m + d_pos,
        vel_ned_mps=truth.vel_ned_mps + d_vel,
        euler_rad=euler,
        quat_wxyz=euler_to_quat(*euler),
        agl_m=truth.agl_m - float(d_pos[2]),
        lat_deg=lat,
        lon_deg=lon,
        alt_msl_m=truth.alt_msl_m - float(d_pos[2]),
    )
    return est, error


def test_estimator_plain_floats_match_numpy(states):
    model = EstimatorModel(EstimatorConfig(), np.random.default_rng(3))
    rng = np.random.default_rng(3)
    error, last_t = np.zeros(9), None
    for st in states:
        est = model.sample(st)
        ref, error = _estimate_reference(model, rng, error, last_t, st)
        last_t = st.time_s
        for name in ("pos_ned_m", "vel_ned_mps", "euler_rad", "quat_wxyz"):
            assert _same(getattr(est, name), getattr(ref, name)), name
        for name in ("agl_m", "lat_deg", "lon_deg", "alt_msl_m"):
            assert float(getattr(est, name)) == float(getattr(ref, name)), name
    assert _same(model.error, error)


def test_truth_row_time_exact_and_values_to_nine_digits(tmp_path, states):
    """time_s round-trips exactly (event windows compare against it); every other number is
    printed to 9 significant digits; flags, mode and events follow."""
    rec = TruthRecorder(tmp_path / "truth.csv")
    cmd = InnerLoopCommand(thrust_norm=np.float64(0.61), roll_rad=-0.0, yaw_rate_radps=1)
    rec.mark_event("mode:OFFBOARD")
    for st in states[:3]:
        rec.record(st, cmd, armed=True, mode="OFFBOARD", offboard_signal=True, crashed=False)
    rec.close()
    rows = (tmp_path / "truth.csv").read_text().splitlines()[1:]
    for k, (st, row) in enumerate(zip(states[:3], rows, strict=True)):
        p, v, a = st.pos_ned_m, st.vel_ned_mps, st.accel_ned_mps2
        e, w, m = st.euler_rad, st.rates_frd_radps, st.motor_cmd_norm
        values = (
            p[0], p[1], p[2], -p[2], v[0], v[1], v[2], a[0], a[1], a[2],
            e[0], e[1], e[2], w[0], w[1], w[2], cmd.thrust_norm, cmd.roll_rad, cmd.pitch_rad,
            cmd.yaw_rad, cmd.yaw_rate_radps, m[0], m[1], m[2], m[3],
            st.thrust_n, st.ground_effect_gain, st.agl_m,
        )  # fmt: skip
        fields = row.split(",")
        assert fields[0] == repr(float(st.time_s))
        assert fields[1:29] == [f"{float(x):.9g}" for x in values]
        for text, x in zip(fields[1:29], values, strict=True):
            assert abs(float(text) - float(x)) <= 1e-8 * abs(float(x)) + 1e-300
        event = "mode:OFFBOARD" if k == 0 else ""
        assert fields[29:] == [str(int(st.on_ground)), "1", "OFFBOARD", "1", "0", event]


def _read_csv_reference(path: Path) -> dict[str, np.ndarray]:
    """read_csv_columns before the fast path: the csv module, all columns up front."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            return {}
        rows = [r for r in reader if len(r) == len(header)]
    columns: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        raw = [r[j] for r in rows]
        try:
            columns[name] = np.array([float(v) if v != "" else math.nan for v in raw], dtype=float)
        except ValueError:
            columns[name] = np.array(raw, dtype=str)
    return columns


CSV_CASES = {
    "plain": "t,x,mode\n0.0,1.5,A\n0.1,-2e-07,B\n",
    "empty_entries": "a,b,c\n1,,x\n2,3.5,y\n4,5",
    "header_only": "a, b\n",
    "empty_file": "",
    "crlf_blank_lines": "a,b\r\nnan,inf\r\n-0.0,1e-300\r\n\r\n7,8\n",
    "quoted": 'a,b\n"1,5",2\n3,4\n',
    "leading_blank_line": "\nx,y\n1,2\n",
    "duplicate_names": "a,a,b\n1,2,3\n4,5,6\n",
    "single_column_blanks": "a\n1\n\n2\n \n",
    "bare_cr": "a,b\r1,2\r3,4",
    # our own logs take the one-split path, which hands a ragged or blank row back to the
    # row-wise one
    "complete": "t,x,mode\n0.0,1.5,A\n0.1,-2e-07,B\n",
    "truncated_mid_field": "t,x,mode\n0.0,1.5,A\n0.1,-2e",
    "truncated_last_field_kept": "t,x,mode\n0.0,1.5,A\n0.1,-2e-07,B",
    "ragged_row": "t,x\n1,2\n3,4,5\n6,7\n",
    "blank_line": "t,x\n1,2\n\n3,4\n",
}


@pytest.mark.parametrize("text", CSV_CASES.values(), ids=CSV_CASES.keys())
def test_read_csv_columns_matches_csv_module(tmp_path, text):
    path = tmp_path / "log.csv"
    path.write_text(text, newline="")
    fast, ref = read_csv_columns(path), _read_csv_reference(path)
    assert list(fast) == list(ref) and len(fast) == len(ref)
    for name in ref:
        assert _same(fast[name], ref[name]), name
    assert ("missing" in fast) is False


def test_lockstep_spin_only_while_cpus_are_spare():
    assert lockstep_spin_for(2, cpus=2) == 0.0  # 4 processes on 2 CPUs: block
    assert lockstep_spin_for(1, cpus=2) is None  # one run: the vehicle's default spin
    assert lockstep_spin_for(2, cpus=8) is None
    with pytest.raises(ValueError):
        ClockConfig(lockstep_spin_wall_s=-1.0)


def test_sweep_pins_workers_only_when_runs_fit_the_cpus():
    if not hasattr(os, "sched_setaffinity"):
        pytest.skip("no CPU affinity on this platform")
    assert pin_cpus_for(2, cpus=[0, 1]) == [0, 1]  # 4 processes, 2 runs, 2 CPUs: one CPU a run
    assert pin_cpus_for(1, cpus=[0, 1]) is None  # the vehicle spins: it needs its own CPU
    assert pin_cpus_for(3, cpus=[0, 1]) is None  # more runs than CPUs: leave it to the kernel
    assert pin_cpus_for(3, cpus=[2, 5, 7, 9]) == [2, 5, 7]


def _affinities() -> tuple[set[int], str]:
    """This worker's CPUs and what a child process it starts reports (a run's processes)."""
    import subprocess
    import sys

    child = subprocess.run(
        [sys.executable, "-c", "import os; print(sorted(os.sched_getaffinity(0)))"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    return os.sched_getaffinity(0), child.stdout.strip()


def test_pool_initializer_pins_the_worker():
    """A worker takes one CPU from the queue; its children (a run's processes) inherit it."""
    if not hasattr(os, "sched_setaffinity"):
        pytest.skip("no CPU affinity on this platform")
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    cpu = max(os.sched_getaffinity(0))
    q = multiprocessing.Queue()
    q.put(cpu)
    with ProcessPoolExecutor(max_workers=1, initializer=_pin_worker, initargs=(q,)) as ex:
        assert ex.submit(_affinities).result(timeout=60) == ({cpu}, f"[{cpu}]")


def _reference_attitude_command(sp, offboard_thrust: float):
    """Commander.handle_setpoint's attitude path before the speed-up (dataclass constructor,
    the rate loop always run): the command, or None for a rejected setpoint."""
    from harness.autopilot.commander import (
        _RATE_AXES,
        TM_ATTITUDE_IGNORE,
        TM_THROTTLE_IGNORE,
        _clamp,
        _finite,
    )
    from harness.dynamics.frames import euler_from_quat
    from harness.dynamics.state import AttitudeMode, YawMode

    tm = int(sp.type_mask)
    w, x, y, z = sp.quat_wxyz
    rr, pr, yr = sp.body_rates_frd_radps
    use_att = not (tm & TM_ATTITUDE_IGNORE)
    use_thr = not (tm & TM_THROTTLE_IGNORE)
    if use_att:
        if not _finite(w, x, y, z):
            return None
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if n < 0.5 or n > 2.0:
            return None
        w, x, y, z = w / n, x / n, y / n, z / n
    rates = [0.0, 0.0, 0.0]
    for i, val, (bit, lim) in zip(range(3), (rr, pr, yr), _RATE_AXES, strict=True):
        if tm & bit:
            continue
        if not math.isfinite(val):
            return None
        if abs(val) > lim:
            val = _clamp(val, -lim, lim)
        rates[i] = val
    thrust = offboard_thrust
    if use_thr:
        thrust = sp.thrust_norm
        if not math.isfinite(thrust):
            return None
        if thrust < 0.0 or thrust > 1.0:
            thrust = _clamp(thrust, 0.0, 1.0)
    if use_att:
        roll, pitch, yaw = euler_from_quat(w, x, y, z)
        return InnerLoopCommand(
            roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, yaw_rate_radps=rates[2],
            thrust_norm=thrust, yaw_mode=YawMode.ANGLE, attitude_mode=AttitudeMode.ANGLE,
        )  # fmt: skip
    return InnerLoopCommand(
        roll_rate_radps=rates[0], pitch_rate_radps=rates[1], yaw_rate_radps=rates[2],
        thrust_norm=thrust, yaw_mode=YawMode.RATE, attitude_mode=AttitudeMode.BODY_RATE,
    )  # fmt: skip


def test_attitude_setpoint_path_matches_the_dataclass_code():
    """Fast constructors and the skipped rate loop give the same commands, bit for bit."""
    from harness.autopilot.commander import AttitudeSetpoint, Commander
    from harness.autopilot.params import ParameterTable
    from harness.mavlink.server import _new_attitude_setpoint

    rng = np.random.default_rng(7)
    commander = Commander(ParameterTable.px4_defaults())
    special = [float("nan"), float("inf"), 0.0, -0.0, 1e9]
    masks = [7, 0, 1, 2, 4, 3, 6, 64, 128, 128 | 64, 7 | 64, 7 | 128]
    n_accepted = 0
    for k in range(3000):
        q = tuple(float(v) for v in rng.normal(0.0, 1.0, 4))
        rates = tuple(float(v) for v in rng.normal(0.0, 5.0, 3))
        thrust = float(rng.uniform(-0.5, 1.5))
        if k % 7 == 0:
            q = (special[k % 5], *q[1:])
        if k % 11 == 0:
            rates = (rates[0], special[k % 5], rates[2])
        if k % 13 == 0:
            thrust = special[k % 5]
        fields = (q, rates, thrust, masks[k % len(masks)], k)
        sp = _new_attitude_setpoint(*fields)
        assert sp == AttitudeSetpoint(*fields) and type(sp) is AttitudeSetpoint
        want = _reference_attitude_command(sp, commander._offboard_thrust)
        before = commander._offboard_cmd
        assert commander.handle_setpoint(float(k), sp) is (want is not None)
        got = commander._offboard_cmd
        if want is None:
            assert got is before
            continue
        n_accepted += 1
        assert type(got) is InnerLoopCommand
        for f in dataclasses.fields(InnerLoopCommand):
            a, b = getattr(got, f.name), getattr(want, f.name)
            assert type(a) is type(b) and (a == b or (a != a and b != b)), f.name
            if isinstance(a, float):
                assert math.copysign(1.0, a) == math.copysign(1.0, b), f.name
    assert n_accepted > 1000


def _fake_run_seed(scenario, seed, out, *rest) -> dict:
    """Stands in for ``run_seed`` in a pool worker: reports the worker's CPUs."""
    return {"seed": seed, "passed": True, "cpus": sorted(os.sched_getaffinity(0))}


def test_run_sweep_pins_its_two_process_workers_only(monkeypatch, tmp_path):
    """``run_sweep --two-process`` hands each local worker one CPU from :func:`pin_cpus_for`
    (here forced): it keeps a run's vehicle/fly hand-offs on one CPU. In-process runs (the
    default) have no hand-offs and are left unpinned even when a pinning is offered."""
    if not hasattr(os, "sched_setaffinity"):
        pytest.skip("no CPU affinity on this platform")
    import harness.study.cli as study_cli

    cpu = max(os.sched_getaffinity(0))
    monkeypatch.setattr(study_cli, "run_seed", _fake_run_seed)
    monkeypatch.setattr(study_cli, "pin_cpus_for", lambda n: [cpu] * n)
    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "pid_hover.toml"
    results, _ = study_cli.run_sweep(
        scenario, [0, 1, 2, 3], tmp_path, workers=2, progress=False, setpoint_m=1.0,
        in_process=False,
    )  # fmt: skip
    assert [r["cpus"] for r in results] == [[cpu]] * 4
    results, _ = study_cli.run_sweep(
        scenario, [0, 1], tmp_path, workers=2, progress=False, setpoint_m=1.0
    )
    assert all(r["cpus"] == sorted(os.sched_getaffinity(0)) for r in results)
    monkeypatch.setattr(study_cli, "pin_cpus_for", lambda n: None)
    results, _ = study_cli.run_sweep(
        scenario, [0, 1], tmp_path, workers=2, progress=False, setpoint_m=1.0, pin_cpus=False
    )
    assert all(r["cpus"] == sorted(os.sched_getaffinity(0)) for r in results)


def test_read_csv_columns_fast_table_on_a_real_truth_log(tmp_path):
    """A truth.csv as the vehicle writes it, cut mid-row as a killed vehicle leaves it."""
    rng = np.random.default_rng(3)
    rows = [f"{i / 36!r},{x:.9g},{y:.9g},HOLD,{'mode:OFFBOARD' if i == 2 else ''}"
            for i, (x, y) in enumerate(rng.normal(size=(500, 2)))]  # fmt: skip
    text = "time_s,x_m,y_m,mode,event\n" + "\n".join(rows) + "\n" + rows[0][:7]
    path = tmp_path / "truth.csv"
    path.write_text(text, newline="")
    fast, ref = read_csv_columns(path), _read_csv_reference(path)
    assert len(ref["time_s"]) == 500 and list(fast) == list(ref)
    for name in ref:
        assert _same(fast[name], ref[name]), name
