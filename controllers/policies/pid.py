"""PID baseline: altitude hold on thrust, lateral position hold via roll/pitch, yaw hold.

Vertical axis (all in physical units, then one conversion to normalised thrust)::

    alt_ref   rate-limited ramp from the take-off height to the setpoint (max climb / descent rate)
    a_z       = kp_alt * (alt_ref - agl) + ki_alt * integral + kd_alt * (climb_ref - climb)
    thrust    = (hover_thrust + a_z * (hover_thrust - thrust_offset) / g) / (cos(roll) cos(pitch))

Derivative on the measured climb rate, not on the differentiated error, so setpoint steps and
rangefinder quantisation do not kick. While the height comes from the rangefinder, the climb
rate is the rangefinder's too: a complementary filter of the range and the autopilot's velocity
(:class:`HeightObserver`). The autopilot's own vertical velocity can disagree with
its rangefinder by 0.1-0.2 m/s for seconds (PX4 SIH's baro-driven EKF does), and the D term
turns such a bias into a standing height error of ``kd / kp`` times it. The thrust model is linear
around hover: the aircraft's thrust grows from the dead band edge ``thrust_offset`` (props idle
below it) to the hover command ``hover_thrust``, so one m/s^2 costs
``(hover_thrust - thrust_offset) / g`` of normalised thrust. The integrator absorbs the error of
that model (mass, battery, ground effect). Anti-windup: the integral is clamped to
``+-i_limit_mps2`` and frozen while the output saturates in the direction of the error; it is also
frozen on the ground below the dead band edge.

Lateral axes (cascade, saturated at each level)::

    v_ref   = clamp(kp_pos * (p_sp - p), max_speed_mps)           NED north/east
    a_ref   = kp_vel * (v_ref - v) + ki_vel * integral            clamped to g * tan(max_tilt)
    pitch   = -atan(a_fwd / g), roll = atan(a_right / g)          a rotated into the yaw frame

Yaw: hold ``yaw_sp_rad`` (default: the heading when the policy takes control).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..frames import GRAVITY_MPS2
from .base import REFERENCE_THRUST, AttitudeThrust, ThrustModel

#: Dead-band edge of our aircraft (aircraft/README.md: c <= 0.40 idles the props).
DEFAULT_THRUST_OFFSET = REFERENCE_THRUST.idle_norm
#: Hover command of our aircraft out of ground effect (aircraft/README.md: 0.627; the PID's
#: integrator settled at 0.626 in the noise-free lockstep hover at 2 m).
DEFAULT_HOVER_THRUST = REFERENCE_THRUST.hover_norm


@dataclass(frozen=True, slots=True)
class AltitudeGains:
    """Vertical loop. kp [1/s^2], ki [1/s^3], kd [1/s], limits in m/s^2 and m/s."""

    kp: float = 4.0
    ki: float = 1.5
    kd: float = 3.2
    i_limit_mps2: float = 3.0  # integral contribution bound
    accel_limit_mps2: float = 6.0  # |a_z| demand bound before conversion to thrust
    climb_rate_mps: float = 0.8  # reference ramp up
    descent_rate_mps: float = 0.5  # reference ramp down


@dataclass(frozen=True, slots=True)
class LateralGains:
    """Horizontal loops. kp_pos [1/s], kp_vel [1/s], ki_vel [1/s^2]."""

    kp_pos: float = 1.0
    max_speed_mps: float = 1.0
    kp_vel: float = 2.0
    ki_vel: float = 0.4
    i_limit_mps2: float = 1.0
    max_tilt_deg: float = 15.0


@dataclass(frozen=True, slots=True)
class PidConfig:
    """Setpoints and gains. Heights are above ground (the estimate's ``agl_m``)."""

    alt_sp_m: float = 2.0
    north_sp_m: float = 0.0
    east_sp_m: float = 0.0
    yaw_sp_rad: float | None = None  # None: hold the heading at take-over
    # None: what the autopilot reports (set_thrust_model), else our F450's numbers
    thrust_offset: float | None = None  # dead-band edge [0..1]
    hover_thrust: float | None = None  # feed-forward at hover [0..1]
    thrust_min: float = 0.0
    thrust_max: float = 0.9
    altitude: AltitudeGains = field(default_factory=AltitudeGains)
    lateral: LateralGains = field(default_factory=LateralGains)


class HeightObserver:
    """Climb rate consistent with the rangefinder: the autopilot's velocity for the changes,
    the rangefinder's height for the level.

    A second-order complementary filter (bandwidth ``omega_radps``, critically damped): it
    predicts with the *increments* of the autopilot's vertical velocity (smooth: the autopilot
    fused IMU and GPS into it) and corrects with the height error, so that velocity's errors
    below the bandwidth wash out while its detail above stays, and the rangefinder's 1 cm steps
    are smoothed. PX4 SIH's EKF velocity errs at 0.1-0.4 Hz: at 2 rad/s its height error still
    reached 0.16 m, at 6 rad/s 0.05 m. (The raw IMU would do for the prediction too, but SIH's
    accelerometer noise of 1.4 m/s^2 made the climb rate noisier than the bias it removes.)
    """

    def __init__(self, omega_radps: float = 6.0) -> None:
        self.k_height = 2.0 * omega_radps  # [1/s]
        self.k_climb = omega_radps * omega_radps  # [1/s^2]
        self.height_m: float | None = None
        self.climb_mps = 0.0
        self._prev_autopilot_climb = 0.0

    def reset(self) -> None:
        self.height_m = None

    def update(self, height_m: float, autopilot_climb_mps: float, dt: float) -> float:
        """One step; returns the climb rate [m/s] (the autopilot's own at the first call)."""
        if self.height_m is None:
            self.height_m = height_m
            self.climb_mps = self._prev_autopilot_climb = autopilot_climb_mps
            return self.climb_mps
        dv = autopilot_climb_mps - self._prev_autopilot_climb
        self._prev_autopilot_climb = autopilot_climb_mps
        v = self.climb_mps + dv
        h = self.height_m + dt * 0.5 * (self.climb_mps + v)
        err = height_m - h
        self.height_m = h + dt * self.k_height * err
        self.climb_mps = v + dt * self.k_climb * err
        return self.climb_mps


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def ramp(current: float, target: float, up_rate: float, down_rate: float, dt: float) -> float:
    """Move ``current`` toward ``target`` at most ``up_rate`` / ``down_rate`` per second."""
    if target > current:
        return min(target, current + up_rate * dt)
    return max(target, current - down_rate * dt)


def accel_to_tilt(a_n: float, a_e: float, yaw: float) -> tuple[float, float]:
    """Horizontal NED acceleration demand -> (roll, pitch) [rad] at heading ``yaw``.

    FRD body: positive pitch (nose up) accelerates backwards, positive roll (right side down)
    accelerates to the right.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    a_fwd = c * a_n + s * a_e
    a_right = -s * a_n + c * a_e
    pitch = -math.atan2(a_fwd, GRAVITY_MPS2)
    roll = math.atan2(a_right * math.cos(pitch), GRAVITY_MPS2)
    return roll, pitch


def thrust_from_accel(
    a_z_up: float, hover_thrust: float, thrust_offset: float, roll: float, pitch: float
) -> float:
    """Normalised thrust for an upward acceleration demand, tilt-compensated."""
    per_mps2 = (hover_thrust - thrust_offset) / GRAVITY_MPS2
    tilt_c = max(0.5, math.cos(roll) * math.cos(pitch))
    return thrust_offset + (hover_thrust - thrust_offset + a_z_up * per_mps2) / tilt_c


class PidPolicy:
    """The PID baseline as a :class:`~controllers.policies.base.Policy`."""

    signal_names = (
        "alt_sp_m", "alt_ref_m", "alt_err_m", "alt_p", "alt_i", "alt_d", "az_cmd_mps2",
        "vn_ref_mps", "ve_ref_mps", "an_cmd_mps2", "ae_cmd_mps2", "yaw_sp_rad",
    )  # fmt: skip

    def __init__(self, config: PidConfig | None = None) -> None:
        self.cfg = config or PidConfig()
        self.thrust_model = REFERENCE_THRUST
        self._hover, self._offset = self._thrust_numbers()
        self.height_obs = HeightObserver()
        self._t_prev: float | None = None
        self.alt_ref = 0.0
        self.alt_i = 0.0
        self.vel_i = [0.0, 0.0]
        self.yaw_sp = 0.0
        self._last_thrust = 0.0

    def _thrust_numbers(self) -> tuple[float, float]:
        """(hover, dead-band edge): the options where given, else the vehicle's model."""
        c, m = self.cfg, self.thrust_model
        return (
            m.hover_norm if c.hover_thrust is None else c.hover_thrust,
            m.idle_norm if c.thrust_offset is None else c.thrust_offset,
        )

    def set_thrust_model(self, model: ThrustModel) -> None:
        """The autopilot's thrust model (see :class:`~controllers.policies.base.ThrustModel`);
        ``--hover-thrust`` / ``--thrust-offset`` given on the command line still win."""
        self.thrust_model = model
        self._hover, self._offset = self._thrust_numbers()

    def reset(self, estimate) -> None:
        self._t_prev = None
        self.height_obs.reset()
        self.alt_ref = estimate.agl_m
        self.alt_i = 0.0
        self.vel_i = [0.0, 0.0]
        y = self.cfg.yaw_sp_rad
        self.yaw_sp = float(estimate.euler_rad[2]) if y is None else y
        self._last_thrust = 0.0

    def close(self) -> None:
        pass

    def step(self, est, t_s: float) -> tuple[AttitudeThrust, dict[str, float]]:
        cfg = self.cfg
        dt = self._advance(t_s)
        agl = est.agl_m
        err, p_term, i_term, d_term, a_z = self._vertical(est, agl, dt)
        roll, pitch, vn_ref, ve_ref, a_n, a_e = self._lateral(est, agl, dt)
        thrust = thrust_from_accel(a_z, self._hover, self._offset, roll, pitch)
        thrust = clamp(thrust, cfg.thrust_min, cfg.thrust_max)
        self._last_thrust = thrust
        signals = {
            "alt_sp_m": cfg.alt_sp_m, "alt_ref_m": self.alt_ref, "alt_err_m": err,
            "alt_p": p_term, "alt_i": i_term, "alt_d": d_term, "az_cmd_mps2": a_z,
            "vn_ref_mps": vn_ref, "ve_ref_mps": ve_ref, "an_cmd_mps2": a_n, "ae_cmd_mps2": a_e,
            "yaw_sp_rad": self.yaw_sp,
        }  # fmt: skip
        return AttitudeThrust(roll, pitch, self.yaw_sp, thrust), signals

    def attitude_step(self, est, t_s: float) -> tuple[float, float, float]:
        """(roll, pitch, yaw) of the lateral position hold alone, for a policy that commands
        thrust itself (``fly smp``): :meth:`step` without the altitude loop, whose state the
        lateral hold does not read."""
        dt = self._advance(t_s)
        roll, pitch, *_ = self._lateral(est, est.agl_m, dt)
        return roll, pitch, self.yaw_sp

    def _advance(self, t_s: float) -> float:
        """The time step since the last call [s], bounded to 0..0.2 s."""
        dt = 0.0 if self._t_prev is None else max(0.0, t_s - self._t_prev)
        self._t_prev = t_s
        return min(dt, 0.2)  # a gap in the samples must not dump a huge integral step

    def _vertical(self, est, agl: float, dt: float) -> tuple[float, float, float, float, float]:
        """Altitude loop: (error, P, I, D, a_z demand) [m, m/s^2]."""
        cfg = self.cfg
        ga = cfg.altitude
        climb = -float(est.vel_ned_mps[2])
        if est.agl_from_range:
            climb = self.height_obs.update(agl, climb, dt)
        else:
            self.height_obs.reset()
        self.alt_ref = ramp(self.alt_ref, cfg.alt_sp_m, ga.climb_rate_mps, ga.descent_rate_mps, dt)
        if self.alt_ref == cfg.alt_sp_m:
            climb_ref = 0.0
        elif cfg.alt_sp_m > self.alt_ref:
            climb_ref = ga.climb_rate_mps
        else:
            climb_ref = -ga.descent_rate_mps
        err = self.alt_ref - agl
        p_term = ga.kp * err
        d_term = ga.kd * (climb_ref - climb)
        saturated_up = self._last_thrust >= cfg.thrust_max and err > 0
        saturated_dn = self._last_thrust <= cfg.thrust_min and err < 0
        on_ground_idle = self._last_thrust < self._offset and err > 0 and agl < 0.3
        if not (saturated_up or saturated_dn or on_ground_idle) and ga.ki > 0:
            self.alt_i += err * dt
            lim = ga.i_limit_mps2 / ga.ki
            self.alt_i = clamp(self.alt_i, -lim, lim)
        i_term = ga.ki * self.alt_i
        a_z = clamp(p_term + i_term + d_term, -ga.accel_limit_mps2, ga.accel_limit_mps2)
        return err, p_term, i_term, d_term, a_z

    def _lateral(
        self, est, agl: float, dt: float
    ) -> tuple[float, float, float, float, float, float]:
        """Position -> velocity -> acceleration cascade: (roll, pitch, vn_ref, ve_ref, a_n, a_e)."""
        cfg = self.cfg
        gl = cfg.lateral
        pn, pe = float(est.pos_ned_m[0]), float(est.pos_ned_m[1])
        vn, ve = float(est.vel_ned_mps[0]), float(est.vel_ned_mps[1])
        vn_ref = gl.kp_pos * (cfg.north_sp_m - pn)
        ve_ref = gl.kp_pos * (cfg.east_sp_m - pe)
        sp = math.hypot(vn_ref, ve_ref)
        if sp > gl.max_speed_mps:
            vn_ref *= gl.max_speed_mps / sp
            ve_ref *= gl.max_speed_mps / sp
        a_max = GRAVITY_MPS2 * math.tan(math.radians(gl.max_tilt_deg))
        airborne = agl > 0.15
        en, ee = vn_ref - vn, ve_ref - ve
        if airborne and gl.ki_vel > 0:
            ilim = gl.i_limit_mps2 / gl.ki_vel
            self.vel_i[0] = clamp(self.vel_i[0] + en * dt, -ilim, ilim)
            self.vel_i[1] = clamp(self.vel_i[1] + ee * dt, -ilim, ilim)
        a_n = gl.kp_vel * en + gl.ki_vel * self.vel_i[0]
        a_e = gl.kp_vel * ee + gl.ki_vel * self.vel_i[1]
        a_h = math.hypot(a_n, a_e)
        if a_h > a_max:
            a_n *= a_max / a_h
            a_e *= a_max / a_h
        if not airborne:  # no tilting on the ground: it only scrapes the gear
            a_n = a_e = 0.0
        roll, pitch = accel_to_tilt(a_n, a_e, self.yaw_sp)
        return roll, pitch, vn_ref, ve_ref, a_n, a_e
