"""Rotations and frame conversions on plain floats (scalar-first quaternions).

Conventions: ``q_a_b`` rotates vectors from frame b into frame a
(v_a = R(q_a_b) v_b). Euler angles are Z-Y-X (yaw psi, pitch theta, roll phi),
R = Rz(psi) Ry(theta) Rx(phi), as in the paper's eq 1.

Frames: the plant and the controllers work in ENU world / FLU body (the
paper's z-up convention). MAVLink carries NED world / FRD body; convert only at
the link edge with :func:`enu_to_ned`, :func:`flu_to_frd` and
:func:`q_enu_flu_to_ned_frd`.
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]

_S = math.sqrt(0.5)
Q_NED_ENU: Quat = (0.0, _S, _S, 0.0)  # x_ned = y_enu, y_ned = x_enu, z_ned = -z_enu
Q_FLU_FRD: Quat = (0.0, 1.0, 0.0, 0.0)  # pi about x: y, z flip sign


def quat_mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Quat) -> Quat:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """R(q) v."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 * cross(q_vec, v); v' = v + w t + cross(q_vec, t)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def quat_from_euler(phi: float, theta: float, psi: float) -> Quat:
    """Z-Y-X Euler angles [rad] -> q_world_body."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quat(q: Quat) -> Vec3:
    """q_world_body -> Z-Y-X Euler angles (phi, theta, psi) [rad].

    theta is in [-pi/2, pi/2]; at exactly +-pi/2 roll and yaw are not separable
    and the split returned is the one atan2 gives (the plant never needs it:
    it integrates the quaternion).
    """
    w, x, y, z = q
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    theta = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (phi, theta, psi)


def enu_to_ned(v: Vec3) -> Vec3:
    """World vector ENU -> NED (an involution: also NED -> ENU)."""
    return (v[1], v[0], -v[2])


ned_to_enu = enu_to_ned


def flu_to_frd(v: Vec3) -> Vec3:
    """Body vector FLU -> FRD (an involution: also FRD -> FLU)."""
    return (v[0], -v[1], -v[2])


frd_to_flu = flu_to_frd


def q_enu_flu_to_ned_frd(q_enu_flu: Quat) -> Quat:
    """Attitude q_enu_flu (plant) -> q_ned_frd (MAVLink)."""
    return quat_normalize(quat_mul(quat_mul(Q_NED_ENU, q_enu_flu), Q_FLU_FRD))


def q_ned_frd_to_enu_flu(q_ned_frd: Quat) -> Quat:
    """Attitude q_ned_frd (MAVLink) -> q_enu_flu (plant, controllers)."""
    return quat_normalize(quat_mul(quat_mul(quat_conj(Q_NED_ENU), q_ned_frd), Q_FLU_FRD))


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


Mat3 = tuple[Vec3, Vec3, Vec3]  # row-major: R[i][j]


def rot_from_euler(phi: float, theta: float, psi: float) -> Mat3:
    """R = Rz(psi) Ry(theta) Rx(phi) (eq 1), the rotation body -> world."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    return (
        (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
        (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
        (-st, ct * sf, ct * cf),
    )


def euler_from_rot(R: Mat3) -> Vec3:
    """Z-Y-X Euler angles (phi, theta, psi) of R (the inverse of :func:`rot_from_euler`)."""
    s = -R[2][0]
    theta = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    return (math.atan2(R[2][1], R[2][2]), theta, math.atan2(R[1][0], R[0][0]))


def quat_from_rot(R: Mat3) -> Quat:
    """The unit quaternion (w >= 0) of the rotation matrix R (Shepperd's method)."""
    tr = R[0][0] + R[1][1] + R[2][2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (R[2][1] - R[1][2]) / s, (R[0][2] - R[2][0]) / s, (R[1][0] - R[0][1]) / s)
    elif R[0][0] > R[1][1] and R[0][0] > R[2][2]:
        s = 2.0 * math.sqrt(1.0 + R[0][0] - R[1][1] - R[2][2])
        q = ((R[2][1] - R[1][2]) / s, 0.25 * s, (R[0][1] + R[1][0]) / s, (R[0][2] + R[2][0]) / s)
    elif R[1][1] > R[2][2]:
        s = 2.0 * math.sqrt(1.0 + R[1][1] - R[0][0] - R[2][2])
        q = ((R[0][2] - R[2][0]) / s, (R[0][1] + R[1][0]) / s, 0.25 * s, (R[1][2] + R[2][1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + R[2][2] - R[0][0] - R[1][1])
        q = ((R[1][0] - R[0][1]) / s, (R[0][2] + R[2][0]) / s, (R[1][2] + R[2][1]) / s, 0.25 * s)
    q = quat_normalize(q)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])
