"""Naive numpy implementations of the plant step and the controller step, the
baselines tools/bench.py measures ours against in the same process.

"Naive" means the way such code is usually first written: small numpy arrays,
matrices for diagonal gains, np.cross, a rotation matrix per evaluation. They
compute the same thing as the project's plain-float code (tests/unit/
test_bench.py checks it), so a time ratio compares implementations, not models.
"""

from __future__ import annotations

import numpy as np

from offboard.controllers.common import ControllerParams
from offboard.controllers.filters import lag_factor, lag_input_gain, td_transition
from quadcore.airframe import Mixer, VehicleParams


class NumpyPlant:
    """Eqs 1-5 with numpy arrays: the same model as sim_bridge.dynamics.plant."""

    def __init__(self, params: VehicleParams) -> None:
        self.p = params
        mixer = Mixer(params)
        self.M = np.array(mixer.matrix)
        self.spin = np.array(mixer.spin)
        I = params.inertia_kg_m2
        self.I = np.diag([I.x, I.y, I.z])
        self.I_inv = np.linalg.inv(self.I)

    def rigid(self, x: np.ndarray, w: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Derivative of the 13 rigid-body states for rotor speeds w."""
        p = self.p
        v, q, omega = x[3:6], x[6:10], x[10:13]
        U = self.M @ (w**2)
        qw, qx, qy, qz = q
        R = np.array(
            [
                [1 - 2 * (qy**2 + qz**2), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
                [2 * (qx * qy + qw * qz), 1 - 2 * (qx**2 + qz**2), 2 * (qy * qz - qw * qx)],
                [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx**2 + qy**2)],
            ]
        )
        acc = (
            R @ np.array([0.0, 0.0, U[0] / p.mass_kg]) - np.array([0, 0, p.gravity_m_s2]) + dist[:3]
        )
        h = np.array([0.0, 0.0, p.rotor_inertia_kg_m2 * (self.spin @ w)])
        domega = self.I_inv @ (
            U[1:] + dist[3:] - np.cross(omega, self.I @ omega) - np.cross(omega, h)
        )
        Omega = np.array(
            [
                [0, -omega[0], -omega[1], -omega[2]],
                [omega[0], 0, omega[2], -omega[1]],
                [omega[1], -omega[2], 0, omega[0]],
                [omega[2], omega[1], -omega[0], 0],
            ]
        )
        return np.concatenate([v, acc, 0.5 * Omega @ q, domega])

    def step(self, x: np.ndarray, w_cmd: np.ndarray, dt: float, dist: np.ndarray) -> np.ndarray:
        """Exact ESC (eq 5) at t, t + dt/2, t + dt; RK4 on the rigid body."""
        w_cmd = np.clip(w_cmd, self.p.rotor_speed_min_rad_s, self.p.rotor_speed_max_rad_s)
        w0 = x[13:17]
        if self.p.esc_gain_1_s:
            wb = w_cmd + (w0 - w_cmd) * np.exp(-self.p.esc_gain_1_s * dt / 2)
            wc = w_cmd + (w0 - w_cmd) * np.exp(-self.p.esc_gain_1_s * dt)
        else:
            w0 = wb = wc = w_cmd
        s = x[:13]
        k1 = self.rigid(s, w0, dist)
        k2 = self.rigid(s + 0.5 * dt * k1, wb, dist)
        k3 = self.rigid(s + 0.5 * dt * k2, wb, dist)
        k4 = self.rigid(s + dt * k3, wc, dist)
        out = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[6:10] /= np.linalg.norm(out[6:10])
        return np.concatenate([out, wc])


class NumpyIBSCF:
    """IBS-CF (eqs 25-54) with numpy arrays: the same law as offboard.controllers.ibs_cf
    (without the fallback and anti-windup branches, which the benchmark never hits)."""

    def __init__(self, vehicle: VehicleParams, params: ControllerParams, dt: float) -> None:
        g, lim = params.gains, params.limits
        self.m, self.g = vehicle.mass_kg, vehicle.gravity_m_s2
        I = vehicle.inertia_kg_m2
        self.g1_inv = np.diag([I.x, I.y, I.z])
        self.cf = np.array(
            [
                (I.y - I.z) / I.x,
                vehicle.rotor_inertia_kg_m2 / I.x,
                (I.z - I.x) / I.y,
                vehicle.rotor_inertia_kg_m2 / I.y,
                (I.x - I.y) / I.z,
            ]
        )
        self.L1, self.A1, self.A2 = (np.diag(v) for v in (g.Lambda1_1_s2, g.A1_1_s, g.A2_1_s))
        self.L2, self.A3, self.A4 = (np.diag(v) for v in (g.Lambda2_1_s2, g.A3_1_s, g.A4_1_s))
        self.Gamma = np.diag(params.command_filter.Gamma_1_s)
        self.lim = lim
        self.cf_f = np.array([lag_factor(k, dt) for k in params.command_filter.Gamma_1_s])
        self.eps_f = np.array([lag_factor(k, dt) for k in g.A1_1_s])
        self.eps_g = np.array([lag_input_gain(k, dt) for k in g.A1_1_s])
        td = params.tracking_differentiator
        self.td = [
            np.array(td_transition(a, b, dt)).reshape(2, 2)
            for a, b in zip(td.F1_1_s2, td.F2_1_s, strict=True)
        ]
        self.mixer = Mixer(vehicle)
        self.xi1, self.xi2, self.alpha2, self.eps = (np.zeros(3) for _ in range(4))
        self.alpha1 = self.v1f = None

    def step(self, pos, vel, euler, omega, Omega_T, ref, dt):
        pos, vel, euler, omega = (np.asarray(a, dtype=float) for a in (pos, vel, euler, omega))
        x3d, dx3d, ddx3d = (np.asarray(a) for a in (ref.pos_enu, ref.vel_enu, ref.acc_enu))
        z3 = x3d - pos
        v3 = self.L2 @ self.xi2 + dx3d + self.A3 @ z3
        z4 = v3 - vel
        dv3 = ddx3d + self.A3 @ (dx3d - vel) + self.L2 @ z3
        a = z3 + dv3 + self.A4 @ z4 + np.array([0.0, 0.0, self.g])
        phi, theta, psi = euler
        tilt_cos = max(np.cos(phi) * np.cos(theta), np.cos(self.lim.tilt_max_rad))
        U1 = np.clip(self.m * a[2] / tilt_cos, self.lim.thrust_min_N, self.lim.thrust_max_N)
        Rpsi = np.array([[np.sin(psi), -np.cos(psi)], [np.cos(psi), np.sin(psi)]])
        v4 = self.m / U1 * Rpsi @ a[:2]
        smax = np.sin(self.lim.tilt_max_rad)
        phi_d = np.arcsin(np.clip(v4[0], -smax, smax))
        theta_d = np.arcsin(np.clip(v4[1] / np.cos(phi_d), -smax, smax))
        x1d = np.array([phi_d, theta_d, ref.yaw_rad])
        if self.alpha1 is None:
            self.alpha1 = x1d.copy()
        z1 = self.alpha1 - euler
        z1[2] = (z1[2] + np.pi) % (2 * np.pi) - np.pi
        sp, cp = np.sin(phi), np.cos(phi)
        st, ct = np.sin(theta), np.cos(theta)
        g0_inv = np.array([[1, 0, -st], [0, cp, sp * ct], [0, -sp, cp * ct]])
        thc = np.clip(theta, -self.lim.g0_pitch_max_rad, self.lim.g0_pitch_max_rad)
        g0 = np.array(
            [
                [1, sp * np.tan(thc), cp * np.tan(thc)],
                [0, cp, -sp],
                [0, sp / np.cos(thc), cp / np.cos(thc)],
            ]
        )
        v1 = g0_inv @ (self.L1 @ self.xi1 + self.alpha2 + self.A1 @ z1)
        if self.v1f is None:
            self.v1f = v1.copy()
        z2 = self.v1f - omega
        zbar1 = z1 - self.eps
        dv1f = self.Gamma @ (v1 - self.v1f)
        p, q, r = omega
        c = self.cf
        f1 = np.array(
            [c[0] * q * r - c[1] * q * Omega_T, c[2] * p * r + c[3] * p * Omega_T, c[4] * p * q]
        )
        U234 = self.g1_inv @ (-f1 + g0.T @ zbar1 + dv1f + self.A2 @ z2)
        w = (-self.L1 @ self.xi1) + g0 @ (v1 - self.v1f)
        self.eps = self.eps_f * self.eps + self.eps_g * w
        e = self.alpha1 - x1d
        e[2] = (e[2] + np.pi) % (2 * np.pi) - np.pi
        new = [self.td[i] @ np.array([e[i], self.alpha2[i]]) for i in range(3)]
        self.alpha1 = x1d + np.array([n[0] for n in new])
        self.alpha2 = np.array([n[1] for n in new])
        self.v1f = v1 + self.cf_f * (self.v1f - v1)
        self.xi1 = self.xi1 + z1 * dt
        self.xi2 = self.xi2 + z3 * dt
        U = np.concatenate([[U1], U234])
        speeds, sat = self.mixer.rotor_speeds(tuple(U))
        return U, x1d, speeds
