"""A PX4-style cascade: position P -> velocity PID -> attitude P on quaternions ->
rate PID, with PX4's structure and default gains.

Structure (PX4-Autopilot source as read through the code search, file and commit):

- position P, velocity PID, acceleration -> thrust vector:
  src/modules/mc_pos_control/PositionControl/PositionControl.cpp (fa3a14d9)
  ``_positionControl``, ``_velocityControl``, ``_accelerationControl``;
- thrust vector + yaw -> attitude setpoint: ControlMath ``bodyzToAttitude``;
- attitude P on quaternions with yaw de-prioritised:
  src/modules/mc_att_control/AttitudeControl/AttitudeControl.cpp (25ba08a1) ``update``;
- rate PID with feed-forward and the I-term factor:
  src/modules/mc_rate_control/RateControl/RateControl.cpp (d79614c5) ``update``,
  ``updateIntegral``.

Default gains (configs/controller/px4_cascade.yaml, each key's PX4 parameter there):
multicopter_position_control_gain_params.yaml (2c9fc038: MPC_XY_P 0.95, MPC_Z_P 1.0,
MPC_XY_VEL_P/I/D_ACC 1.8/0.4/0.2, MPC_Z_VEL_P/I/D_ACC 4.0/2.0/0.0),
mc_rate_control_params.yaml (0227117f: MC_ROLLRATE_P/I/D 0.15/0.2/0.003, yaw
0.2/0.1/0.0, MC_*R_INT_LIM 0.3), mc_att_control_params.c (MC_ROLL_P 6.5,
MC_PITCH_P 6.5, MC_YAW_P 2.8, MC_YAW_WEIGHT 0.4), MPC_TILTMAX_AIR 45 deg.

Frames: PX4 works in NED/FRD; here everything is ENU/FLU (thrust along +b3). The
quaternion error law is frame-free; the signs of the thrust vector follow from
e3 pointing up.

Units: PX4's rate controller outputs normalised torques (-1..1) that its control
allocation turns into motor commands; here a normalised torque is scaled to N m by
the nominal vehicle's torque authority (quadcore.wire.scales: TQ_RP = b l_a w_max^2,
TQ_Y = 2 d w_max^2, the scales of the thrust_torque output level), which is the
documented rule that carries PX4's gains to every airframe. The thrust is in N:
U1 = m (a_z + g) / b3d_z, PX4's hover-thrust scaling with the nominal mass.

Simplified against PX4 (documented, not hidden): no velocity or acceleration
limits (MPC_XY_VEL_MAX ...), the horizontal integrator is clamped instead of PX4's
tracking anti-windup, the derivative inputs (velocity and body-rate derivatives,
which PX4 takes from its estimator) are backward differences through a first-order
low-pass at ``derivative_cutoff_hz``, and no thrust/torque saturation status feeds
the rate integrator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from offboard.controllers.common import ControlOutput, Vec3, VehicleState
from offboard.reference.trajectories import RefSample
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import spec
from quadcore.rotations import (
    Quat,
    euler_from_quat,
    quat_conj,
    quat_from_euler,
    quat_from_rot,
    quat_mul,
    quat_normalize,
    quat_rotate,
)
from quadcore.wire.scales import WireScales

E3: Vec3 = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class PositionGains:
    P_1_s: tuple[float, ...] = spec(length=3, min=0.0, doc="MPC_XY_P, MPC_XY_P, MPC_Z_P")


@dataclass(frozen=True)
class VelocityGains:
    P_1_s: tuple[float, ...] = spec(length=3, min=0.0, doc="MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC")
    I_1_s2: tuple[float, ...] = spec(length=3, min=0.0, doc="MPC_XY_VEL_I_ACC, MPC_Z_VEL_I_ACC")
    D: tuple[float, ...] = spec(length=3, min=0.0, doc="MPC_XY_VEL_D_ACC, MPC_Z_VEL_D_ACC")
    integral_max_m_s2: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)
    derivative_cutoff_hz: float = spec(min=0.0, min_exclusive=True, doc="MPC_VELD_LP")


@dataclass(frozen=True)
class AttitudeGains:
    P_1_s: tuple[float, ...] = spec(length=3, min=0.0, doc="MC_ROLL_P, MC_PITCH_P, MC_YAW_P")
    yaw_weight: float = spec(min=0.0, max=1.0, doc="MC_YAW_WEIGHT")
    rate_max_rad_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)


@dataclass(frozen=True)
class RateGains:
    """Normalised torque per rad/s (PX4 units), scaled to N m by TQ_RP / TQ_Y."""

    P_s: tuple[float, ...] = spec(length=3, min=0.0, doc="MC_ROLLRATE_P, ...")
    I: tuple[float, ...] = spec(length=3, min=0.0, doc="MC_ROLLRATE_I, ...")
    D_s2: tuple[float, ...] = spec(length=3, min=0.0, doc="MC_ROLLRATE_D, ...")
    FF_s: tuple[float, ...] = spec(length=3, min=0.0, doc="MC_ROLLRATE_FF, ...")
    integral_max: tuple[float, ...] = spec(length=3, min=0.0, doc="MC_RR_INT_LIM, ...")
    derivative_cutoff_hz: float = spec(min=0.0, min_exclusive=True, doc="IMU_DGYRO_CUTOFF")


@dataclass(frozen=True)
class CascadeLimits:
    tilt_max_rad: float = spec(min=0.0, min_exclusive=True, max=1.5, doc="MPC_TILTMAX_AIR")
    thrust_min_weight_frac: float = spec(min=0.0, min_exclusive=True, max=1.0)
    thrust_max_frac: float = spec(min=0.0, min_exclusive=True, max=1.0, doc="of 4 b w_max^2")


@dataclass(frozen=True)
class PX4CascadeParams:
    """configs/controller/px4_cascade.yaml."""

    kind: str = spec(choices=("px4_cascade",))
    position: PositionGains = spec()
    velocity: VelocityGains = spec()
    attitude: AttitudeGains = spec()
    rate: RateGains = spec()
    limits: CascadeLimits = spec()


class CascadeState(NamedTuple):
    vel_int: Vec3  # velocity integral [m/s^2]
    rate_int: Vec3  # rate integral [normalised torque]
    vel_prev: Vec3 | None  # for the velocity derivative
    vel_dot: Vec3  # low-passed velocity derivative [m/s^2]
    rate_prev: Vec3 | None
    rate_dot: Vec3  # low-passed angular acceleration [rad/s^2]


ZERO: Vec3 = (0.0, 0.0, 0.0)


def _clamp(v: float, lim: float) -> float:
    return lim if v > lim else -lim if v < -lim else v


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(a: Vec3) -> Vec3:
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return (a[0] / n, a[1] / n, a[2] / n)


def limit_tilt(body_z: Vec3, tilt_max: float) -> Vec3:
    """ControlMath::limitTilt: body_z rotated towards e3 until its angle is tilt_max."""
    angle = math.acos(max(-1.0, min(1.0, body_z[2])))
    if angle <= tilt_max:
        return body_z
    h = math.hypot(body_z[0], body_z[1])
    s = math.sin(tilt_max) / h
    return (body_z[0] * s, body_z[1] * s, math.cos(tilt_max))


def body_z_to_attitude(body_z: Vec3, yaw: float) -> Quat:
    """ControlMath::bodyzToAttitude (ENU/FLU): x_b = y_C x z_b, y_b = z_b x x_b."""
    y_c = (-math.sin(yaw), math.cos(yaw), 0.0)
    bx = _unit(_cross(y_c, body_z))
    by = _cross(body_z, bx)
    R = ((bx[0], by[0], body_z[0]), (bx[1], by[1], body_z[1]), (bx[2], by[2], body_z[2]))
    return quat_from_rot(R)


def quat_between(src: Vec3, dst: Vec3) -> Quat:
    """The shortest rotation taking unit vector src to dst (matrix::Quaternion(src, dst))."""
    c = _cross(src, dst)
    d = src[0] * dst[0] + src[1] * dst[1] + src[2] * dst[2]
    if d < -1.0 + 1e-9:  # opposite: half a turn about an axis orthogonal to src
        ax = _unit(_cross(src, (1.0, 0.0, 0.0) if abs(src[0]) < 0.9 else (0.0, 1.0, 0.0)))
        return (0.0, ax[0], ax[1], ax[2])
    return quat_normalize((1.0 + d, c[0], c[1], c[2]))


def attitude_rates(q: Quat, qd: Quat, P: Vec3, yaw_w: float, yawspeed: float) -> Vec3:
    """AttitudeControl::update: the body rates [rad/s] towards qd, tilt first."""
    e_z, e_z_d = quat_rotate(q, E3), quat_rotate(qd, E3)
    qd_red = quat_mul(quat_between(e_z, e_z_d), q)  # reduced desired attitude (tilt only)
    q_mix = quat_mul(quat_conj(qd_red), qd)  # the yaw left from qd_red to qd
    if q_mix[0] < 0.0:
        q_mix = (-q_mix[0], -q_mix[1], -q_mix[2], -q_mix[3])
    w = max(-1.0, min(1.0, q_mix[0]))
    z = max(-1.0, min(1.0, q_mix[3]))
    q_yaw = (math.cos(yaw_w * math.acos(w)), 0.0, 0.0, math.sin(yaw_w * math.asin(z)))
    qd = quat_mul(qd_red, q_yaw)  # the tilt, then the weighted part of the yaw
    qe = quat_mul(quat_conj(q), qd)  # rotation from q to qd
    sgn = 1.0 if qe[0] >= 0.0 else -1.0  # canonical (w >= 0)
    # rate_sp = 2 qe.imag (.) P (the yaw gain compensated for the weight) + yaw feed-forward
    Pz = P[2] / yaw_w if yaw_w > 1e-4 else P[2]
    ff = quat_rotate(quat_conj(q), (0.0, 0.0, yawspeed))  # world z-axis in body x yaw rate
    return (
        2.0 * sgn * qe[1] * P[0] + ff[0],
        2.0 * sgn * qe[2] * P[1] + ff[1],
        2.0 * sgn * qe[3] * Pz + ff[2],
    )


class PX4CascadeController:
    """Position P -> velocity PID -> attitude P (quaternions) -> rate PID (module docstring)."""

    name = "px4_cascade"
    output_levels = ("motors", "thrust_torque", "rates", "attitude")
    Params = PX4CascadeParams
    default_config = "configs/controller/px4_cascade.yaml"
    DIAG = ("vel_sp", "acc_sp", "vel_int", "rate_sp", "rate_int", "torque_norm")

    def __init__(self, vehicle: VehicleParams, params: PX4CascadeParams) -> None:
        self.vehicle, self.params = vehicle, params
        self.m, self.g = vehicle.mass_kg, vehicle.gravity_m_s2
        sc = WireScales.from_vehicle(vehicle)
        self.torque_scale = (sc.torque_rp_max_N_m, sc.torque_rp_max_N_m, sc.torque_yaw_max_N_m)
        lim = params.limits
        self.thrust_min_N = lim.thrust_min_weight_frac * self.m * self.g
        self.thrust_max_N = lim.thrust_max_frac * vehicle.thrust_max_N
        self.mixer = Mixer(vehicle)
        self._dt: float | None = None
        self.reset()

    def reset(self) -> None:
        self.state = CascadeState(ZERO, ZERO, None, ZERO, None, ZERO)

    def prepare(self, dt: float) -> None:
        """The derivative low-pass factors for period dt (exact first-order lag)."""
        p = self.params
        self._a_vel = math.exp(-2.0 * math.pi * p.velocity.derivative_cutoff_hz * dt)
        self._a_rate = math.exp(-2.0 * math.pi * p.rate.derivative_cutoff_hz * dt)
        self._dt = dt

    def diag_columns(self) -> list[str]:
        return [f"diag_{n}_{i}" for n in self.DIAG for i in range(3)]

    def _lowpassed_derivative(self, now: Vec3, prev: Vec3 | None, filt: Vec3, a: float, dt: float):
        if prev is None:
            return ZERO
        return tuple(a * filt[i] + (1.0 - a) * (now[i] - prev[i]) / dt for i in range(3))

    def _translational(self, x: VehicleState, ref: RefSample, s: CascadeState, dt: float):
        """PositionControl: -> (body_z, U1 [N], vel_sp, acc_sp, vel_int_next, vel_dot)."""
        p = self.params
        Pp, V = p.position.P_1_s, p.velocity
        vel_dot = self._lowpassed_derivative(x.vel_enu, s.vel_prev, s.vel_dot, self._a_vel, dt)
        # _positionControl: vel_sp = vel_ff + P_pos (pos_sp - pos)
        vel_sp = tuple(ref.vel_enu[i] + Pp[i] * (ref.pos_enu[i] - x.pos_enu[i]) for i in range(3))
        vel_err = tuple(vel_sp[i] - x.vel_enu[i] for i in range(3))
        # _velocityControl: acc_sp = acc_ff + P_vel e_v + vel_int - D_vel vel_dot
        acc_sp = tuple(
            ref.acc_enu[i] + V.P_1_s[i] * vel_err[i] + s.vel_int[i] - V.D[i] * vel_dot[i]
            for i in range(3)
        )
        # _accelerationControl: body_z = normalize(a_x, a_y, g) (ENU), tilt-limited;
        # U1 = m (a_z + g) / (e3 . body_z)
        body_z = limit_tilt(_unit((acc_sp[0], acc_sp[1], self.g)), p.limits.tilt_max_rad)
        U1 = self.m * (acc_sp[2] + self.g) / body_z[2]
        U1 = min(max(U1, self.thrust_min_N), self.thrust_max_N)
        Imax = V.integral_max_m_s2
        vel_int = tuple(
            _clamp(s.vel_int[i] + V.I_1_s2[i] * vel_err[i] * dt, Imax[i]) for i in range(3)
        )  # vel_int += I_vel e_v dt, clamped
        return body_z, U1, vel_sp, acc_sp, vel_int, vel_dot

    def _rate_pid(self, rate_sp: Vec3, x: VehicleState, s: CascadeState, dt: float):
        """RateControl::update -> (normalised torque, rate_int_next, rate_dot)."""
        Rg = self.params.rate
        om = x.omega_flu
        rate_dot = self._lowpassed_derivative(om, s.rate_prev, s.rate_dot, self._a_rate, dt)
        e = tuple(rate_sp[i] - om[i] for i in range(3))
        # torque = P e + rate_int - D angular_accel + FF rate_sp
        tq = tuple(
            Rg.P_s[i] * e[i] + s.rate_int[i] - Rg.D_s2[i] * rate_dot[i] + Rg.FF_s[i] * rate_sp[i]
            for i in range(3)
        )
        # updateIntegral: the I gain fades with |e| (i_factor), the integral is clamped
        lim400 = math.radians(400.0)
        r_int = tuple(
            _clamp(
                s.rate_int[i] + max(0.0, 1.0 - (e[i] / lim400) ** 2) * Rg.I[i] * e[i] * dt,
                Rg.integral_max[i],
            )
            for i in range(3)
        )
        return tq, r_int, rate_dot

    def step(self, x: VehicleState, ref: RefSample, dt: float) -> ControlOutput:
        if dt != self._dt:
            self.prepare(dt)
        s, A = self.state, self.params.attitude
        body_z, U1, vel_sp, acc_sp, vel_int, vel_dot = self._translational(x, ref, s, dt)
        qd = body_z_to_attitude(body_z, ref.yaw_rad)  # the attitude setpoint
        q = quat_from_euler(*x.euler_rad)
        rate_sp = attitude_rates(q, qd, A.P_1_s, A.yaw_weight, ref.yaw_rate_rad_s)
        rate_sp = tuple(_clamp(rate_sp[i], A.rate_max_rad_s[i]) for i in range(3))
        tq, rate_int, rate_dot = self._rate_pid(rate_sp, x, s, dt)
        ts = self.torque_scale
        U = (U1, tq[0] * ts[0], tq[1] * ts[1], tq[2] * ts[2])  # normalised -> N m
        if not math.isfinite(U1 + U[1] + U[2] + U[3] + rate_sp[0] + rate_sp[1] + rate_sp[2]):
            raise FloatingPointError(f"non-finite output U={U}, rate_sp={rate_sp}")
        self.state = CascadeState(vel_int, rate_int, x.vel_enu, vel_dot, x.omega_flu, rate_dot)
        w, sat = self.mixer.rotor_speeds(U)
        diag = {"vel_sp": vel_sp, "acc_sp": acc_sp, "vel_int": vel_int, "rate_sp": rate_sp,
                "rate_int": rate_int, "torque_norm": tq}  # fmt: skip
        return ControlOutput(U, euler_from_quat(qd), rate_sp, w, sat, False, diag)
