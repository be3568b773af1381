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
# the layout of x (the table above), for every reader outside this module
POS, VEL, QUAT, OMEGA, ROTORS = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 17)
Z, VX, VY, VZ = 2, 3, 4, 5  # height and velocity components (ground contact)
RIGID = slice(0, 13)  # the rigid-body states (RK4 integrates them)


def make_state(
    pos_enu: Sequence[float],
    vel_enu: Sequence[float],
    q_enu_flu: Sequence[float],
    omega_flu: Sequence[float],
    rotor_rad_s: Sequence[float],
) -> list[float]:
    """A state vector from its parts (the layout above)."""
    return [*pos_enu, *vel_enu, *q_enu_flu, *omega_flu, *rotor_rad_s]


class QuadrotorPlant:
    """Pure plant model: no clock, no I/O. ``step`` maps (x, u, dt) -> x_next."""

    def __init__(self, params: VehicleParams) -> None:
        self.params = params
        self.mixer = Mixer(params)
        p = params
        self._m_inv = 1.0 / p.mass_kg
        self._g = p.gravity_m_s2
        self._Ix, self._Iy, self._Iz = p.inertia_kg_m2.x, p.inertia_kg_m2.y, p.inertia_kg_m2.z
        self._Iy_Iz = self._Iy - self._Iz  # the inertia differences of eq 2
        self._Iz_Ix = self._Iz - self._Ix
        self._Ix_Iy = self._Ix - self._Iy
        self._Ipz = p.rotor_inertia_kg_m2
        self._w_lo, self._w_hi = p.rotor_speed_min_rad_s, p.rotor_speed_max_rad_s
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
        return make_state(pos_enu, (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0), (w_h,) * 4)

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

    # long: RK4's four stages of the 13 rigid-body states written out with local
    # variables (about 165 lines), the hot loop of every simulation: 34 us per step
    # against 95 us for RK4 over four derivative() calls (best of 5 x 2000 on this
    # 2-core VM, loaded, 2026-12-17); tests/unit/test_fast_paths.py checks it gives
    # the same floats as derivative() + RK4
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

        This is ``derivative()`` (``_wrench`` + ``_rigid``) and RK4 written out
        with local variables, for speed: the same operations in the same order,
        so the same floats (tests/unit/test_fast_paths.py checks it). A change
        to the model goes into ``_rigid`` / ``_wrench`` and here alike.
        """
        lo, hi = self._w_lo, self._w_hi
        c1, c2, c3, c4 = w_cmd
        c1 = lo if c1 < lo else hi if c1 > hi else c1
        c2 = lo if c2 < lo else hi if c2 > hi else c2
        c3 = lo if c3 < lo else hi if c3 > hi else c3
        c4 = lo if c4 < lo else hi if c4 > hi else c4
        (a1, a2, a3, a4), (b1, b2, b3, b4), (e1, e2, e3, e4), (f1, f2, f3, f4) = self._rows
        g1, g2, g3, g4 = self._spin
        # wrench (U1, U2, U3, U4, Omega_T) of the rotor speeds at t, t + dt/2, t + dt
        # (eq 4, Omega_T of eq 2); a: stage 1, b: stages 2 and 3, c: stage 4
        if self._Km is None:  # ideal ESC: rotor speeds = command over the whole step
            s1, s2, s3, s4 = c1 * c1, c2 * c2, c3 * c3, c4 * c4
            U1a = U1b = U1c = a1 * s1 + a2 * s2 + a3 * s3 + a4 * s4
            U2a = U2b = U2c = b1 * s1 + b2 * s2 + b3 * s3 + b4 * s4
            U3a = U3b = U3c = e1 * s1 + e2 * s2 + e3 * s3 + e4 * s4
            U4a = U4b = U4c = f1 * s1 + f2 * s2 + f3 * s3 + f4 * s4
            OTa = OTb = OTc = g1 * c1 + g2 * c2 + g3 * c3 + g4 * c4
            wc1, wc2, wc3, wc4 = c1, c2, c3, c4
        else:
            if dt != self._esc_dt:
                self._esc_half, self._esc_full = (
                    math.exp(-self._Km * dt / 2),
                    math.exp(-self._Km * dt),
                )
                self._esc_dt = dt
            eh, ef = self._esc_half, self._esc_full
            w1, w2, w3, w4 = x[13], x[14], x[15], x[16]
            s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
            U1a = a1 * s1 + a2 * s2 + a3 * s3 + a4 * s4
            U2a = b1 * s1 + b2 * s2 + b3 * s3 + b4 * s4
            U3a = e1 * s1 + e2 * s2 + e3 * s3 + e4 * s4
            U4a = f1 * s1 + f2 * s2 + f3 * s3 + f4 * s4
            OTa = g1 * w1 + g2 * w2 + g3 * w3 + g4 * w4
            wb1 = c1 + (w1 - c1) * eh  # eq 5, exact: w(t + dt/2)
            wb2 = c2 + (w2 - c2) * eh
            wb3 = c3 + (w3 - c3) * eh
            wb4 = c4 + (w4 - c4) * eh
            s1, s2, s3, s4 = wb1 * wb1, wb2 * wb2, wb3 * wb3, wb4 * wb4
            U1b = a1 * s1 + a2 * s2 + a3 * s3 + a4 * s4
            U2b = b1 * s1 + b2 * s2 + b3 * s3 + b4 * s4
            U3b = e1 * s1 + e2 * s2 + e3 * s3 + e4 * s4
            U4b = f1 * s1 + f2 * s2 + f3 * s3 + f4 * s4
            OTb = g1 * wb1 + g2 * wb2 + g3 * wb3 + g4 * wb4
            wc1 = c1 + (w1 - c1) * ef  # eq 5, exact: w(t + dt)
            wc2 = c2 + (w2 - c2) * ef
            wc3 = c3 + (w3 - c3) * ef
            wc4 = c4 + (w4 - c4) * ef
            s1, s2, s3, s4 = wc1 * wc1, wc2 * wc2, wc3 * wc3, wc4 * wc4
            U1c = a1 * s1 + a2 * s2 + a3 * s3 + a4 * s4
            U2c = b1 * s1 + b2 * s2 + b3 * s3 + b4 * s4
            U3c = e1 * s1 + e2 * s2 + e3 * s3 + e4 * s4
            U4c = f1 * s1 + f2 * s2 + f3 * s3 + f4 * s4
            OTc = g1 * wc1 + g2 * wc2 + g3 * wc3 + g4 * wc4
        m_inv, grav, Ipz = self._m_inv, self._g, self._Ipz
        Ix, Iy, Iz = self._Ix, self._Iy, self._Iz
        Iyz, Izx, Ixy = self._Iy_Iz, self._Iz_Ix, self._Ix_Iy
        d0, d1, d2, d3, d4, d5 = dist
        x0, x1, x2, vx0, vy0, vz0, qw0, qx0, qy0, qz0, p0, q0, r0 = x[:13]
        h = 0.5 * dt
        # Each stage: the derivative of _rigid (eq 1, quaternion kinematics, eq 2)
        # at the stage state, then the next stage state x + h k (positions are not
        # needed: the derivative does not depend on them).
        # k1 at x, rotor speeds at t
        f = U1a * m_inv
        ax1 = 2.0 * (qx0 * qz0 + qw0 * qy0) * f + d0  # eq 1
        ay1 = 2.0 * (qy0 * qz0 - qw0 * qx0) * f + d1
        az1 = (1.0 - 2.0 * (qx0 * qx0 + qy0 * qy0)) * f - grav + d2
        dqw1 = 0.5 * (-qx0 * p0 - qy0 * q0 - qz0 * r0)  # q_dot = 1/2 q (x) [0, omega]
        dqx1 = 0.5 * (qw0 * p0 + qy0 * r0 - qz0 * q0)
        dqy1 = 0.5 * (qw0 * q0 - qx0 * r0 + qz0 * p0)
        dqz1 = 0.5 * (qw0 * r0 + qx0 * q0 - qy0 * p0)
        dp1 = (Iyz * q0 * r0 - Ipz * q0 * OTa + U2a + d3) / Ix  # eq 2
        dq1 = (Izx * p0 * r0 + Ipz * p0 * OTa + U3a + d4) / Iy
        dr1 = (Ixy * p0 * q0 + U4a + d5) / Iz
        vx, vy, vz = vx0 + h * ax1, vy0 + h * ay1, vz0 + h * az1
        qw, qx, qy, qz = qw0 + h * dqw1, qx0 + h * dqx1, qy0 + h * dqy1, qz0 + h * dqz1
        p, q, r = p0 + h * dp1, q0 + h * dq1, r0 + h * dr1
        # k2 at x + dt/2 k1, rotor speeds at t + dt/2
        vx2, vy2, vz2 = vx, vy, vz
        f = U1b * m_inv
        ax2 = 2.0 * (qx * qz + qw * qy) * f + d0  # eq 1
        ay2 = 2.0 * (qy * qz - qw * qx) * f + d1
        az2 = (1.0 - 2.0 * (qx * qx + qy * qy)) * f - grav + d2
        dqw2 = 0.5 * (-qx * p - qy * q - qz * r)  # q_dot = 1/2 q (x) [0, omega]
        dqx2 = 0.5 * (qw * p + qy * r - qz * q)
        dqy2 = 0.5 * (qw * q - qx * r + qz * p)
        dqz2 = 0.5 * (qw * r + qx * q - qy * p)
        dp2 = (Iyz * q * r - Ipz * q * OTb + U2b + d3) / Ix  # eq 2
        dq2 = (Izx * p * r + Ipz * p * OTb + U3b + d4) / Iy
        dr2 = (Ixy * p * q + U4b + d5) / Iz
        vx, vy, vz = vx0 + h * ax2, vy0 + h * ay2, vz0 + h * az2
        qw, qx, qy, qz = qw0 + h * dqw2, qx0 + h * dqx2, qy0 + h * dqy2, qz0 + h * dqz2
        p, q, r = p0 + h * dp2, q0 + h * dq2, r0 + h * dr2
        # k3 at x + dt/2 k2, rotor speeds at t + dt/2
        vx3, vy3, vz3 = vx, vy, vz
        ax3 = 2.0 * (qx * qz + qw * qy) * f + d0  # eq 1 (f: same U1 as k2)
        ay3 = 2.0 * (qy * qz - qw * qx) * f + d1
        az3 = (1.0 - 2.0 * (qx * qx + qy * qy)) * f - grav + d2
        dqw3 = 0.5 * (-qx * p - qy * q - qz * r)  # q_dot = 1/2 q (x) [0, omega]
        dqx3 = 0.5 * (qw * p + qy * r - qz * q)
        dqy3 = 0.5 * (qw * q - qx * r + qz * p)
        dqz3 = 0.5 * (qw * r + qx * q - qy * p)
        dp3 = (Iyz * q * r - Ipz * q * OTb + U2b + d3) / Ix  # eq 2
        dq3 = (Izx * p * r + Ipz * p * OTb + U3b + d4) / Iy
        dr3 = (Ixy * p * q + U4b + d5) / Iz
        vx, vy, vz = vx0 + dt * ax3, vy0 + dt * ay3, vz0 + dt * az3
        qw, qx, qy, qz = qw0 + dt * dqw3, qx0 + dt * dqx3, qy0 + dt * dqy3, qz0 + dt * dqz3
        p, q, r = p0 + dt * dp3, q0 + dt * dq3, r0 + dt * dr3
        # k4 at x + dt k3, rotor speeds at t + dt
        f = U1c * m_inv
        ax4 = 2.0 * (qx * qz + qw * qy) * f + d0  # eq 1
        ay4 = 2.0 * (qy * qz - qw * qx) * f + d1
        az4 = (1.0 - 2.0 * (qx * qx + qy * qy)) * f - grav + d2
        dqw4 = 0.5 * (-qx * p - qy * q - qz * r)  # q_dot = 1/2 q (x) [0, omega]
        dqx4 = 0.5 * (qw * p + qy * r - qz * q)
        dqy4 = 0.5 * (qw * q - qx * r + qz * p)
        dqz4 = 0.5 * (qw * r + qx * q - qy * p)
        dp4 = (Iyz * q * r - Ipz * q * OTc + U2c + d3) / Ix  # eq 2
        dq4 = (Izx * p * r + Ipz * p * OTc + U3c + d4) / Iy
        dr4 = (Ixy * p * q + U4c + d5) / Iz
        # x + dt/6 (k1 + 2 k2 + 2 k3 + k4); k4's position derivative is vx, vy, vz
        c = dt / 6.0
        qw = qw0 + c * (dqw1 + 2.0 * dqw2 + 2.0 * dqw3 + dqw4)
        qx = qx0 + c * (dqx1 + 2.0 * dqx2 + 2.0 * dqx3 + dqx4)
        qy = qy0 + c * (dqy1 + 2.0 * dqy2 + 2.0 * dqy3 + dqy4)
        qz = qz0 + c * (dqz1 + 2.0 * dqz2 + 2.0 * dqz3 + dqz4)
        n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)  # renormalise
        return [
            x0 + c * (vx0 + 2.0 * vx2 + 2.0 * vx3 + vx),
            x1 + c * (vy0 + 2.0 * vy2 + 2.0 * vy3 + vy),
            x2 + c * (vz0 + 2.0 * vz2 + 2.0 * vz3 + vz),
            vx0 + c * (ax1 + 2.0 * ax2 + 2.0 * ax3 + ax4),
            vy0 + c * (ay1 + 2.0 * ay2 + 2.0 * ay3 + ay4),
            vz0 + c * (az1 + 2.0 * az2 + 2.0 * az3 + az4),
            qw * n,
            qx * n,
            qy * n,
            qz * n,
            p0 + c * (dp1 + 2.0 * dp2 + 2.0 * dp3 + dp4),
            q0 + c * (dq1 + 2.0 * dq2 + 2.0 * dq3 + dq4),
            r0 + c * (dr1 + 2.0 * dr2 + 2.0 * dr3 + dr4),
            wc1,
            wc2,
            wc3,
            wc4,
        ]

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
