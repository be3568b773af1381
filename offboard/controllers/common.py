"""What IBS and IBS-CF share: parameters, state/output types, the
translational law (paper steps 3-4, eqs 25-40) and the attitude kinematics
g0 (eq 3/7), f1 (eq 7) used by both rotational laws.

Frames: world ENU (z up), body FLU, Euler Z-Y-X, as the paper (eqs 1-8).
All gains are diagonal; each is given per axis (x, y, z) or (phi, theta, psi).

Domain limits (ERRATA 10), all configured in ``limits``:
- eq 37's z row divides by c_phi c_theta: the divisor is floored at
  cos(tilt_max_rad), so U1's tilt compensation stops growing past tilt_max;
- U1 is clamped to [thrust_min_N, thrust_max_N] (thrust_min_N > 0, so the
  division by U1 of the horizontal block is always defined, and a demand
  for less than zero thrust becomes the minimum thrust);
- eq 39's arcsin arguments are clamped to [-sin(tilt_max), sin(tilt_max)]:
  each desired angle is limited to +-tilt_max;
- g0 (tan theta, 1/cos theta) is evaluated with theta clamped to
  +-g0_pitch_max_rad, so it stays finite as theta -> +-90 deg; g0^-1 is
  bounded everywhere and needs no clamp;
- the integrals xi1, xi2 are clamped per axis (anti-windup);
- rotor speeds saturate in the inverse mixer (quadcore.airframe.Mixer).
If an output is still non-finite (only for states far outside any flight
envelope, e.g. |position| ~ 1e300), the step returns the level hover command,
sets ``fault`` and leaves the internal state untouched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from offboard.reference.trajectories import RefSample
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import spec
from quadcore.rotations import wrap_pi

Vec3 = tuple[float, float, float]


# ---------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Gains:
    """Diagonal gains of eqs 13, 22, 28, 37 (and 46, 53), per axis."""

    Lambda1_1_s2: tuple[float, ...] = spec(length=3, min=0.0)  # attitude integral
    A1_1_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)  # attitude
    A2_1_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)  # body rate
    Lambda2_1_s2: tuple[float, ...] = spec(length=3, min=0.0)  # position integral
    A3_1_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)  # position
    A4_1_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)  # velocity


@dataclass(frozen=True)
class Limits:
    tilt_max_rad: float = spec(min=0.0, min_exclusive=True, max=1.5)
    g0_pitch_max_rad: float = spec(min=0.0, min_exclusive=True, max=1.56)
    thrust_min_N: float = spec(min=0.0, min_exclusive=True)
    thrust_max_N: float = spec(min=0.0, min_exclusive=True)
    attitude_integral_max_rad_s: float = spec(min=0.0, min_exclusive=True)
    position_integral_max_m_s: float = spec(min=0.0, min_exclusive=True)

    def validate(self) -> str | None:
        if self.thrust_min_N >= self.thrust_max_N:
            return "thrust_min_N must be below thrust_max_N"
        return None


@dataclass(frozen=True)
class CommandFilterParams:
    """Eq 41: v1f' = Gamma (v1 - v1f). Gamma is a bandwidth [1/s] (ERRATA 6)."""

    Gamma_1_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)


@dataclass(frozen=True)
class TrackingDifferentiatorParams:
    """Eq 43: alpha2' = -F2 alpha2 - F1 (alpha1 - x1d)."""

    F1_1_s2: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)
    F2_1_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)


@dataclass(frozen=True)
class ControllerParams:
    """configs/controller/*.yaml. IBS-CF needs the two filter sections."""

    kind: str = spec(choices=("ibs", "ibs_cf"))
    gains: Gains = spec()
    limits: Limits = spec()
    command_filter: CommandFilterParams | None = spec(default=None)
    tracking_differentiator: TrackingDifferentiatorParams | None = spec(default=None)

    def validate(self) -> str | None:
        if self.kind == "ibs_cf" and (
            self.command_filter is None or self.tracking_differentiator is None
        ):
            return "kind ibs_cf needs 'command_filter' and 'tracking_differentiator'"
        if self.kind == "ibs" and (self.command_filter or self.tracking_differentiator):
            return "kind ibs takes no 'command_filter' or 'tracking_differentiator'"
        return None


# -------------------------------------------------------------- I/O of a step
class VehicleState(NamedTuple):
    """What a controller step reads (world ENU, body FLU, SI)."""

    pos_enu: Vec3  # x3
    vel_enu: Vec3  # x4
    euler_rad: Vec3  # x1 = (phi, theta, psi), Z-Y-X
    omega_flu: Vec3  # x2 = (p, q, r)
    rotor_speed_sum_rad_s: float = 0.0  # Omega_T of eq 2 (0 if not measured)


class ControlOutput(NamedTuple):
    """The whole cascade, so a caller can cut it at any level."""

    U: tuple[float, float, float, float]  # U1 [N], U2..U4 [N m] (commanded)
    x1d_rad: Vec3  # desired attitude (eq 39 + psi_d), for the attitude level
    rates_cmd_flu: Vec3  # the body rates step 2 tracks: v1 (IBS) or v1f (IBS-CF)
    rotor_speeds_rad_s: tuple[float, ...]  # inverse mixer with saturation
    rotor_saturated: bool
    fault: bool  # non-finite intermediate: hover fallback returned
    diag: dict[str, object]  # backstepping variables of this step (see each law)


# ------------------------------------------------------ shared building blocks
def g0_matrix(phi: float, theta: float, pitch_max: float) -> tuple[Vec3, Vec3, Vec3]:
    """g0 of eq 3/7 (body rates -> Euler rates), theta clamped to +-pitch_max."""
    th = min(max(theta, -pitch_max), pitch_max)
    sp, cp = math.sin(phi), math.cos(phi)
    ct, tt = math.cos(th), math.tan(th)
    return ((1.0, sp * tt, cp * tt), (0.0, cp, -sp), (0.0, sp / ct, cp / ct))


def g0_inv_mul(phi: float, theta: float, v: Vec3) -> Vec3:
    """g0^-1 v (Euler rates -> body rates); bounded for every attitude."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return (v[0] - st * v[2], cp * v[1] + sp * ct * v[2], -sp * v[1] + cp * ct * v[2])


def mat_mul(M: tuple[Vec3, Vec3, Vec3], v: Vec3) -> Vec3:
    return (
        M[0][0] * v[0] + M[0][1] * v[1] + M[0][2] * v[2],
        M[1][0] * v[0] + M[1][1] * v[1] + M[1][2] * v[2],
        M[2][0] * v[0] + M[2][1] * v[1] + M[2][2] * v[2],
    )


def mat_t_mul(M: tuple[Vec3, Vec3, Vec3], v: Vec3) -> Vec3:
    """M^T v."""
    return (
        M[0][0] * v[0] + M[1][0] * v[1] + M[2][0] * v[2],
        M[0][1] * v[0] + M[1][1] * v[1] + M[2][1] * v[2],
        M[0][2] * v[0] + M[1][2] * v[1] + M[2][2] * v[2],
    )


def attitude_error(x1d: Vec3, x1: Vec3) -> Vec3:
    """x1d - x1 with the yaw difference wrapped to [-pi, pi) (eqs 10, 44)."""
    return (x1d[0] - x1[0], x1d[1] - x1[1], wrap_pi(x1d[2] - x1[2]))


def clamp3(v: Vec3, lim: float) -> Vec3:
    return (
        min(max(v[0], -lim), lim),
        min(max(v[1], -lim), lim),
        min(max(v[2], -lim), lim),
    )


class RotationalModel:
    """f1 and g1^-1 of eq 7 from the nominal vehicle (eq 8's coefficients)."""

    def __init__(self, vehicle: VehicleParams) -> None:
        I = vehicle.inertia_kg_m2
        self.Ix, self.Iy, self.Iz = I.x, I.y, I.z
        self.cf1 = (I.y - I.z) / I.x
        self.cf2 = vehicle.rotor_inertia_kg_m2 / I.x
        self.cf3 = (I.z - I.x) / I.y
        self.cf4 = vehicle.rotor_inertia_kg_m2 / I.y
        self.cf5 = (I.x - I.y) / I.z

    def f1(self, omega: Vec3, Omega_T: float) -> Vec3:
        p, q, r = omega
        return (
            self.cf1 * q * r - self.cf2 * q * Omega_T,
            self.cf3 * p * r + self.cf4 * p * Omega_T,
            self.cf5 * p * q,
        )

    def moments(self, rhs: Vec3) -> Vec3:
        """v2 = g1^-1 rhs (eqs 22, 53): g1 = diag(1/Ix, 1/Iy, 1/Iz)."""
        return (self.Ix * rhs[0], self.Iy * rhs[1], self.Iz * rhs[2])


class TranslationalLaw:
    """Steps 3-4 (eqs 25-40), shared by IBS and IBS-CF.

    Internal state: xi2, the integral of the position error z3 (eq 25),
    integrated by the rectangle rule at the controller rate.
    """

    def __init__(self, vehicle: VehicleParams, gains: Gains, limits: Limits) -> None:
        self.m = vehicle.mass_kg
        self.g = vehicle.gravity_m_s2
        self.gains = gains
        self.limits = limits
        self.sin_tilt_max = math.sin(limits.tilt_max_rad)
        self.cos_tilt_max = math.cos(limits.tilt_max_rad)
        self.xi2: Vec3 = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.xi2 = (0.0, 0.0, 0.0)

    def compute(
        self,
        x3: Vec3,
        x4: Vec3,
        euler: Vec3,
        x3d: Vec3,
        dx3d: Vec3,
        ddx3d: Vec3,
        psi_d: float,
    ) -> tuple[float, float, float, Vec3, Vec3, Vec3]:
        """-> (U1, phi_d, theta_d, z3, z4, a_cmd); does not change the state.

        a_cmd is the acceleration eq 37 asks of the thrust vector, g2 v4 + f2
        (world ENU, gravity removed), before the domain clamps.
        """
        L2, A3, A4 = self.gains.Lambda2_1_s2, self.gains.A3_1_s, self.gains.A4_1_s
        xi2 = self.xi2
        z3 = (x3d[0] - x3[0], x3d[1] - x3[1], x3d[2] - x3[2])  # eq 25
        v3 = tuple(L2[i] * xi2[i] + dx3d[i] + A3[i] * z3[i] for i in range(3))  # eq 28
        z4 = (v3[0] - x4[0], v3[1] - x4[1], v3[2] - x4[2])  # eq 32
        # eq 40: v3-dot = x3d-ddot + A3 (x3d-dot - x4) + Lambda2 z3
        dv3 = tuple(ddx3d[i] + A3[i] * (dx3d[i] - x4[i]) + L2[i] * z3[i] for i in range(3))
        # eq 37 right side: g2 v4 = -f2 + z3 + v3-dot + A4 z4, with f2 = (0, 0, -g)
        a_x = z3[0] + dv3[0] + A4[0] * z4[0]
        a_y = z3[1] + dv3[1] + A4[1] * z4[1]
        a_z = z3[2] + dv3[2] + A4[2] * z4[2] + self.g
        lim = self.limits
        # z row of g2 (ERRATA 2): c_phi c_theta U1 / m = a_z, solved for U1 first
        tilt_cos = max(math.cos(euler[0]) * math.cos(euler[1]), self.cos_tilt_max)
        U1 = self.m * a_z / tilt_cos
        U1 = min(max(U1, lim.thrust_min_N), lim.thrust_max_N)
        # rotated 2x2 block: (U1/m) [[s_psi, c_psi], [-c_psi, s_psi]] [v4_1, v4_2] = [a_x, a_y]
        s_psi, c_psi = math.sin(euler[2]), math.cos(euler[2])
        k = self.m / U1
        v41 = k * (s_psi * a_x - c_psi * a_y)  # = sin(phi_d)
        v42 = k * (c_psi * a_x + s_psi * a_y)  # = cos(phi_d) sin(theta_d)
        smax = self.sin_tilt_max
        phi_d = math.asin(min(max(v41, -smax), smax))  # eq 39
        theta_d = math.asin(min(max(v42 / math.cos(phi_d), -smax), smax))  # eq 39
        return U1, phi_d, theta_d, z3, z4, (a_x, a_y, a_z - self.g)

    def advance(self, z3: Vec3, dt: float) -> None:
        """xi2 += z3 dt (eq 25), clamped (anti-windup)."""
        lim = self.limits.position_integral_max_m_s
        xi2 = self.xi2
        self.xi2 = clamp3((xi2[0] + z3[0] * dt, xi2[1] + z3[1] * dt, xi2[2] + z3[2] * dt), lim)

    def hover_U(self) -> tuple[float, float, float, float]:
        return (self.m * self.g, 0.0, 0.0, 0.0)


class Cascade:
    """The step template of both controllers: steps 3-4 (shared), then the
    controller's steps 1-2 (``_rotational``), then the inverse mixer.

    A subclass keeps all its internal signals in one immutable ``state``
    tuple, replaced (never mutated) after each successful step, so a step can
    be replayed from a saved state: ``ctrl.state = saved``.
    """

    def __init__(self, vehicle: VehicleParams, params: ControllerParams) -> None:
        self.vehicle = vehicle
        self.params = params
        self.gains = params.gains
        self.limits = params.limits
        self.translational = TranslationalLaw(vehicle, params.gains, params.limits)
        self.rot = RotationalModel(vehicle)
        self.mixer = Mixer(vehicle)
        self.state = None  # set by the subclass's reset()

    def step(self, x: VehicleState, ref: RefSample, dt: float) -> ControlOutput:
        """One control period of length dt [s] (the state is held over it)."""
        U1, phi_d, theta_d, z3, z4, a_cmd = self.translational.compute(
            x.pos_enu, x.vel_enu, x.euler_rad, ref.pos_enu, ref.vel_enu, ref.acc_enu, ref.yaw_rad
        )
        x1d = (phi_d, theta_d, ref.yaw_rad)
        U234, rates_cmd, new_state, diag = self._rotational(x, x1d, ref.yaw_rate_rad_s, dt)
        U = (U1, *U234)
        if not math.isfinite(sum(U) + sum(rates_cmd) + phi_d + theta_d):
            return self._fallback(ref.yaw_rad)
        self.state = new_state
        self.translational.advance(z3, dt)
        w, saturated = self.mixer.rotor_speeds(U)
        diag["z3"] = z3
        diag["z4"] = z4
        diag["a_cmd"] = a_cmd
        diag["xi2"] = self.translational.xi2
        return ControlOutput(U, x1d, rates_cmd, w, saturated, False, diag)

    def _rotational(self, x: VehicleState, x1d: Vec3, dpsi_d: float, dt: float):
        raise NotImplementedError

    def _fallback(self, psi_d: float) -> ControlOutput:
        U = self.translational.hover_U()
        w, saturated = self.mixer.rotor_speeds(U)
        return ControlOutput(U, (0.0, 0.0, psi_d), (0.0, 0.0, 0.0), w, saturated, True, {})
