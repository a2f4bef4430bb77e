"""smp-sitl harness: the simulated vehicle.

Data flows one way through the sub-packages, and imports follow it:

    dynamics (JSBSim FDM)  ->  sensors  ->  autopilot + mavlink (the PX4-like vehicle)
                                                  |
                        setpoint  <-  controller process (``controllers/``, over MAVLink only)

``harness`` never imports ``controllers``; the controller process never imports ``harness``.
"""

__version__ = "0.1.0"
