"""The setpoint stream: one SET_ATTITUDE_TARGET per step, and the replies used outside policy
control (idle on the ground, level with the last thrust while the autopilot is in charge).

A mixin of :class:`~.session.Session`, split off from the phase logic it serves.
"""

from __future__ import annotations

from ..frames import euler_to_quat
from ..policies.base import AttitudeThrust

TYPE_MASK_ATTITUDE_THRUST = 0x07  # ignore body roll/pitch/yaw rates: quaternion + thrust


class SetpointStream:
    """Setpoint sending and the non-policy replies (mixin of :class:`~.session.Session`)."""

    def _send_setpoint(self, time_boot_ms: int, cmd: AttitudeThrust) -> None:
        q = euler_to_quat(cmd.roll_rad, cmd.pitch_rad, cmd.yaw_rad)
        send = self._setpoint.send if self._setpoint else self.conn.mav.set_attitude_target_send
        send(
            time_boot_ms,
            self.target_system,
            self.target_component,
            TYPE_MASK_ATTITUDE_THRUST,
            q,
            0.0,
            0.0,
            0.0,
            cmd.thrust_norm,
        )  # fmt: skip  (no thrust_body: not in every dialect; a 10th positional = force_mavlink1)
        self.setpoints_sent += 1

    def _idle(self) -> AttitudeThrust:
        return AttitudeThrust(0.0, 0.0, self._yaw_hold, 0.0)

    def _hold_last(self) -> AttitudeThrust:
        """Level, last thrust: the reply while the autopilot is (about to be) in charge."""
        return AttitudeThrust(0.0, 0.0, self._last_cmd.yaw_rad, self._last_cmd.thrust_norm)
