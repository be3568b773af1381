"""PX4-shaped onboard control loops on plain floats, in world NED / body FRD.

Each loop is a pure object with explicit state (integrators, previous
measurements) and ``update(..., dt)``; the scheduler (fc/onboard.py) runs
each at its own rate. Shapes follow PX4:

- :class:`PositionControl` (mc_pos_control): P on position -> velocity
  setpoint (+ feed-forward, speed limits), PID on velocity -> acceleration,
  acceleration -> thrust vector with a tilt limit -> attitude + collective
  thrust (PX4 ``bodyzToAttitude``).
- :class:`AttitudeControl` (mc_att_control): quaternion error P control to
  body-rate setpoint, with per-axis rate limits.
- :class:`RateControl` (mc_rate_control): PID on body rates with the integral
  clamped and frozen while the mixer saturates (anti-windup); output torque
  [N m] = inertia * angular-acceleration demand.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from quadcore.airframe import VehicleParams
from quadcore.rotations import quat_conj, quat_mul
from sim_bridge.config import GainsSpec

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


class StateNed(NamedTuple):
    """The vehicle state as the FC sees it (world NED, body FRD, SI); built once per
    physics step (a NamedTuple: a third of a frozen dataclass's construction cost)."""

    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    q_ned_frd: Quat
    omega_frd_rad_s: Vec3


def yaw_of(q: Quat) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_from_rotation_columns(xb: Vec3, yb: Vec3, zb: Vec3) -> Quat:
    """Quaternion of the rotation matrix with columns xb, yb, zb (Shepperd's method)."""
    m00, m10, m20 = xb
    m01, m11, m21 = yb
    m02, m12, m22 = zb
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return q


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(v: Vec3) -> Vec3:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n)


def body_z_to_attitude(z_body_ned: Vec3, yaw_rad: float) -> Quat:
    """PX4 bodyzToAttitude: attitude whose FRD z axis is ``z_body_ned`` with the given yaw."""
    zb = _unit(z_body_ned)
    x_c = (math.cos(yaw_rad), math.sin(yaw_rad), 0.0)
    yb = _cross(zb, x_c)
    n = math.sqrt(yb[0] ** 2 + yb[1] ** 2 + yb[2] ** 2)
    if n < 1e-6:  # thrust horizontal along the yaw direction: pick any consistent y
        yb = (0.0, 1.0, 0.0)
    else:
        yb = (yb[0] / n, yb[1] / n, yb[2] / n)
    xb = _cross(yb, zb)
    return quat_from_rotation_columns(xb, yb, zb)


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class PositionControl:
    """Position/velocity cascade -> (q_sp_ned_frd, thrust_norm)."""

    def __init__(self, gains: GainsSpec, params: VehicleParams) -> None:
        self.g = gains
        self.mass_kg = params.mass_kg
        self.gravity = params.gravity_m_s2
        self.thrust_max_N = params.thrust_max_N
        self.reset()

    def reset(self) -> None:
        self.vel_int: list[float] = [0.0, 0.0, 0.0]
        self.vel_prev: Vec3 | None = None

    def update(
        self,
        state: StateNed,
        pos_sp: tuple[float | None, float | None, float | None],
        vel_ff: tuple[float | None, float | None, float | None],
        yaw_sp_rad: float,
        dt: float,
        acc_ff: Vec3 | None = None,
    ) -> tuple[Quat, float]:
        g = self.g
        kp = (g.position_p_1_s.x, g.position_p_1_s.y, g.position_p_1_s.z)
        kv = (g.velocity_p_1_s.x, g.velocity_p_1_s.y, g.velocity_p_1_s.z)
        ki = (g.velocity_i_1_s2.x, g.velocity_i_1_s2.y, g.velocity_i_1_s2.z)
        kd = (g.velocity_d.x, g.velocity_d.y, g.velocity_d.z)
        vel_sp = []
        for i in range(3):
            v = vel_ff[i] or 0.0
            if pos_sp[i] is not None:
                v += kp[i] * (pos_sp[i] - state.pos_ned_m[i])
            vel_sp.append(v)
        vxy = math.hypot(vel_sp[0], vel_sp[1])
        if vxy > g.max_speed_xy_m_s:
            s = g.max_speed_xy_m_s / vxy
            vel_sp[0] *= s
            vel_sp[1] *= s
        vel_sp[2] = _clamp(vel_sp[2], -g.max_speed_up_m_s, g.max_speed_down_m_s)
        vel = state.vel_ned_m_s
        acc_meas = (
            (0.0, 0.0, 0.0)
            if self.vel_prev is None or dt <= 0.0
            else tuple((v - p) / dt for v, p in zip(vel, self.vel_prev, strict=True))
        )
        self.vel_prev = vel
        acc = []
        lim = g.velocity_integral_limit_m_s2
        for i in range(3):
            e = vel_sp[i] - vel[i]
            self.vel_int[i] = _clamp(self.vel_int[i] + ki[i] * e * dt, -lim, lim)
            acc.append(kv[i] * e + self.vel_int[i] - kd[i] * acc_meas[i])
        if acc_ff is not None:  # acceleration feed-forward (ArduCopter GUIDED targets)
            acc = [acc[0] + acc_ff[0], acc[1] + acc_ff[1], acc[2] + acc_ff[2]]
        # specific force demand f = a - g (NED, g points down); thrust along -z_body
        f = [acc[0], acc[1], acc[2] - self.gravity]
        f[2] = min(f[2], -0.1 * self.gravity)  # always some upward thrust
        fxy = math.hypot(f[0], f[1])
        fxy_max = -f[2] * math.tan(g.max_tilt_rad)
        if fxy > fxy_max:
            s = fxy_max / fxy
            f[0] *= s
            f[1] *= s
        fn = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
        q_sp = body_z_to_attitude((-f[0] / fn, -f[1] / fn, -f[2] / fn), yaw_sp_rad)
        thrust_norm = _clamp(self.mass_kg * fn / self.thrust_max_N, 0.0, 1.0)
        return q_sp, thrust_norm


def angle_boost(thrust_norm: float, cos_tilt: float, cos_tilt_target: float) -> float:
    """ArduCopter's angle boost (AC_AttitudeControl_Multi::get_throttle_boosted):
    the collective divided by the cosine of the target tilt (held to 0.1..1) and
    faded out between 84 and 90 deg of the current tilt (10 cos, held to 0..1)."""
    inverted = _clamp(10.0 * cos_tilt, 0.0, 1.0)
    return thrust_norm * inverted / _clamp(cos_tilt_target, 0.1, 1.0)


def cos_tilt_of(q: Quat) -> float:
    """cos of the angle between body z and world z (= cos roll cos pitch)."""
    return 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])


class VerticalControl:
    """Altitude from a climb-rate demand (ArduCopter's
    ``set_pos_target_U_from_climb_rate`` + ``update_U_controller`` shape): the z
    target moves at the demanded rate, P on its error -> vertical velocity, PI on
    that -> vertical acceleration -> collective thrust along world z (the caller
    applies the tilt compensation). NED: up is -z."""

    def __init__(self, gains: GainsSpec, params: VehicleParams) -> None:
        self.g = gains
        self.mass_kg = params.mass_kg
        self.gravity = params.gravity_m_s2
        self.thrust_max_N = params.thrust_max_N
        self.reset(None)

    def reset(self, z_ned_m: float | None) -> None:
        self.z_target: float | None = z_ned_m
        self.vel_int = 0.0

    def update(self, state: StateNed, climb_rate_m_s: float, dt: float) -> float:
        """Collective thrust [0, 1] along world z for a climb rate [m/s] (up +)."""
        g = self.g
        z = state.pos_ned_m[2]
        if self.z_target is None:
            self.z_target = z
        self.z_target -= climb_rate_m_s * dt
        vz_sp = -climb_rate_m_s + g.position_p_1_s.z * (self.z_target - z)
        vz_sp = _clamp(vz_sp, -g.max_speed_up_m_s, g.max_speed_down_m_s)
        e = vz_sp - state.vel_ned_m_s[2]
        lim = g.velocity_integral_limit_m_s2
        self.vel_int = _clamp(self.vel_int + g.velocity_i_1_s2.z * e * dt, -lim, lim)
        acc_down = g.velocity_p_1_s.z * e + self.vel_int
        thrust = self.mass_kg * max(self.gravity - acc_down, 0.1 * self.gravity)
        return _clamp(thrust / self.thrust_max_N, 0.0, 1.0)


class AttitudeControl:
    """Quaternion P control: rate_sp = 2 K sign(q_e.w) q_e.xyz, q_e = q^-1 q_sp (FRD)."""

    def __init__(self, gains: GainsSpec) -> None:
        self.k = (gains.attitude_p_1_s.x, gains.attitude_p_1_s.y, gains.attitude_p_1_s.z)
        r = gains.max_rate_rad_s
        self.max_rate = (r.x, r.y, r.z)

    def update(self, q_ned_frd: Quat, q_sp_ned_frd: Quat, yaw_rate_ff_rad_s: float = 0.0) -> Vec3:
        qe = quat_mul(quat_conj(q_ned_frd), q_sp_ned_frd)
        s = 2.0 if qe[0] >= 0.0 else -2.0  # the shorter way round
        kx, ky, kz = self.k
        mx, my, mz = self.max_rate
        # per axis (x, y, z written out: this runs every attitude step)
        rx = s * qe[1] * kx
        ry = s * qe[2] * ky
        rz = s * qe[3] * kz + yaw_rate_ff_rad_s
        return (
            -mx if rx < -mx else mx if rx > mx else rx,  # rate limits
            -my if ry < -my else my if ry > my else ry,
            -mz if rz < -mz else mz if rz > mz else rz,
        )


class RateControl:
    """Body-rate PID (FRD) -> torque [N m] FRD, with anti-windup."""

    def __init__(self, gains: GainsSpec, params: VehicleParams) -> None:
        self.kp = (gains.rate_p_1_s.x, gains.rate_p_1_s.y, gains.rate_p_1_s.z)
        self.ki = (gains.rate_i_1_s2.x, gains.rate_i_1_s2.y, gains.rate_i_1_s2.z)
        self.kd = (gains.rate_d.x, gains.rate_d.y, gains.rate_d.z)
        self.int_limit = gains.rate_integral_limit_rad_s2
        J = params.inertia_kg_m2
        self.inertia = (J.x, J.y, J.z)
        self.reset()

    def reset(self) -> None:
        self.integral: list[float] = [0.0, 0.0, 0.0]
        self.omega_prev: Vec3 | None = None

    def update(
        self, omega_frd: Vec3, omega_sp_frd: Vec3, dt: float, saturated: bool, landed: bool
    ) -> Vec3:
        prev = self.omega_prev if self.omega_prev is not None else omega_frd
        self.omega_prev = omega_frd
        integ = self.integral
        kp, ki, kd, J = self.kp, self.ki, self.kd, self.inertia
        inv_dt = 1.0 / dt if dt > 0.0 else 0.0
        lim = self.int_limit
        # per axis x, y, z (written out: this runs every physics step)
        wx, wy, wz = omega_frd
        ex = omega_sp_frd[0] - wx
        ey = omega_sp_frd[1] - wy
        ez = omega_sp_frd[2] - wz
        if landed:  # PX4 resets the rate integral on the ground
            integ[0] = integ[1] = integ[2] = 0.0
        elif not saturated:  # anti-windup: frozen while the mixer saturates
            v = integ[0] + ki[0] * ex * dt
            integ[0] = lim if v > lim else -lim if v < -lim else v
            v = integ[1] + ki[1] * ey * dt
            integ[1] = lim if v > lim else -lim if v < -lim else v
            v = integ[2] + ki[2] * ez * dt
            integ[2] = lim if v > lim else -lim if v < -lim else v
        # torque = J alpha, alpha = P e + I - D d(omega)/dt (derivative on the measurement)
        return (
            J[0] * (kp[0] * ex + integ[0] - kd[0] * (wx - prev[0]) * inv_dt),
            J[1] * (kp[1] * ey + integ[1] - kd[1] * (wy - prev[1]) * inv_dt),
            J[2] * (kp[2] * ez + integ[2] - kd[2] * (wz - prev[2]) * inv_dt),
        )
