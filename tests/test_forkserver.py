"""The fork server (``harness.runner.forkserver``): a forked run process is the exec'd one.

Real parts: the server forks the real ``sitl vehicle`` and ``fly smp`` (JSBSim, MAVLink over
UDP, lockstep); each check compares with what ``subprocess.Popen`` gives for the same argv.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sitl_cli import run_args
from toml_text import tiny_smp_scenario

from harness.runner import forkserver
from harness.runner.cli import run_command
from harness.runner.forkserver import ForkServer, ForkServerError
from harness.runner.launcher import free_udp_port, udp_port_bound

FLY = [sys.executable, "-m", "controllers.cli"]
VEHICLE = [sys.executable, "-m", "harness.cli", "vehicle"]


@pytest.fixture(scope="module")
def server():
    s = ForkServer()
    yield s
    s.close()


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update(extra)
    return env


def _run(scenario, out, seed, **launch) -> dict:
    run_command(run_args(scenario, out, seed=seed, no_plots=True, timeout=120), **launch)
    return json.loads((out / "summary.json").read_text())


@pytest.mark.timeout(180)
def test_a_forked_run_is_the_execd_run_bit_for_bit(tmp_path, server):
    sc = tmp_path / "tiny.toml"
    sc.write_text(tiny_smp_scenario("fork_tiny", 6.0, 3.0))
    execd = _run(sc, tmp_path / "exec", 5)
    forked = _run(sc, tmp_path / "fork", 5, forkserver=server)
    for s in (execd, forked):
        assert s["exit_codes"] == {"controller": 0, "vehicle": 0}, s["exit_codes"]
        assert s["processes"]["controller"]["stopped_by"] is None
    assert forked["passed"] == execd["passed"]
    for name in ("truth.csv", "controller.csv"):
        assert (tmp_path / "fork" / name).read_bytes() == (tmp_path / "exec" / name).read_bytes()
    # the child's environment is the request's: SITL_SEED seeds fly smp's reservoir
    _run(sc, tmp_path / "fork6", 6, forkserver=server)
    ctl5 = (tmp_path / "fork" / "controller.csv").read_bytes()
    assert (tmp_path / "fork6" / "controller.csv").read_bytes() != ctl5


@pytest.mark.timeout(120)
def test_a_forked_controller_killed_mid_run_is_reported_as_such(tmp_path, server):
    sc = tmp_path / "tiny.toml"
    sc.write_text(tiny_smp_scenario("fork_kill", 6.0, 3.0))
    killed: list[float] = []

    def kill_at_2s(t_s, handles):
        if t_s >= 2.0 and not killed:
            handles.controller.send_signal(signal.SIGKILL)
            killed.append(t_s)

    s = _run(sc, tmp_path / "run", 0, forkserver=server, on_progress=kill_at_2s)
    assert killed and s["passed"] is False
    assert s["exit_codes"]["controller"] == -signal.SIGKILL
    assert any("SIGKILL" in f for f in s["failures"]), s["failures"]
    # the logs it wrote until then are there
    assert (tmp_path / "run" / "controller.log").read_text().startswith("fly:")


def test_usage_error_gives_the_same_code_and_message(tmp_path, server):
    argv = [*FLY, "pid", "--no-such-option"]
    execd = subprocess.run(argv, capture_output=True, text=True, env=_env(), timeout=60)
    with (tmp_path / "err.txt").open("w") as err:
        proc = server.spawn(argv, env=_env(), stdout=subprocess.DEVNULL, stderr=err)
        assert proc.wait(60) == execd.returncode == 2
    assert (tmp_path / "err.txt").read_text() == execd.stderr
    assert "--no-such-option" in execd.stderr


def test_pipe_wait_timeout_and_signals_as_popen(tmp_path, server):
    argv = [*VEHICLE, "--clock", "realtime", "--duration", "60", "--progress", "--no-default-link",
            "--mavlink", "udpout://127.0.0.1:9", "--truth-csv", "truth.csv"]  # fmt: skip
    codes = {}
    for how in ("exec", "fork"):
        cwd = tmp_path / how
        cwd.mkdir()
        if how == "exec":
            proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                    text=True, cwd=cwd, env=_env())  # fmt: skip
        else:
            proc = server.spawn(argv, env=_env(), stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL, text=True, cwd=str(cwd))  # fmt: skip
        assert proc.stdout.readline().startswith("progress t_s=")
        if how == "fork" and Path(f"/proc/{proc.pid}/comm").exists():  # named for top
            assert Path(f"/proc/{proc.pid}/comm").read_text().strip() == "sitl vehicle"
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(0.05)
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)  # the vehicle's clean end
        codes[how] = proc.wait(30)
        proc.stdout.close()
        # relative paths resolve in the requested working directory
        assert (cwd / "truth.csv").stat().st_size > 0
    assert codes["fork"] == codes["exec"] == 0
    proc = server.spawn(argv, env=_env(), stdout=subprocess.DEVNULL, cwd=str(tmp_path / "fork"))
    proc.kill()
    assert proc.wait(30) == -signal.SIGKILL
    proc.send_signal(signal.SIGTERM)  # gone: nothing is signalled, nothing raised


def test_only_our_entry_points_are_forked(server):
    assert server.accepts([*FLY, "pid"]) and server.accepts(VEHICLE)
    assert not server.accepts([sys.executable, "-c", "pass"])
    assert not server.accepts(["/usr/bin/python3-other", "-m", "controllers.cli", "pid"])
    assert not server.accepts([sys.executable, "-m", "harness.runner.forkserver"])
    with pytest.raises(ForkServerError, match="cannot fork"):
        server.spawn([sys.executable, "-c", "pass"], env=_env())
    with pytest.raises(ValueError, match="PIPE only for stdout"):
        server.spawn([*FLY, "--help"], env=_env(), stdin=subprocess.PIPE)


def test_a_dead_server_is_replaced_and_its_children_do_not_hang(tmp_path):
    s = forkserver.shared()
    assert forkserver.shared() is s
    url = f"udpin://127.0.0.1:{free_udp_port()}"  # fly waits there for a vehicle: alive
    proc = s.spawn([*FLY, "pid", "--connect", url, "--duration", "30"],
                   env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    while not udp_port_bound(int(url.rsplit(":", 1)[1])):
        assert proc.poll() is None, "fly exited"
        time.sleep(0.01)
    s._proc.kill()
    s._proc.wait()
    assert not s.accepts([*FLY, "pid"])
    # its status pipe closed with the server: the child counts as killed, wait does not block
    assert proc.wait(10) == -signal.SIGKILL
    os.kill(proc.pid, signal.SIGKILL)  # it was still running: this is its end
    fresh = forkserver.shared()
    assert fresh is not s and fresh.accepts([*FLY, "pid"])
    fresh.close()


def test_sigint_ends_a_waiting_fly_as_it_ends_an_execd_one(tmp_path, server):
    """The child's end is the interpreter's: same exit status and same last words."""
    ends = {}
    for how in ("exec", "fork"):
        port = free_udp_port()
        argv = [*FLY, "pid", "--connect", f"udpin://127.0.0.1:{port}", "--duration", "30"]
        err = (tmp_path / f"{how}.err").open("w")
        if how == "exec":
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err, env=_env())
        else:
            proc = server.spawn(argv, env=_env(), stdout=subprocess.DEVNULL, stderr=err)
        while not udp_port_bound(port):
            assert proc.poll() is None, "fly exited"
            time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
        ends[how] = proc.wait(30)
        err.close()
    assert ends["fork"] == ends["exec"]
    last = {h: (tmp_path / f"{h}.err").read_text().splitlines()[-1:] for h in ends}
    assert last["fork"] == last["exec"], last
