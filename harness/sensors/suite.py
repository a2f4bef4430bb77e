"""All sensors of the vehicle, each with its own seeded Generator and run-time settable config."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from harness.dynamics.state import VehicleState
from harness.sensors.baro import BaroConfig, BaroModel
from harness.sensors.estimator import EstimatorConfig, EstimatorModel
from harness.sensors.gps import GpsConfig, GpsModel
from harness.sensors.imu import ImuConfig, ImuModel
from harness.sensors.rangefinder import RangefinderConfig, RangefinderModel
from harness.sensors.readings import SensorReadings, new_sensor_readings


@dataclass(slots=True)
class SensorSuiteConfig:
    imu: ImuConfig = field(default_factory=ImuConfig)
    baro: BaroConfig = field(default_factory=BaroConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)
    rangefinder: RangefinderConfig = field(default_factory=RangefinderConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)

    @classmethod
    def noise_free(cls) -> SensorSuiteConfig:
        """Every noise, bias walk and drift set to zero (GPS lag kept: it is not noise)."""
        return cls(
            imu=ImuConfig(0.0, 0.0, 0.0, 0.0),
            baro=BaroConfig(noise_std_m=0.0, drift_walk_std_m=0.0),
            gps=GpsConfig(
                horizontal_noise_std_m=0.0, vertical_noise_std_m=0.0, velocity_noise_std_mps=0.0
            ),
            rangefinder=RangefinderConfig(noise_std_m=0.0),
            estimator=EstimatorConfig(0.0, 0.0, 0.0, 0.0),
        )


class SensorSuite:
    """Samples every sensor once per control tick.

    Each model gets its own child of the run's ``SeedSequence``, so changing one sensor's
    configuration (or adding a sensor) does not change the noise of the others.
    """

    SENSORS = ("imu", "baro", "gps", "rangefinder", "estimator")

    def __init__(
        self,
        config: SensorSuiteConfig,
        seed_sequence: np.random.SeedSequence,
        origin_alt_msl_m: float,
    ) -> None:
        rngs = [np.random.default_rng(s) for s in seed_sequence.spawn(len(self.SENSORS))]
        self.imu = ImuModel(config.imu, rngs[0])
        self.baro = BaroModel(config.baro, rngs[1], origin_alt_msl_m)
        self.gps = GpsModel(config.gps, rngs[2])
        self.rangefinder = RangefinderModel(config.rangefinder, rngs[3])
        self.estimator = EstimatorModel(config.estimator, rngs[4])

    def sample(self, state: VehicleState) -> SensorReadings:
        return new_sensor_readings(
            self.imu.sample(state),
            self.baro.sample(state),
            self.gps.sample(state),
            self.rangefinder.sample(state),
        )

    def estimate(self, truth: VehicleState) -> VehicleState:
        """The autopilot's state estimate for this tick (see :mod:`harness.sensors.estimator`)."""
        return self.estimator.sample(truth)

    def set(self, dotted_name: str, value: float | bool) -> None:
        """Change one sensor parameter at run time, e.g. ``set("baro.noise_std_m", 0.5)``.

        Raises ``KeyError`` naming the valid fields when the name is unknown, so a scenario or a
        SIM_* parameter pointing at a typo fails loudly instead of doing nothing.
        """
        sensor_name, _, field_name = dotted_name.partition(".")
        if sensor_name not in self.SENSORS:
            raise KeyError(f"unknown sensor {sensor_name!r}; expected one of {self.SENSORS}")
        config = getattr(self, sensor_name).config
        names = [f.name for f in dataclasses.fields(config)]
        if field_name not in names:
            raise KeyError(
                f"unknown field {field_name!r} of sensor {sensor_name!r}; expected one of {names}"
            )
        current = getattr(config, field_name)
        setattr(config, field_name, type(current)(value))

    def get(self, dotted_name: str) -> float | bool:
        sensor_name, _, field_name = dotted_name.partition(".")
        return getattr(getattr(self, sensor_name).config, field_name)
