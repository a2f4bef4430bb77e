"""smp-sitl harness: the simulated vehicle.

Data flows one way through the sub-packages, and imports follow it:

    dynamics (JSBSim FDM)  ->  sensors  ->  autopilot + mavlink (the PX4-like vehicle)
                                                  |
                        setpoint  <-  controller process (``controllers/``, over MAVLink only)

``harness`` never imports ``controllers``; the controller process never imports ``harness``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("smp-sitl")  # the one number, pyproject.toml's
except PackageNotFoundError:  # a source tree run without installing
    __version__ = "0+unknown"
