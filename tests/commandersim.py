"""A Commander flying the real QuadrotorFdm at 36 Hz with no network: the rig of the commander
and position-control tests, shared so each test file adds only how it feeds a tick."""

from __future__ import annotations

from harness.autopilot.commander import Commander
from harness.autopilot.params import ParameterTable
from harness.dynamics.fdm import QuadrotorFdm

DT = 1 / 36


class CommanderSim:
    """PX4 defaults overridden by ``params``; one control tick at construction."""

    def __init__(self, **params):
        self.fdm = QuadrotorFdm()
        self.params = ParameterTable.px4_defaults()
        for k, v in params.items():
            self.params.set(k, v)
        self.c = Commander(self.params)
        self.now = 0.0
        self.state = self.fdm.state()
        self.step()
        self.state = self.fdm.state()

    def step(self, before=None, crashed: bool = False) -> None:
        """One control tick: ``before(self)`` on the fresh state, the commander, 10 FDM steps."""
        self.state = self.fdm.state()
        if before is not None:
            before(self)
        self.c.update(self.now, self.state, crashed)
        self.fdm.command(self.c.inner_loop_command(self.now, self.state))
        self.fdm.step(10)
        self.now += DT

    def cmd(self, command_id, params, frame=None):
        return self.c.handle_command(self.now, command_id, params, self.state, frame=frame)
