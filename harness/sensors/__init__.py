"""Sensor models: turn ground truth into what an autopilot's drivers would read, with seeded noise.

Each model is a small class with a dataclass config (settable at run time) and its own
``numpy.random.Generator``; :class:`~harness.sensors.suite.SensorSuite` samples all of them.
"""

from harness.sensors.readings import SensorReadings
from harness.sensors.suite import SensorSuite, SensorSuiteConfig

__all__ = ["SensorReadings", "SensorSuite", "SensorSuiteConfig"]
