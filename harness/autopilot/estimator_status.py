"""What the autopilot's estimator can deliver this tick: PX4's ``vehicle_local_position``
``xy_valid``, a valid ``vehicle_global_position`` and the compass's health;
ArduPilot's EKF status flags.

One object per vehicle, all flags true on a healthy vehicle. The failure injections
(:mod:`harness.events.nav_failures`) clear and set them as the firmware's estimator would; the
telemetry (GLOBAL_POSITION_INT withheld, SYS_STATUS health bits) and the failsafes
(:mod:`harness.autopilot.failsafes`: position loss) read them.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class EstimatorStatus:
    #: horizontal position and velocity usable for navigation (PX4 xy_valid / v_xy_valid)
    xy_valid: bool = True
    #: a global position (lat/lon) is published (PX4 vehicle_global_position)
    global_valid: bool = True
    #: the compass delivers (SYS_STATUS MAG health, HIGHRES_IMU's mag fields)
    mag_healthy: bool = True
