"""Plain-Python (no numpy) baselines of the plant step and the IBS-CF step, the
third column of tools/bench.py's comparison beside the project's fast path and
the numpy twins of tools/bench_baselines.py.

The project's own hot paths are plain Python too, but hand-unrolled: scalars in
local variables, no helper calls, every product written out. These baselines
are the same math written the way plain Python usually is first: lists, small
3-vector helpers (``matvec3``, ``cross``, ``add3``), diagonal gains as lists, a
rotation matrix per derivative, RK4 stages as list comprehensions over the
state. They follow the structure of the numpy twins line by line, so the bench's
table separates what numpy costs (twin vs plain) from what the hand-unrolling
buys (plain vs fast path). They compute the same thing as the project's code
(tests/unit/test_bench.py checks it), so a time ratio compares implementations,
not models.
"""

from __future__ import annotations

import math

from offboard.controllers.common import ControllerParams
from offboard.controllers.filters import lag_factor, lag_input_gain, td_transition
from quadcore.airframe import Mixer, VehicleParams

Vec = list[float]
Mat = list[list[float]]


# ------------------------------------------------------------------ helpers
# 3-vectors and 3x3 matrices as lists, written out by index: generic zip/sum
# helpers over any length cost several times more, and would make a straw man.
def add3(a: Vec, b: Vec) -> Vec:
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def sub3(a: Vec, b: Vec) -> Vec:
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def scale3(k: float, v: Vec) -> Vec:
    return [k * v[0], k * v[1], k * v[2]]


def mul3(a: Vec, b: Vec) -> Vec:
    """Elementwise product (a diagonal gain times a vector)."""
    return [a[0] * b[0], a[1] * b[1], a[2] * b[2]]


def matvec3(M: Mat, v: Vec) -> Vec:
    return [
        M[0][0] * v[0] + M[0][1] * v[1] + M[0][2] * v[2],
        M[1][0] * v[0] + M[1][1] * v[1] + M[1][2] * v[2],
        M[2][0] * v[0] + M[2][1] * v[1] + M[2][2] * v[2],
    ]


def transpose3(M: Mat) -> Mat:
    return [[M[0][0], M[1][0], M[2][0]], [M[0][1], M[1][1], M[2][1]], [M[0][2], M[1][2], M[2][2]]]


def cross(a: Vec, b: Vec) -> Vec:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def axpy(a: float, x: Vec, y: Vec) -> Vec:
    """y + a x for state vectors of any length (the RK4 stages)."""
    return [yi + a * xi for xi, yi in zip(x, y, strict=True)]


def clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


# -------------------------------------------------------------------- plant
class PlainPlant:
    """Eqs 1-5 on lists: the same model as sim_bridge.dynamics.plant."""

    def __init__(self, params: VehicleParams) -> None:
        self.p = params
        mixer = Mixer(params)
        self.M = [list(r) for r in mixer.matrix]
        self.spin = list(mixer.spin)
        I = params.inertia_kg_m2
        self.I = [I.x, I.y, I.z]  # diagonal inertia
        self.I_inv = [1.0 / I.x, 1.0 / I.y, 1.0 / I.z]

    def rigid(self, x: Vec, w: Vec, dist: Vec) -> Vec:
        """Derivative of the 13 rigid-body states for rotor speeds w."""
        p = self.p
        v, q, omega = x[3:6], x[6:10], x[10:13]
        w2 = [wi * wi for wi in w]
        U = [r[0] * w2[0] + r[1] * w2[1] + r[2] * w2[2] + r[3] * w2[3] for r in self.M]
        qw, qx, qy, qz = q
        R = [
            [1 - 2 * (qy**2 + qz**2), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
            [2 * (qx * qy + qw * qz), 1 - 2 * (qx**2 + qz**2), 2 * (qy * qz - qw * qx)],
            [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx**2 + qy**2)],
        ]
        acc = add3(
            add3(matvec3(R, [0.0, 0.0, U[0] / p.mass_kg]), [0.0, 0.0, -p.gravity_m_s2]), dist[:3]
        )
        s = self.spin
        h = [
            0.0,
            0.0,
            p.rotor_inertia_kg_m2 * (s[0] * w[0] + s[1] * w[1] + s[2] * w[2] + s[3] * w[3]),
        ]
        tau = sub3(sub3(add3(U[1:], dist[3:]), cross(omega, mul3(self.I, omega))), cross(omega, h))
        domega = mul3(self.I_inv, tau)
        o0, o1, o2 = omega
        dq = [  # 1/2 q (x) [0, omega]
            0.5 * (-o0 * qx - o1 * qy - o2 * qz),
            0.5 * (o0 * qw + o2 * qy - o1 * qz),
            0.5 * (o1 * qw - o2 * qx + o0 * qz),
            0.5 * (o2 * qw + o1 * qx - o0 * qy),
        ]
        return [*v, *acc, *dq, *domega]

    def step(self, x: Vec, w_cmd: Vec, dt: float, dist: Vec) -> Vec:
        """Exact ESC (eq 5) at t, t + dt/2, t + dt; RK4 on the rigid body."""
        p = self.p
        w_cmd = [clip(c, p.rotor_speed_min_rad_s, p.rotor_speed_max_rad_s) for c in w_cmd]
        w0 = x[13:17]
        if p.esc_gain_1_s:
            eh, ef = math.exp(-p.esc_gain_1_s * dt / 2), math.exp(-p.esc_gain_1_s * dt)
            wb = [c + (w - c) * eh for w, c in zip(w0, w_cmd, strict=True)]
            wc = [c + (w - c) * ef for w, c in zip(w0, w_cmd, strict=True)]
        else:
            w0 = wb = wc = w_cmd
        s = x[:13]
        k1 = self.rigid(s, w0, dist)
        k2 = self.rigid(axpy(0.5 * dt, k1, s), wb, dist)
        k3 = self.rigid(axpy(0.5 * dt, k2, s), wb, dist)
        k4 = self.rigid(axpy(dt, k3, s), wc, dist)
        out = [
            si + dt / 6 * (a + 2 * b + 2 * c + d)
            for si, a, b, c, d in zip(s, k1, k2, k3, k4, strict=True)
        ]
        n = math.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
        out[6:10] = [c / n for c in out[6:10]]
        return out + wc


# --------------------------------------------------------------- controller
class PlainIBSCF:
    """IBS-CF (eqs 25-54) on lists: the same law as offboard.controllers.ibs_cf
    (without the fallback and anti-windup branches, which the benchmark never hits)."""

    def __init__(self, vehicle: VehicleParams, params: ControllerParams, dt: float) -> None:
        g, lim = params.gains, params.limits
        self.m, self.g = vehicle.mass_kg, vehicle.gravity_m_s2
        I = vehicle.inertia_kg_m2
        self.g1_inv = [I.x, I.y, I.z]  # diagonal
        Ip = vehicle.rotor_inertia_kg_m2
        self.cf = [(I.y - I.z) / I.x, Ip / I.x, (I.z - I.x) / I.y, Ip / I.y, (I.x - I.y) / I.z]
        self.L1, self.A1, self.A2 = (list(v) for v in (g.Lambda1_1_s2, g.A1_1_s, g.A2_1_s))
        self.L2, self.A3, self.A4 = (list(v) for v in (g.Lambda2_1_s2, g.A3_1_s, g.A4_1_s))
        self.Gamma = list(params.command_filter.Gamma_1_s)
        self.lim = lim
        self.cf_f = [lag_factor(k, dt) for k in params.command_filter.Gamma_1_s]
        self.eps_f = [lag_factor(k, dt) for k in g.A1_1_s]
        self.eps_g = [lag_input_gain(k, dt) for k in g.A1_1_s]
        td = params.tracking_differentiator
        self.td = [td_transition(a, b, dt) for a, b in zip(td.F1_1_s2, td.F2_1_s, strict=True)]
        self.mixer = Mixer(vehicle)
        self.xi1, self.xi2, self.alpha2, self.eps = ([0.0, 0.0, 0.0] for _ in range(4))
        self.alpha1: Vec | None = None
        self.v1f: Vec | None = None

    def step(self, pos, vel, euler, omega, Omega_T, ref, dt):
        pos, vel, euler, omega = (list(a) for a in (pos, vel, euler, omega))
        x3d, dx3d, ddx3d = list(ref.pos_enu), list(ref.vel_enu), list(ref.acc_enu)
        z3 = sub3(x3d, pos)
        v3 = add3(add3(mul3(self.L2, self.xi2), dx3d), mul3(self.A3, z3))
        z4 = sub3(v3, vel)
        dv3 = add3(add3(ddx3d, mul3(self.A3, sub3(dx3d, vel))), mul3(self.L2, z3))
        a = add3(add3(add3(z3, dv3), mul3(self.A4, z4)), [0.0, 0.0, self.g])
        phi, theta, psi = euler
        tilt_cos = max(math.cos(phi) * math.cos(theta), math.cos(self.lim.tilt_max_rad))
        U1 = clip(self.m * a[2] / tilt_cos, self.lim.thrust_min_N, self.lim.thrust_max_N)
        k = self.m / U1
        v4 = [
            k * (math.sin(psi) * a[0] - math.cos(psi) * a[1]),
            k * (math.cos(psi) * a[0] + math.sin(psi) * a[1]),
        ]
        smax = math.sin(self.lim.tilt_max_rad)
        phi_d = math.asin(clip(v4[0], -smax, smax))
        theta_d = math.asin(clip(v4[1] / math.cos(phi_d), -smax, smax))
        x1d = [phi_d, theta_d, ref.yaw_rad]
        if self.alpha1 is None:
            self.alpha1 = list(x1d)
        z1 = sub3(self.alpha1, euler)
        z1[2] = wrap(z1[2])
        sp, cp = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        g0_inv = [[1, 0, -st], [0, cp, sp * ct], [0, -sp, cp * ct]]
        thc = clip(theta, -self.lim.g0_pitch_max_rad, self.lim.g0_pitch_max_rad)
        tt, ict = math.tan(thc), 1 / math.cos(thc)
        g0 = [[1, sp * tt, cp * tt], [0, cp, -sp], [0, sp * ict, cp * ict]]
        v1 = matvec3(g0_inv, add3(add3(mul3(self.L1, self.xi1), self.alpha2), mul3(self.A1, z1)))
        if self.v1f is None:
            self.v1f = list(v1)
        z2 = sub3(self.v1f, omega)
        zbar1 = sub3(z1, self.eps)
        dv1f = mul3(self.Gamma, sub3(v1, self.v1f))
        p, q, r = omega
        c = self.cf
        f1 = [c[0] * q * r - c[1] * q * Omega_T, c[2] * p * r + c[3] * p * Omega_T, c[4] * p * q]
        rhs = add3(add3(sub3(matvec3(transpose3(g0), zbar1), f1), dv1f), mul3(self.A2, z2))
        U234 = mul3(self.g1_inv, rhs)
        w = sub3(matvec3(g0, sub3(v1, self.v1f)), mul3(self.L1, self.xi1))
        self.eps = add3(mul3(self.eps_f, self.eps), mul3(self.eps_g, w))
        e = sub3(self.alpha1, x1d)
        e[2] = wrap(e[2])
        new = [
            (t11 * e[i] + t12 * self.alpha2[i], t21 * e[i] + t22 * self.alpha2[i])
            for i, (t11, t12, t21, t22) in enumerate(self.td)
        ]
        self.alpha1 = add3(x1d, [n[0] for n in new])
        self.alpha2 = [n[1] for n in new]
        self.v1f = add3(v1, mul3(self.cf_f, sub3(self.v1f, v1)))
        self.xi1 = add3(self.xi1, scale3(dt, z1))
        self.xi2 = add3(self.xi2, scale3(dt, z3))
        U = [U1, *U234]
        speeds, _sat = self.mixer.rotor_speeds(tuple(U))
        return U, x1d, speeds
