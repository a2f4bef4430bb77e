"""Scalar measurement faults: one instance per (event, channel), applied once per sample.

``apply(now_s, x)`` returns the perturbed value, or ``None`` for "no sample" (dropout). Every
random draw comes from the Generator the fault was built with (seeded from the scenario seed).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np


class Fault:
    def __init__(self, params: dict, rng: np.random.Generator, t0_s: float) -> None:
        self.p = params
        self.rng = rng
        self.t0_s = t0_s

    def apply(self, now_s: float, x: float) -> float | None:  # pragma: no cover - interface
        raise NotImplementedError


class Noise(Fault):
    """Additive white noise: gaussian N(0, std_m) or uniform U(-std*sqrt(3), +std*sqrt(3))."""

    def apply(self, now_s, x):
        std = self.p["std"]
        if self.p["distribution"] == "uniform":
            h = std * math.sqrt(3.0)
            return x + float(self.rng.uniform(-h, h))
        return x + float(self.rng.normal(0.0, std))


class Bias(Fault):
    def apply(self, now_s, x):
        return x + self.p["bias"]


class Drift(Fault):
    """A ramp: ``rate_per_s`` x time since the fault started."""

    def apply(self, now_s, x):
        return x + self.p["rate_per_s"] * (now_s - self.t0_s)


class Spikes(Fault):
    """Outliers: each sample is hit with probability ``probability``, by +-``magnitude``."""

    def apply(self, now_s, x):
        u = self.rng.random(2)
        if u[0] < self.p["probability"]:
            return x + (self.p["magnitude"] if u[1] < 0.5 else -self.p["magnitude"])
        return x


class Stuck(Fault):
    """Reports ``value`` (if given) or the first value seen when the fault started."""

    def __init__(self, params, rng, t0_s):
        super().__init__(params, rng, t0_s)
        self.value = params.get("value")

    def apply(self, now_s, x):
        if self.value is None:
            self.value = x
        return self.value


class Dropout(Fault):
    """No sample with probability ``probability`` (1 = the sensor is silent)."""

    def apply(self, now_s, x):
        if self.p["probability"] >= 1.0 or self.rng.random() < self.p["probability"]:
            return None
        return x


class Delay(Fault):
    """The value measured ``delay_s`` earlier (sample and hold); the first value until then."""

    def __init__(self, params, rng, t0_s):
        super().__init__(params, rng, t0_s)
        self.buf: deque[tuple[float, float]] = deque()
        self.out: float | None = None

    def apply(self, now_s, x):
        self.buf.append((now_s, x))
        d = self.p["delay_s"]
        while self.buf and self.buf[0][0] <= now_s - d + 1e-9:
            self.out = self.buf.popleft()[1]
        if self.out is None:
            self.out = self.buf[0][1]
        return self.out


class Clamp(Fault):
    def apply(self, now_s, x):
        lo, hi = self.p.get("min"), self.p.get("max")
        if lo is not None and x < lo:
            return lo
        if hi is not None and x > hi:
            return hi
        return x


class Scale(Fault):
    def apply(self, now_s, x):
        return x * self.p["gain"]


FAULTS: dict[str, type[Fault]] = {
    "sensor_noise": Noise,
    "sensor_bias": Bias,
    "sensor_drift": Drift,
    "sensor_spikes": Spikes,
    "sensor_stuck": Stuck,
    "sensor_freeze": Stuck,
    "sensor_dropout": Dropout,
    "sensor_delay": Delay,
    "sensor_clamp": Clamp,
    "sensor_scale": Scale,
}
