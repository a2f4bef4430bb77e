"""QuadrotorFdm: JSBSim's ``smp_quad`` behind an SI / NED / FRD interface.

This is the only place where JSBSim units and frames are converted (ft -> m, lbf -> N,
slug -> kg). JSBSim's body axes are already FRD for u, v, w and p, q, r; its local frame is NED.
All property names used here are the constants below and are documented in ``aircraft/README.md``.

Speed: every property is resolved once to a JSBSim property node; the hot path calls the nodes'
bound ``get_double_value`` / ``set_double_value`` methods (measured ~0.16 us per access against
~0.24 us for ``fdm[name]`` and ~0.74 us for ``get_property_value``).
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

import numpy as np

from harness.dynamics.frames import (
    FT_TO_M,
    KG_TO_LB,
    LB_TO_KG,
    LBF_TO_N,
    M_TO_FT,
    N_TO_LBF,
    ecef_to_ned_matrix,
    quat_from_euler,
)
from harness.dynamics.state import (
    AttitudeMode,
    InnerLoopCommand,
    VehicleState,
    YawMode,
    fast_constructor,
)

# ---- command limits (documented in aircraft/README.md) -------------------------------------
MAX_TILT_RAD = math.radians(45.0)  # roll / pitch angle commands are clamped to +-this
MAX_BODY_RATE_RADPS = 6.0  # roll / pitch body-rate commands (body-rate attitude mode)
MAX_YAW_RATE_RADPS = 3.0  # yaw-rate command
ROTOR_RADIUS_M = 9.4 * 0.0254 / 2.0  # DJI 9450 prop
ROTOR_ABOVE_CG_M = 0.025
REST_AGL_M = 0.0633  # CG height above ground at rest (skids 6.5 cm below the CG, 1.7 mm sag)
GROUND_EFFECT_MAX_GAIN = 1.25

# ---- property names -------------------------------------------------------------------------
P_ROLL_CMD = "fcs/smp/roll-cmd-rad"
P_PITCH_CMD = "fcs/smp/pitch-cmd-rad"
P_YAW_CMD = "fcs/smp/yaw-cmd-rad"
P_YAW_RATE_CMD = "fcs/smp/yaw-rate-cmd-radps"
P_YAW_MODE = "fcs/smp/yaw-mode"
P_ATTITUDE_MODE = "fcs/smp/attitude-mode"
P_ROLL_RATE_CMD = "fcs/smp/roll-rate-cmd-radps"
P_PITCH_RATE_CMD = "fcs/smp/pitch-rate-cmd-radps"
P_THRUST_CMD = "fcs/smp/thrust-cmd-norm"
P_MOTOR_GAIN = tuple(f"fcs/smp/motor-gain-{i}" for i in range(1, 5))
P_MOTOR = tuple(f"fcs/smp/motor-{i}" for i in range(1, 5))
P_GE_GAIN = "fcs/smp/ground-effect-gain"
P_GE_FORCE = "fcs/smp/ground-effect-force-lbs"
P_GE_ENABLE = "fcs/smp/ground-effect-enable"
P_DEADBAND = "fcs/smp/deadband-norm"
P_PUSH = (
    "external_reactions/push-north/magnitude",
    "external_reactions/push-east/magnitude",
    "external_reactions/push-down/magnitude",
)
P_WIND = ("atmosphere/wind-north-fps", "atmosphere/wind-east-fps", "atmosphere/wind-down-fps")
P_PAYLOAD_LBS = "inertia/pointmass-weight-lbs[0]"

P_TIME = "simulation/sim-time-sec"
P_ECEF = ("position/ecef-x-ft", "position/ecef-y-ft", "position/ecef-z-ft")
P_VEL_NED = ("velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps")
P_EULER = ("attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad")
P_RATES = ("velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec")
P_SPECIFIC_FORCE = (
    "accelerations/a-pilot-x-ft_sec2",  # eyepoint = CG, so this is the CG's specific force
    "accelerations/a-pilot-y-ft_sec2",
    "accelerations/a-pilot-z-ft_sec2",
)
P_GRAVITY = "accelerations/gravity-ft_sec2"
P_AGL = "position/h-agl-ft"
P_LAT = "position/lat-geod-deg"
P_LON = "position/long-gc-deg"
P_ALT = "position/h-sl-ft"
P_PROP_FZ = "forces/fbz-prop-lbs"
# on_ground: a skid (BOGEY, has WOW) or any structure point (no WOW property) carries load
P_WOW = (
    *(f"gear/unit[{i}]/WOW" for i in range(4)),
    "forces/fbx-gear-lbs",
    "forces/fby-gear-lbs",
    "forces/fbz-gear-lbs",
)


@dataclass(frozen=True)
class FdmConfig:
    aircraft: str = "smp_quad"
    physics_hz: float = 360.0
    origin_lat_deg: float = 52.5134  # start point (ground level)
    origin_lon_deg: float = 13.3266
    origin_alt_msl_m: float = 50.0


_STATE_FIELDS = tuple(f.name for f in dataclasses.fields(VehicleState))
_FAST_FIELDS = (
    "time_s", "pos_ned_m", "vel_ned_mps", "accel_ned_mps2", "quat_wxyz", "euler_rad",
    "rates_frd_radps", "specific_force_frd_mps2", "agl_m", "lat_deg", "lon_deg", "alt_msl_m",
    "motor_cmd_norm", "thrust_n", "ground_effect_gain", "on_ground", "extra",
)  # fmt: skip


# VehicleState's frozen-dataclass __init__ costs ~9 us per state (object.__setattr__ per field);
# the fast constructor writes the slots directly. The normal constructor if state() no longer
# passes the fields in VehicleState's order (e.g. fields added to state.py).
_build_state = fast_constructor(VehicleState) if _STATE_FIELDS == _FAST_FIELDS else VehicleState


_COMMAND_FLOATS = (
    "roll_rad", "pitch_rad", "yaw_rad", "yaw_rate_radps", "thrust_norm", "roll_rate_radps",
    "pitch_rate_radps",
)  # fmt: skip


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class QuadrotorFdm:
    """JSBSim quadrotor, starting on the ground at rest at the configured origin.

    ``pos_ned_m`` is zero at the initial rest pose (CG at start); ``agl_m`` is the CG height
    above the ground (``REST_AGL_M`` ~ 0.063 m at rest).
    """

    def __init__(self, config: FdmConfig = FdmConfig()) -> None:
        import jsbsim  # local import keeps `import harness.dynamics` cheap

        from aircraft import AIRCRAFT_DIR

        if not (math.isfinite(config.physics_hz) and config.physics_hz > 0):
            raise ValueError(f"physics_hz must be positive, got {config.physics_hz!r}")
        self.config = config
        self.dt_s: float = 1.0 / config.physics_hz
        os.environ.setdefault("JSBSIM_DEBUG", "0")  # no banner / load chatter
        fdm = jsbsim.FGFDMExec(root_dir=jsbsim.get_default_root_dir())
        fdm.set_debug_level(0)
        fdm.set_aircraft_path(str(AIRCRAFT_DIR))
        if not fdm.load_model(config.aircraft):
            raise RuntimeError(f"JSBSim could not load aircraft {config.aircraft!r}")
        fdm.set_dt(self.dt_s)
        fdm["ic/lat-geod-deg"] = config.origin_lat_deg
        fdm["ic/long-gc-deg"] = config.origin_lon_deg
        fdm["ic/terrain-elevation-ft"] = config.origin_alt_msl_m * M_TO_FT
        fdm["ic/h-agl-ft"] = REST_AGL_M * M_TO_FT
        for p in ("ic/u-fps", "ic/v-fps", "ic/w-fps", "ic/p-rad_sec", "ic/q-rad_sec"):
            fdm[p] = 0.0
        fdm["ic/r-rad_sec"] = 0.0
        fdm["ic/phi-deg"] = 0.0
        fdm["ic/theta-deg"] = 0.0
        fdm["ic/psi-true-deg"] = 0.0
        if not fdm.run_ic():
            raise RuntimeError("JSBSim run_ic failed")
        self._fdm = fdm
        self._run = fdm.run
        pm = fdm.get_property_manager()

        def node(name: str):
            n = pm.get_node(name)
            if n is None:
                raise RuntimeError(f"property {name!r} missing from aircraft {config.aircraft!r}")
            return n

        self._node = node
        # setters
        s = lambda name: node(name).set_double_value  # noqa: E731
        self._set_cmd = tuple(
            s(n)
            for n in (
                P_ROLL_CMD,
                P_PITCH_CMD,
                P_YAW_CMD,
                P_YAW_RATE_CMD,
                P_THRUST_CMD,
                P_YAW_MODE,
                P_ATTITUDE_MODE,
                P_ROLL_RATE_CMD,
                P_PITCH_RATE_CMD,
            )
        )
        self._set_motor_gain = tuple(s(n) for n in P_MOTOR_GAIN)
        self._set_push = tuple(s(n) for n in P_PUSH)
        self._set_wind = tuple(s(n) for n in P_WIND)
        self._set_payload = s(P_PAYLOAD_LBS)
        # getters, in the order state() unpacks them
        g = lambda name: node(name).get_double_value  # noqa: E731
        self._get_time = g(P_TIME)
        self._get = tuple(
            g(n)
            for n in (
                *P_ECEF,
                *P_VEL_NED,
                *P_EULER,
                *P_RATES,
                *P_SPECIFIC_FORCE,
                P_GRAVITY,
                P_AGL,
                P_LAT,
                P_LON,
                P_ALT,
                *P_MOTOR,
                P_PROP_FZ,
                P_GE_FORCE,
                P_GE_GAIN,
            )
        )
        self._get_wow = tuple(g(n) for n in P_WOW)
        # local NED origin: the CG at the initial rest pose
        self._ecef0 = np.array([g(n)() for n in P_ECEF]) * FT_TO_M
        lat0 = math.radians(g(P_LAT)())
        lon0 = math.radians(g(P_LON)())
        self._c_ecef_ned = tuple(
            tuple(float(v) for v in row) for row in ecef_to_ned_matrix(lat0, lon0)
        )
        self._ecef0_t = tuple(float(v) for v in self._ecef0)
        self.last_command: InnerLoopCommand = InnerLoopCommand()

    # ---- time ---------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self._get_time()

    # ---- inputs -------------------------------------------------------------------------
    def command(self, cmd: InnerLoopCommand) -> None:
        """Validate (finite, known modes), clamp to the documented limits and write to the FCS."""
        roll, pitch, yaw = float(cmd.roll_rad), float(cmd.pitch_rad), float(cmd.yaw_rad)
        yaw_rate, thrust = float(cmd.yaw_rate_radps), float(cmd.thrust_norm)
        roll_rate, pitch_rate = float(cmd.roll_rate_radps), float(cmd.pitch_rate_radps)
        if not math.isfinite(roll + pitch + yaw + yaw_rate + thrust + roll_rate + pitch_rate):
            # the sum is finite iff every term is (finite overflow aside): name the culprit
            for name in _COMMAND_FLOATS:
                _finite(name, getattr(cmd, name))
        yaw_mode = int(cmd.yaw_mode)
        att_mode = int(cmd.attitude_mode)
        if yaw_mode not in (YawMode.ANGLE, YawMode.RATE):
            raise ValueError(f"yaw_mode must be 0 or 1, got {cmd.yaw_mode!r}")
        if att_mode not in (AttitudeMode.ANGLE, AttitudeMode.BODY_RATE):
            raise ValueError(f"attitude_mode must be 0 or 1, got {cmd.attitude_mode!r}")
        t = self._set_cmd
        t[0](_clamp(roll, -MAX_TILT_RAD, MAX_TILT_RAD))
        t[1](_clamp(pitch, -MAX_TILT_RAD, MAX_TILT_RAD))
        t[2]((yaw + math.pi) % (2.0 * math.pi) - math.pi)
        t[3](_clamp(yaw_rate, -MAX_YAW_RATE_RADPS, MAX_YAW_RATE_RADPS))
        t[4](_clamp(thrust, 0.0, 1.0))
        t[5](float(yaw_mode))
        t[6](float(att_mode))
        t[7](_clamp(roll_rate, -MAX_BODY_RATE_RADPS, MAX_BODY_RATE_RADPS))
        t[8](_clamp(pitch_rate, -MAX_BODY_RATE_RADPS, MAX_BODY_RATE_RADPS))
        self.last_command = cmd

    def step(self, n_steps: int = 1) -> None:
        """Advance ``n_steps`` physics steps of ``dt_s``."""
        run = self._run
        for _ in range(n_steps):
            run()

    def set_external_force_ned(self, force_ned_n) -> None:
        """Apply a force [N] in the local NED frame at the CG, held until changed."""
        fn, fe, fd = (_finite(f"force_ned_n[{i}]", v) for i, v in enumerate(force_ned_n))
        self._set_push[0](fn * N_TO_LBF)
        self._set_push[1](fe * N_TO_LBF)
        self._set_push[2](fd * N_TO_LBF)

    def set_wind_ned(self, wind_ned_mps) -> None:
        """Steady wind [m/s] in NED (the velocity of the air mass)."""
        for i, v in enumerate(wind_ned_mps):
            self._set_wind[i](_finite(f"wind_ned_mps[{i}]", v) * M_TO_FT)

    def set_motor_gain(self, index: int, gain: float) -> None:
        """Scale motor ``index`` (0 FR, 1 AL, 2 FL, 3 AR) after the lag: 1 nominal, 0 out."""
        if not 0 <= int(index) < 4:
            raise ValueError(f"motor index must be 0..3, got {index!r}")
        self._set_motor_gain[int(index)](_clamp(_finite("gain", gain), 0.0, 1.0))

    def set_mass_kg(self, extra_payload_kg: float) -> None:
        """Set the payload [kg] carried at the CG (0 = the bare 1.4 kg vehicle)."""
        m = _finite("extra_payload_kg", extra_payload_kg)
        if m < 0.0:
            raise ValueError(f"extra_payload_kg must be >= 0, got {extra_payload_kg!r}")
        self._set_payload(m * KG_TO_LB)

    # ---- raw access (tests, scenarios, debugging; not for the hot loop) ---------------------
    @property
    def jsbsim_exec(self):
        """The underlying ``jsbsim.FGFDMExec`` (benchmarks and debugging only)."""
        return self._fdm

    def get_property(self, name: str) -> float:
        return self._node(name).get_double_value()

    def set_property(self, name: str, value: float) -> None:
        self._node(name).set_double_value(float(value))

    @property
    def mass_kg(self) -> float:
        return self.get_property("inertia/weight-lbs") * LB_TO_KG

    # ---- outputs ------------------------------------------------------------------------
    def state(self) -> VehicleState:
        (
            ex, ey, ez, vn, ve, vd, phi, theta, psi, p, q, r, ax, ay, az, grav, agl,
            lat, lon, alt, m1, m2, m3, m4, prop_fz, ge_force, ge_gain,
        ) = [f() for f in self._get]  # fmt: skip
        c = self._c_ecef_ned
        x0, y0, z0 = self._ecef0_t
        dx, dy, dz = ex * FT_TO_M - x0, ey * FT_TO_M - y0, ez * FT_TO_M - z0
        w, x, y, z = quat_from_euler(phi, theta, psi)  # body -> NED from JSBSim's ZYX Euler
        fx, fy, fz = ax * FT_TO_M, ay * FT_TO_M, az * FT_TO_M
        # kinematic acceleration NED = R(q) f + g
        an = (1 - 2 * (y * y + z * z)) * fx + 2 * (x * y - w * z) * fy + 2 * (x * z + w * y) * fz
        ae = 2 * (x * y + w * z) * fx + (1 - 2 * (x * x + z * z)) * fy + 2 * (y * z - w * x) * fz
        ad = (
            2 * (x * z - w * y) * fx
            + 2 * (y * z + w * x) * fy
            + (1 - 2 * (x * x + y * y)) * fz
            + grav * FT_TO_M
        )
        on_ground = False
        for f in self._get_wow:
            if f() != 0.0:
                on_ground = True
                break
        # All vectors in one array, handed out as views (one conversion instead of eight).
        v = np.array(
            (
                c[0][0] * dx + c[0][1] * dy + c[0][2] * dz,
                c[1][0] * dx + c[1][1] * dy + c[1][2] * dz,
                c[2][0] * dx + c[2][1] * dy + c[2][2] * dz,
                vn * FT_TO_M,
                ve * FT_TO_M,
                vd * FT_TO_M,
                an, ae, ad,
                w, x, y, z,
                phi, theta, psi - 2.0 * math.pi if psi > math.pi else psi,
                p, q, r,
                fx, fy, fz,
                m1, m2, m3, m4,
            )
        )  # fmt: skip
        return _build_state(
            self._get_time(),
            v[0:3],
            v[3:6],
            v[6:9],
            v[9:13],
            v[13:16],
            v[16:19],
            v[19:22],
            agl * FT_TO_M,
            lat,
            lon,
            alt * FT_TO_M,
            v[22:26],
            (ge_force - prop_fz) * LBF_TO_N,
            ge_gain,
            on_ground,
            {},
        )
