"""Geometric tracking control on SE(3): T. Lee, M. Leok, N. H. McClamroch, "Geometric
tracking control of a quadrotor UAV on SE(3)", IEEE CDC 2010 (equation numbers below
are that paper's).

Frames: world ENU (e3 up), body FLU, thrust along +b3, so Lee's eq 11 (written with
e3 down and thrust along -b3) reads here with +m g e3; the attitude errors (eqs 10-11)
and the moment law (eq 13) are frame-free. The gains are per unit mass and inertia
(kx/m, kv/m [1/s^2, 1/s]; kR/J, kOmega/J per axis [1/s^2, 1/s]) so that one file
flies every airframe (docs/controllers.md, "Airframes and gains"); the defaults
(configs/controller/se3.yaml) are Lee's section V position gains and an attitude pair
chosen for the ESC lag of this project's vehicles (the file says why).

What the reference does not give: the reference carries no jerk or snap, so the
desired angular velocity is the yaw rate only, Omega_d = R_d^T (0, 0, psi_d-dot), and
Omega_d-dot = 0 (RotorPy's SE3Control makes the same choice with Omega_d = 0).

Domain limits (configured in ``limits``): the desired thrust vector's tilt is limited
to tilt_max (its horizontal part is scaled down), and f to [thrust_min, thrust_max]
(fractions of the weight and of the nominal vehicle's maximum thrust).

Output levels: thrust_torque (f, M), motors (the inverse mixer of (f, M)), attitude
(R_d as Z-Y-X Euler angles) and rates: Omega_c = R^T R_d Omega_d - (kR/kOmega) e_R,
the body rates that null eq 13's feedback part (e_Omega = -(kR/kOmega) e_R).
No internal state: reset() and prepare() have nothing to do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from offboard.controllers.common import ControlOutput, Vec3, VehicleState
from offboard.reference.trajectories import RefSample
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import spec
from quadcore.rotations import Mat3, euler_from_rot, rot_from_euler


@dataclass(frozen=True)
class SE3Gains:
    """Lee's kx, kv, kR, kOmega, normalised by mass and inertia, per axis."""

    kx_1_s2: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)
    kv_1_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)
    kR_1_s2: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)
    kOmega_1_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)


@dataclass(frozen=True)
class SE3Limits:
    tilt_max_rad: float = spec(min=0.0, min_exclusive=True, max=1.5)
    thrust_min_weight_frac: float = spec(min=0.0, min_exclusive=True, max=1.0)
    thrust_max_frac: float = spec(min=0.0, min_exclusive=True, max=1.0, doc="of 4 b w_max^2")


@dataclass(frozen=True)
class SE3Params:
    """configs/controller/se3.yaml."""

    kind: str = spec(choices=("se3",))
    gains: SE3Gains = spec()
    limits: SE3Limits = spec()


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(a: Vec3) -> Vec3:
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return (a[0] / n, a[1] / n, a[2] / n)


def _mul(R: Mat3, v: Vec3) -> Vec3:
    """R v."""
    return tuple(R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2] for i in range(3))


def _tmul(R: Mat3, v: Vec3) -> Vec3:
    """R^T v."""
    return tuple(R[0][i] * v[0] + R[1][i] * v[1] + R[2][i] * v[2] for i in range(3))


def _columns(b1: Vec3, b2: Vec3, b3: Vec3) -> Mat3:
    return ((b1[0], b2[0], b3[0]), (b1[1], b2[1], b3[1]), (b1[2], b2[2], b3[2]))


def attitude_error(Rd: Mat3, R: Mat3) -> Vec3:
    """e_R = 1/2 (R_d^T R - R^T R_d)^vee (eq 10)."""
    # E = R_d^T R; (E - E^T)^vee = (E32 - E23, E13 - E31, E21 - E12)
    E = [[sum(Rd[k][i] * R[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    return (
        0.5 * (E[2][1] - E[1][2]),
        0.5 * (E[0][2] - E[2][0]),
        0.5 * (E[1][0] - E[0][1]),
    )


def tilt_limited(F: Vec3, tilt_max: float, F_z_min: float) -> Vec3:
    """F with its vertical part at least F_z_min and its tilt at most tilt_max (the
    horizontal part scaled down, the vertical kept)."""
    fz = F[2] if F[2] > F_z_min else F_z_min
    h = math.hypot(F[0], F[1])
    h_max = fz * math.tan(tilt_max)
    k = h_max / h if h > h_max else 1.0
    return (F[0] * k, F[1] * k, fz)


class SE3Controller:
    """Lee-Leok-McClamroch 2010 (module docstring)."""

    name = "se3"
    output_levels = ("motors", "thrust_torque", "rates", "attitude")
    Params = SE3Params
    default_config = "configs/controller/se3.yaml"
    DIAG = ("ex", "ev", "eR", "eOmega", "b3d", "F_des")

    def __init__(self, vehicle: VehicleParams, params: SE3Params) -> None:
        self.vehicle, self.params = vehicle, params
        self.m, self.g = vehicle.mass_kg, vehicle.gravity_m_s2
        I = vehicle.inertia_kg_m2
        self.J = (I.x, I.y, I.z)
        lim = params.limits
        self.thrust_min_N = lim.thrust_min_weight_frac * self.m * self.g
        self.thrust_max_N = lim.thrust_max_frac * vehicle.thrust_max_N
        self.mixer = Mixer(vehicle)

    def reset(self) -> None:
        """No internal state."""

    def prepare(self, dt: float) -> None:
        """Nothing depends on the period."""

    def diag_columns(self) -> list[str]:
        return [f"diag_{n}_{i}" for n in self.DIAG for i in range(3)]

    def step(self, x: VehicleState, ref: RefSample, dt: float) -> ControlOutput:
        G, m, g, J = self.params.gains, self.m, self.g, self.J
        kx, kv, kR, kW = G.kx_1_s2, G.kv_1_s, G.kR_1_s2, G.kOmega_1_s
        R = rot_from_euler(*x.euler_rad)
        ex = tuple(x.pos_enu[i] - ref.pos_enu[i] for i in range(3))  # eq 6: e_x = x - x_d
        ev = tuple(x.vel_enu[i] - ref.vel_enu[i] for i in range(3))  # eq 7: e_v = v - v_d
        # eq 12's vector (e3 up): F_d = -kx e_x - kv e_v + m g e3 + m x_d-ddot
        F = tuple(m * (-kx[i] * ex[i] - kv[i] * ev[i] + ref.acc_enu[i]) for i in range(3))
        F = (F[0], F[1], F[2] + m * g)
        F = tilt_limited(F, self.params.limits.tilt_max_rad, self.thrust_min_N)
        b3 = (R[0][2], R[1][2], R[2][2])
        f = F[0] * b3[0] + F[1] * b3[1] + F[2] * b3[2]  # eq 12: f = F_d . R e3
        f = min(max(f, self.thrust_min_N), self.thrust_max_N)
        b3d = _unit(F)  # b3d = F_d / |F_d|
        b1c = (math.cos(ref.yaw_rad), math.sin(ref.yaw_rad), 0.0)  # heading of psi_d
        b2d = _unit(_cross(b3d, b1c))  # b2d = b3d x b1d / |b3d x b1d|
        Rd = _columns(_cross(b2d, b3d), b2d, b3d)  # R_d = [b2d x b3d, b2d, b3d]
        eR = attitude_error(Rd, R)  # eq 10
        Wd = _tmul(Rd, (0.0, 0.0, ref.yaw_rate_rad_s))  # Omega_d (yaw rate only)
        RtRdWd = _tmul(R, _mul(Rd, Wd))  # R^T R_d Omega_d
        W = x.omega_flu
        eW = tuple(W[i] - RtRdWd[i] for i in range(3))  # eq 11: e_Omega
        JW = (J[0] * W[0], J[1] * W[1], J[2] * W[2])
        WxJW = _cross(W, JW)
        WxRtRdWd = _cross(W, RtRdWd)
        # eq 13: M = -kR e_R - kOmega e_Omega + Omega x J Omega - J (Omega^ R^T R_d Omega_d)
        M = tuple(J[i] * (-kR[i] * eR[i] - kW[i] * eW[i] - WxRtRdWd[i]) + WxJW[i] for i in range(3))
        rates = tuple(RtRdWd[i] - kR[i] / kW[i] * eR[i] for i in range(3))
        U = (f, M[0], M[1], M[2])
        w, sat = self.mixer.rotor_speeds(U)
        diag = {"ex": ex, "ev": ev, "eR": eR, "eOmega": eW, "b3d": b3d, "F_des": F}
        return ControlOutput(U, euler_from_rot(Rd), rates, w, sat, False, diag)
