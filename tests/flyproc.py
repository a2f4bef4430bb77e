"""``fly`` + ``sitl vehicle`` as two subprocesses: the part the flight tests share.

A test module's ``Flight`` subclass starts the two processes in its ``__init__`` (who binds
first differs per link) after :meth:`FlightProcesses._open` set up the log paths and outputs.
"""

from __future__ import annotations

import csv
import math
import signal
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable


class FlightProcesses:
    fly: subprocess.Popen
    vehicle: subprocess.Popen

    def _open(self, tmp: Path) -> None:
        self.log = tmp / "fly.csv"
        self.truth = tmp / "truth.csv"
        self.fly_out = open(tmp / "fly.out", "w+")  # noqa: SIM115
        self.veh_out = open(tmp / "vehicle.out", "w+")  # noqa: SIM115

    @staticmethod
    def _start(cmd, out) -> subprocess.Popen:
        return subprocess.Popen(cmd, cwd=REPO, stdout=out, stderr=subprocess.STDOUT)

    def wait_fly(self, timeout: float) -> int:
        try:
            return self.fly.wait(timeout=timeout)
        finally:
            self.stop_vehicle()

    def stop_vehicle(self) -> None:
        if self.vehicle.poll() is None:
            self.vehicle.send_signal(signal.SIGINT)
            try:
                self.vehicle.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.vehicle.kill()
                self.vehicle.wait()

    def close(self) -> None:
        for p in (self.fly, self.vehicle):
            if p.poll() is None:
                p.kill()
                p.wait()
        self.fly_out.close()
        self.veh_out.close()

    @property
    def output(self) -> str:
        self.fly_out.flush()
        self.fly_out.seek(0)
        return self.fly_out.read()

    def rows(self) -> list[dict]:
        with open(self.log, newline="") as f:
            return list(csv.DictReader(f))

    def truth_rows(self) -> list[dict]:
        with open(self.truth, newline="") as f:
            return list(csv.DictReader(f))


def hover_metrics(
    flight: FlightProcesses, t_from: float, t_to: float, north: float = 0.0, east: float = 0.0
) -> tuple[float, float]:
    """RMSE of truth agl vs 2 m and max horizontal distance from (north, east), in a window
    relative to control start."""
    t0 = float(next(r for r in flight.rows() if r["phase"] == "flying")["t_s"])
    win = [r for r in flight.truth_rows() if t0 + t_from <= float(r["time_s"]) < t0 + t_to]
    assert len(win) > 0.9 * 36 * (t_to - t_from)
    err = [float(r["agl_m"]) - 2.0 for r in win]
    rmse = math.sqrt(sum(e * e for e in err) / len(err))
    lat = max(math.hypot(float(r["north_m"]) - north, float(r["east_m"]) - east) for r in win)
    return rmse, lat
