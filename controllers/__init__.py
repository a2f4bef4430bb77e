"""The controller process ``fly``: MAVLink link layer, policies (PID baseline, learners) and CLI.

This package runs on a companion computer next to a real autopilot, so it never imports
``harness`` or ``aircraft``; everything it knows about the vehicle comes over MAVLink.

- :mod:`controllers.link` — URLs, connection, autopilot flavours, state estimate from standard
  messages, command/ACK state machine, safety limits, signing, the flight session (step loop).
- :mod:`controllers.policies` — the :class:`~controllers.policies.base.Policy` protocol, the
  registry of ``fly`` subcommands and the PID baseline.
- :mod:`controllers.learning` — reservoir and learners (issue 4).
- :mod:`controllers.log` — the per-step CSV controller log.
- :mod:`controllers.cli` — the ``fly`` console script.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("smp-sitl")  # the one number, pyproject.toml's
except PackageNotFoundError:  # a source tree run without installing
    __version__ = "0+unknown"
