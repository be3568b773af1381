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
        """x_dot for eqs 1, 2, 5 and the quaternion kinematics (eq 3's equivalent)."""
        (_px, _py, _pz, vx, vy, vz, qw, qx, qy, qz, p, q, r, w1, w2, w3, w4) = x
        s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
        (a1, a2, a3, a4), (b1, b2, b3, b4), (c1, c2, c3, c4), (d1, d2, d3, d4) = self._rows
        U1 = a1 * s1 + a2 * s2 + a3 * s3 + a4 * s4  # eq 4
        U2 = b1 * s1 + b2 * s2 + b3 * s3 + b4 * s4
        U3 = c1 * s1 + c2 * s2 + c3 * s3 + c4 * s4
        U4 = d1 * s1 + d2 * s2 + d3 * s3 + d4 * s4
        e1, e2, e3, e4 = self._spin
        Omega_T = e1 * w1 + e2 * w2 + e3 * w3 + e4 * w4

        # eq 1: thrust along z_body = third column of R(q), plus F_d [m/s^2]
        f = U1 * self._m_inv
        ax = 2.0 * (qx * qz + qw * qy) * f + dist[0]
        ay = 2.0 * (qy * qz - qw * qx) * f + dist[1]
        az = (1.0 - 2.0 * (qx * qx + qy * qy)) * f - self._g + dist[2]

        # eq 2: Euler's equations with the rotor gyroscopic term I_pz * Omega_T
        Ix, Iy, Iz, Ipz = self._Ix, self._Iy, self._Iz, self._Ipz
        dp = ((Iy - Iz) * q * r - Ipz * q * Omega_T + U2 + dist[3]) / Ix
        dq = ((Iz - Ix) * p * r + Ipz * p * Omega_T + U3 + dist[4]) / Iy
        dr = ((Ix - Iy) * p * q + U4 + dist[5]) / Iz

        # attitude kinematics: q_dot = 1/2 q (x) [0, p, q, r]
        dqw = 0.5 * (-qx * p - qy * q - qz * r)
        dqx = 0.5 * (qw * p + qy * r - qz * q)
        dqy = 0.5 * (qw * q - qx * r + qz * p)
        dqz = 0.5 * (qw * r + qx * q - qy * p)

        # eq 5: first-order ESC lag (ideal ESC: rotor speeds are set, not integrated)
        Km = self._Km
        if Km is None:
            dw1 = dw2 = dw3 = dw4 = 0.0
        else:
            dw1 = Km * (w_cmd[0] - w1)
            dw2 = Km * (w_cmd[1] - w2)
            dw3 = Km * (w_cmd[2] - w3)
            dw4 = Km * (w_cmd[3] - w4)
        return [vx, vy, vz, ax, ay, az, dqw, dqx, dqy, dqz, dp, dq, dr, dw1, dw2, dw3, dw4]

    def step(
        self,
        x: Sequence[float],
        w_cmd: Sequence[float],
        dt: float,
        dist: Sequence[float] = ZERO_DIST,
    ) -> list[float]:
        """One fixed RK4 step of length dt [s]; inputs held over the step."""
        lo, hi = self.params.rotor_speed_min_rad_s, self.params.rotor_speed_max_rad_s
        w_cmd = [lo if w < lo else hi if w > hi else w for w in w_cmd]
        if self._Km is None:
            x = [*x[:13], *w_cmd]
        deriv = self.derivative
        k1 = deriv(x, w_cmd, dist)
        h = 0.5 * dt
        k2 = deriv([xi + h * ki for xi, ki in zip(x, k1, strict=True)], w_cmd, dist)
        k3 = deriv([xi + h * ki for xi, ki in zip(x, k2, strict=True)], w_cmd, dist)
        k4 = deriv([xi + dt * ki for xi, ki in zip(x, k3, strict=True)], w_cmd, dist)
        c = dt / 6.0
        out = [
            xi + c * (a + 2.0 * b + 2.0 * cc + d)
            for xi, a, b, cc, d in zip(x, k1, k2, k3, k4, strict=True)
        ]
        n = 1.0 / math.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
        out[6] *= n
        out[7] *= n
        out[8] *= n
        out[9] *= n
        return out

    def specific_thrust_and_moments(self, x: Sequence[float]) -> tuple[float, ...]:
        """(U1, U2, U3, U4) produced by the actual rotor speeds in ``x``."""
        return self.mixer.forward(x[13:17])
