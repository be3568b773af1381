"""6-DoF quadrotor plant: paper eqs 1-5, integrated with fixed-step RK4.

State vector ``x`` (17 floats, SI units):

    0-2    pos_enu      position of the centre of mass, world ENU [m]
    3-5    vel_enu      velocity, world ENU [m/s]
    6-9    q_enu_flu    attitude quaternion [w, x, y, z], body FLU -> world ENU
    10-12  omega_flu    body rates p, q, r [rad/s]
    13-16  w_rotor      actual rotor speeds w_1..w_4 [rad/s] (airframe order)

Inputs: commanded rotor speeds ``w_cmd`` [rad/s] (clipped to the rotor limits)
and a disturbance ``dist`` = (a_x, a_y, a_z) [m/s^2] world ENU, added to the
acceleration as eq 1's F_d (ERRATA: an acceleration), plus (tau_x, tau_y,
tau_z) [N m] body FLU added to the moments. Inputs are held constant over one
step (zero-order hold at the physics rate).

Attitude is integrated as a quaternion (q_dot = 1/2 q (x) [0, omega]), so there is
no gimbal lock; eq 3 is what the Euler angles of this quaternion obey wherever
they are defined (tests/unit/test_plant.py checks it). The quaternion is
renormalised after each step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from quadcore.airframe import Mixer, VehicleParams
from quadcore.rotations import quat_from_euler

N_STATE = 17
ZERO_DIST = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _axpy13(x: Sequence[float], h: float, k: Sequence[float]) -> tuple:
    """x[:13] + h k (an RK4 stage state; rotor speeds are not part of it)."""
    return (
        x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3], x[4] + h * k[4],
        x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7], x[8] + h * k[8], x[9] + h * k[9],
        x[10] + h * k[10], x[11] + h * k[11], x[12] + h * k[12],
    )  # fmt: skip


class QuadrotorPlant:
    """Pure plant model: no clock, no I/O. ``step`` maps (x, u, dt) -> x_next."""

    def __init__(self, params: VehicleParams) -> None:
        self.params = params
        self.mixer = Mixer(params)
        p = params
        self._m_inv = 1.0 / p.mass_kg
        self._g = p.gravity_m_s2
        self._Ix, self._Iy, self._Iz = p.inertia_kg_m2.x, p.inertia_kg_m2.y, p.inertia_kg_m2.z
        self._Ipz = p.rotor_inertia_kg_m2
        self._Km = p.esc_gain_1_s  # None: ideal ESC, rotor speed = command
        (r1, r2, r3, r4) = self.mixer.matrix
        self._rows = (r1, r2, r3, r4)
        self._spin = self.mixer.spin
        self._esc_dt: float | None = None  # dt of the cached ESC decay factors

    # ------------------------------------------------------------------ state
    def hover_state(
        self, pos_enu: Sequence[float] = (0.0, 0.0, 0.0), yaw_rad: float = 0.0
    ) -> list[float]:
        """At rest at ``pos_enu``, level, rotors at the hover speed (eq 4, U1 = m g)."""
        w_h = self.params.hover_rotor_speed_rad_s
        q = quat_from_euler(0.0, 0.0, yaw_rad)
        return [*pos_enu, 0.0, 0.0, 0.0, *q, 0.0, 0.0, 0.0, w_h, w_h, w_h, w_h]

    # ------------------------------------------------------------- dynamics
    def derivative(
        self, x: Sequence[float], w_cmd: Sequence[float], dist: Sequence[float] = ZERO_DIST
    ) -> list[float]:
        """x_dot (17 states) for eqs 1, 2, 5 and the quaternion kinematics (eq 3's
        equivalent), with the commanded rotor speeds w_cmd (ideal ESC: rotor
        speeds do not move)."""
        dx = list(self._rigid(x, self._wrench(x[13:17]), dist))
        Km = self._Km
        if Km is None:
            return [*dx, 0.0, 0.0, 0.0, 0.0]
        return [*dx, *(Km * (c - w) for c, w in zip(w_cmd, x[13:17], strict=True))]  # eq 5

    def step(
        self,
        x: Sequence[float],
        w_cmd: Sequence[float],
        dt: float,
        dist: Sequence[float] = ZERO_DIST,
    ) -> list[float]:
        """One fixed step of length dt [s]; inputs held over the step.

        The rotor speeds obey eq 5, linear in w with the command held, so they
        are propagated exactly: w(t) = w_cmd + (w0 - w_cmd) e^(-K_m t). The
        rigid body (13 states) is integrated by classic RK4, its stages fed
        with the exact rotor speeds at t, t + dt/2 and t + dt.
        """
        lo, hi = self.params.rotor_speed_min_rad_s, self.params.rotor_speed_max_rad_s
        c1, c2, c3, c4 = (lo if w < lo else hi if w > hi else w for w in w_cmd)
        if self._Km is None:
            wa = wb = wc = (c1, c2, c3, c4)
        else:
            if dt != self._esc_dt:
                self._esc_half, self._esc_full = (
                    math.exp(-self._Km * dt / 2),
                    math.exp(-self._Km * dt),
                )
                self._esc_dt = dt
            eh, ef = self._esc_half, self._esc_full
            w1, w2, w3, w4 = x[13], x[14], x[15], x[16]
            wa = (w1, w2, w3, w4)
            wb = (
                c1 + (w1 - c1) * eh,
                c2 + (w2 - c2) * eh,
                c3 + (w3 - c3) * eh,
                c4 + (w4 - c4) * eh,
            )
            wc = (
                c1 + (w1 - c1) * ef,
                c2 + (w2 - c2) * ef,
                c3 + (w3 - c3) * ef,
                c4 + (w4 - c4) * ef,
            )
        ua, ub, uc = self._wrench(wa), self._wrench(wb), self._wrench(wc)
        rigid = self._rigid
        h = 0.5 * dt
        k1 = rigid(x, ua, dist)
        k2 = rigid(_axpy13(x, h, k1), ub, dist)
        k3 = rigid(_axpy13(x, h, k2), ub, dist)
        k4 = rigid(_axpy13(x, dt, k3), uc, dist)
        c = dt / 6.0
        out = [
            xi + c * (a + 2.0 * b + 2.0 * cc + d)
            for xi, a, b, cc, d in zip(x[:13], k1, k2, k3, k4, strict=True)
        ]
        n = 1.0 / math.sqrt(out[6] * out[6] + out[7] * out[7] + out[8] * out[8] + out[9] * out[9])
        out[6] *= n
        out[7] *= n
        out[8] *= n
        out[9] *= n
        out.extend(wc)
        return out

    def _wrench(self, w: Sequence[float]) -> tuple[float, float, float, float, float]:
        """(U1, U2, U3, U4, Omega_T) of rotor speeds w (eqs 4 and 2)."""
        w1, w2, w3, w4 = w
        s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
        (a1, a2, a3, a4), (b1, b2, b3, b4), (c1, c2, c3, c4), (d1, d2, d3, d4) = self._rows
        e1, e2, e3, e4 = self._spin
        return (
            a1 * s1 + a2 * s2 + a3 * s3 + a4 * s4,
            b1 * s1 + b2 * s2 + b3 * s3 + b4 * s4,
            c1 * s1 + c2 * s2 + c3 * s3 + c4 * s4,
            d1 * s1 + d2 * s2 + d3 * s3 + d4 * s4,
            e1 * w1 + e2 * w2 + e3 * w3 + e4 * w4,
        )

    def _rigid(self, x: Sequence[float], u: tuple[float, ...], dist: Sequence[float]) -> tuple:
        """Derivative of the 13 rigid-body states (eqs 1, 2, quaternion kinematics)
        for the wrench u = (U1, U2, U3, U4, Omega_T)."""
        vx, vy, vz, qw, qx, qy, qz, p, q, r = x[3:13]
        U1, U2, U3, U4, Omega_T = u
        f = U1 * self._m_inv
        Ix, Iy, Iz, Ipz = self._Ix, self._Iy, self._Iz, self._Ipz
        return (
            vx,
            vy,
            vz,
            2.0 * (qx * qz + qw * qy) * f + dist[0],  # eq 1
            2.0 * (qy * qz - qw * qx) * f + dist[1],
            (1.0 - 2.0 * (qx * qx + qy * qy)) * f - self._g + dist[2],
            0.5 * (-qx * p - qy * q - qz * r),  # q_dot = 1/2 q (x) [0, omega]
            0.5 * (qw * p + qy * r - qz * q),
            0.5 * (qw * q - qx * r + qz * p),
            0.5 * (qw * r + qx * q - qy * p),
            ((Iy - Iz) * q * r - Ipz * q * Omega_T + U2 + dist[3]) / Ix,  # eq 2
            ((Iz - Ix) * p * r + Ipz * p * Omega_T + U3 + dist[4]) / Iy,
            ((Ix - Iy) * p * q + U4 + dist[5]) / Iz,
        )
