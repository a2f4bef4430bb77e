"""The session's phase logic: start-up handshake and arming gate, the mode request, flight
under the policy with the safety envelope, landing and disarming.

A mixin of :class:`~.session.Session` (it uses the session's state); split off from the
receive side (:mod:`.receive`) so each phase's rules read in one place.
"""

from __future__ import annotations

import math
import traceback

from ..policies.base import AttitudeThrust
from .commands import CommandState, send_command
from .connection import mavlink
from .estimate import Estimate
from .phase import EXIT_FAILED, Phase
from .safety import prearm_ok

LANDED_NAMES = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}


class PhaseMachine:
    """Phase transitions and per-phase decisions (mixin of :class:`~.session.Session`)."""

    def _enter(self, phase: Phase) -> None:
        self.phase = phase
        self.phase_t0 = self.t_s

    def _finish(self, reason: str, failed: bool) -> None:
        if failed:
            self.exit_code = EXIT_FAILED
        if not self.reason:
            self.reason = reason
        self._enter(Phase.DONE)

    def _abort(self, reason: str, failed: bool = True) -> None:
        """Leave from whatever phase: land if we may be airborne, else disarm/stop."""
        if failed:
            self.exit_code = EXIT_FAILED
        if not self.reason:
            self.reason = reason
        if self.phase in (Phase.FLYING,):
            self._begin_land(reason)
        elif self.phase in (Phase.ARMING, Phase.OFFBOARD):
            self.event(f"{reason}: on the ground -> DISARM")
            self._begin_disarm()
        elif self.phase is Phase.STARTING:
            self.event(f"{reason}: not armed -> stop")
            self._enter(Phase.DONE)

    def _begin_land(self, reason: str) -> None:
        self.event(f"{reason} -> LAND")
        self._land_cmds = list(self.flavor.land_commands())
        self._land_cmd = self.cmds.submit(self._land_cmds.pop(0))
        self._enter(Phase.LANDING)

    def _begin_disarm(self) -> None:
        self._disarm_cmd = self.cmds.submit(self.flavor.disarm_command())
        self._enter(Phase.DISARMING)

    def _phase_logic(self, est: Estimate) -> AttitudeThrust:
        t = est.time_s
        cfg = self.cfg
        ph = self.phase
        if ph is Phase.STARTING:
            if self.armed:
                self._finish(
                    "vehicle already armed: fly starts only from a disarmed vehicle on the ground",
                    failed=True,
                )
                self.event(self.reason)
                return self._idle()
            refusal = self.flavor.refusal()
            if refusal is not None:
                self._finish(refusal, failed=True)
                self.event(f"FAILED: {refusal}")
                return self._idle()
            streams_done = all(pc.state.done for pc in self._stream_cmds)
            if streams_done and self.have_ext_state and self.sys_status is not None:
                problem = self._arming_gate(est)
                if problem is None and self.flavor.mode_before_arm:
                    problem = self._mode_before_arm()
                if problem is None:
                    for pc in self._stream_cmds:
                        if pc.state is not CommandState.ACCEPTED:
                            self.event(f"warning: {pc.spec.name} {pc.result_name}")
                    self._hand_over_thrust_model()
                    _ok, why = prearm_ok(self.sys_status)
                    self.event(f"on ground, {why} -> ARM")
                    self._arm_cmd = self.cmds.submit(self.flavor.arm_command())
                    self._enter(Phase.ARMING)
                    return self._idle()
                self._gate_problem = problem
            if t - self.phase_t0 > cfg.preflight_timeout_s:
                why = self._gate_problem or (
                    "streams not answered"
                    if not streams_done
                    else "no EXTENDED_SYS_STATE/SYS_STATUS received"
                )
                self._finish(
                    f"not ready to arm after {cfg.preflight_timeout_s:g} s: {why}", failed=True
                )
                self.event(self.reason)
            return self._idle()
        if ph is Phase.ARMING:
            pc = self._arm_cmd
            if self.flavor.mode_before_arm and self.armed:  # mode already set: fly once armed
                self._enter(Phase.OFFBOARD)
            elif self.flavor.mode_before_arm and pc.state is CommandState.ACCEPTED:
                pass  # wait for the HEARTBEAT to show the vehicle armed
            elif pc.state is CommandState.ACCEPTED or self.armed:
                if self.setpoints_sent >= cfg.setpoints_before_offboard:
                    self._mode_cmd = self.cmds.submit(self.flavor.attitude_mode_command())
                    self._enter(Phase.OFFBOARD)
            elif pc.state.done:
                retry = self.flavor.arm_retryable(pc.result) or (pc.state is CommandState.TIMEOUT)
                if retry and t - self.phase_t0 < cfg.preflight_timeout_s:
                    if t - pc.done_s >= 1.0:
                        self._arm_cmd = self.cmds.submit(self.flavor.arm_command())
                else:
                    why = f": {self._prearm_text}" if self._prearm_text else ""
                    self._finish(f"arming refused ({pc.result_name}){why}", failed=True)
                    self.event(self.reason)
            return self._idle()
        if ph is Phase.OFFBOARD:
            pc = self._mode_cmd
            if pc.state is CommandState.ACCEPTED:
                self.event(f"{self.flavor.name} attitude control mode active: policy in control")
                self.control_t0 = t
                self._enter(Phase.FLYING)
                self.policy.reset(est)
                return self._fly(est)
            if pc.state.done:
                self.exit_code = EXIT_FAILED
                why = f": {self._warning_text}" if self._warning_text else ""
                self.reason = f"mode change refused ({pc.result_name}){why}"
                self.event(f"{self.reason} -> DISARM")
                self._begin_disarm()
            return self._idle()
        if ph is Phase.FLYING:
            return self._fly(est)
        if ph is Phase.LANDING:
            return self._landing(est)
        if ph is Phase.DISARMING:
            return self._disarming(est)
        return self._hold_last()

    def _check_state_source(self, est: Estimate) -> None:
        """A state source that lost its fix in flight (e.g. no marker for seconds) -> LAND."""
        problem = getattr(self.cfg.state_source, "problem", None)
        why = problem(est.time_s) if problem is not None else None
        if why and self.phase is Phase.FLYING:
            self.exit_code = EXIT_FAILED
            self.reason = why
            self._begin_land(why)

    def _hand_over_thrust_model(self) -> None:
        """Tell the policy what the autopilot's thrust means (see ``ThrustModel``), once."""
        configure = getattr(self.policy, "set_thrust_model", None)
        if configure is None:
            return
        model = self.flavor.thrust_model()
        if model is None:
            self.event(
                f"warning: no {self.flavor.HOVER_PARAM} from the autopilot: the policy keeps its "
                "built-in thrust numbers"
            )
            return
        configure(model)
        # no commas: the CSV log's event column keeps one event per ";"-separated part
        self.event(f"thrust model: hover {model.hover_norm:g} dead band {model.idle_norm:g} "
                   f"from {model.source}")  # fmt: skip

    def _arming_gate(self, est: Estimate) -> str | None:
        if not getattr(self.cfg.state_source, "ready", True):
            return "state source not ready (no vision fix yet)"
        if est.landed_state != mavlink.MAV_LANDED_STATE_ON_GROUND:
            name = LANDED_NAMES.get(est.landed_state, str(est.landed_state))
            return f"not on the ground (EXTENDED_SYS_STATE landed_state {name})"
        ok, why = prearm_ok(self.sys_status)
        if not ok:
            return f"{why}: {self._prearm_text}" if self._prearm_text else why
        return self.flavor.preflight_problem()

    def _mode_before_arm(self) -> str | None:
        """ArduPilot: put the vehicle in its attitude-control mode before arming."""
        pc = self._mode_cmd
        if pc is None or pc.state in (CommandState.FAILED, CommandState.TIMEOUT):
            if pc is not None:
                self.event(f"{pc.spec.name} {pc.result_name}: retrying")
            self._mode_cmd = self.cmds.submit(self.flavor.attitude_mode_command())
            self._hb_after_mode_ack = False
            return "setting the attitude-control mode"
        if pc.state is not CommandState.ACCEPTED or not self._hb_after_mode_ack:
            return "waiting for the attitude-control mode"
        if not self.flavor.is_attitude_mode(self.custom_mode):
            return f"vehicle reports mode {self.mode}, not the attitude-control mode"
        return None

    def _fly(self, est: Estimate) -> AttitudeThrust:
        t = est.time_s
        if self._hb_after_mode_ack and not self.flavor.is_attitude_mode(self.custom_mode):
            self.exit_code = EXIT_FAILED
            self.reason = f"vehicle left attitude control mode (now {self.mode})"
            self.event(f"{self.reason}: controller stops commanding, waits for landing")
            self._enter(Phase.LANDING)
            self._land_sent = True  # somebody else is in charge: do not command LAND
            return self._hold_last()
        if not self.armed and self._hb_after_mode_ack:
            self._finish("vehicle disarmed in flight", failed=True)
            self.event(self.reason)
            return self._idle()
        violation = self.safety.envelope_violation(est)
        if violation is None and not self.flavor.thrust_is_raw():
            # e.g. ArduPilot GUID_OPTIONS bit 3 cleared in flight (PARAM_VALUE broadcast):
            # our raw thrust would now be read as a climb-rate demand
            violation = "autopilot no longer reads thrust as raw thrust (GUID_OPTIONS) -> LAND"
        if violation is not None:
            self.exit_code = EXIT_FAILED
            self.reason = violation
            self._begin_land(violation)
            return self._hold_last()
        t_ctl = t - self.control_t0
        if self.cfg.duration_s is not None and t_ctl >= self.cfg.duration_s:
            self._begin_land(f"duration {self.cfg.duration_s:g} s reached")
            return self._hold_last()
        try:
            cmd, signals = self.policy.step(est, t_ctl)
            values = (cmd.roll_rad, cmd.pitch_rad, cmd.yaw_rad, cmd.thrust_norm)
            isfinite = math.isfinite
            if not (isfinite(values[0]) and isfinite(values[1]) and isfinite(values[2])
                    and isfinite(values[3])):  # fmt: skip
                raise ValueError(f"non-finite command {values}")
        except Exception as exc:
            self.exit_code = EXIT_FAILED
            self.reason = f"controller error: {type(exc).__name__}: {exc}"
            traceback.print_exc(file=self.out)
            self._begin_land(self.reason)
            return self._hold_last()
        self._signals = signals
        self._raw_thrust = cmd.thrust_norm
        cmd, notes = self.safety.clamp(cmd)
        for n in notes:
            self.event(n)
        return cmd

    def _landing(self, est: Estimate) -> AttitudeThrust:
        t = est.time_s
        pc = self._land_cmd
        if pc is not None and pc.state in (CommandState.FAILED, CommandState.TIMEOUT):
            if self._land_cmds:
                self._land_cmd = self.cmds.submit(self._land_cmds.pop(0))
            else:
                self.event("LAND refused by the autopilot: retrying")
                self._land_cmds = list(self.flavor.land_commands())
                self._land_cmd = self.cmds.submit(self._land_cmds.pop(0))
        if not self.armed and self._hb_seen_since(self.phase_t0):
            self._finish(self.reason or "landed", failed=False)
            self.event("landed and disarmed")
            return self._hold_last()
        if est.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND and (
            pc is None or pc.state is CommandState.ACCEPTED or self._land_sent
        ):
            self.event("on the ground -> DISARM")
            self._begin_disarm()
            return self._hold_last()
        if t - self.phase_t0 > self.cfg.land_timeout_s:
            self._finish(f"landing not finished within {self.cfg.land_timeout_s:g} s", failed=True)
            self.event(self.reason)
        return self._hold_last()

    def _hb_seen_since(self, t0: float) -> bool:
        return not math.isnan(self.last_hb_vehicle_s) and self.last_hb_vehicle_s >= t0

    def _disarming(self, est: Estimate) -> AttitudeThrust:
        t = est.time_s
        pc = self._disarm_cmd
        if (pc.state is CommandState.ACCEPTED) or (
            not self.armed and self._hb_seen_since(self.phase_t0)
        ):
            self.event("disarmed")
            self._finish(self.reason or "landed and disarmed", failed=False)
            return self._idle()
        if pc.state.done and t - pc.done_s >= 1.0:  # denied (e.g. still settling): retry
            self._disarm_cmd = self.cmds.submit(self.flavor.disarm_command())
        if t - self.phase_t0 > self.cfg.land_timeout_s:
            self._finish(f"disarm not confirmed within {self.cfg.land_timeout_s:g} s", failed=True)
            self.event(self.reason)
        return self._idle()

    def _blind_land(self) -> None:
        """Best effort when supervision is impossible: send LAND a few times, no waiting."""
        if self.conn is None or self.flavor is None or not self.armed:
            return
        try:
            for spec in self.flavor.land_commands()[:1]:
                for i in range(3):
                    send_command(self.conn.mav, self.target_system, self.target_component, spec, i)
        except OSError:
            pass
