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
from quadcore.airframe import SATURATION_RULES, Mixer, VehicleParams
from quadcore.config import must_be_below, spec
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
        return must_be_below(self, "thrust_min_N", "thrust_max_N")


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
class DerivativeFilterParams:
    """IBS's x1d-dot (roll, pitch) and v1-dot as low-passed backward differences.

    Each derivative d is the first-order lag d' = w (delta - d) of the backward
    difference delta_k = (u_k - u_{k-1}) / dt, held over the period and
    propagated exactly: d_k = delta_k + e^(-w dt) (d_{k-1} - delta_k) (the
    "dirty derivative" of a sampled signal; w -> infinity gives the raw
    difference). w is a bandwidth [1/s], like IBS-CF's Gamma (eq 41), given for
    x1d's roll and pitch (psi_d-dot is analytic) and for v1's three axes.
    """

    x1d_bandwidth_1_s: tuple[float, ...] = spec(length=2, min=0.0, min_exclusive=True)  # phi, theta
    v1_bandwidth_1_s: tuple[float, ...] = spec(length=3, min=0.0, min_exclusive=True)


FILTER_STARTS = ("bumpless", "measured")


@dataclass(frozen=True)
class ControllerParams:
    """configs/controller/*.yaml. IBS-CF needs the two filter sections.

    Options (each default keeps the paper's law as first implemented here):
    ``mixer_saturation`` the inverse mixer's rule (quadcore.airframe.Mixer:
    prioritised or per-rotor clip); IBS only: ``derivative_filter`` (null: raw
    backward differences); IBS-CF only: ``eps_compensation`` (false: eqs 50 and
    53 without eps, zbar1 = z1~) and ``filter_start`` (bumpless: alpha1 = x1d,
    alpha2 = 0, v1f = v1 on the first step; measured: alpha1 = x1, alpha2 = the
    measured Euler rates g0 x2, v1f = x2).
    """

    kind: str = spec(choices=("ibs", "ibs_cf"))
    gains: Gains = spec()
    limits: Limits = spec()
    command_filter: CommandFilterParams | None = spec(default=None)
    tracking_differentiator: TrackingDifferentiatorParams | None = spec(default=None)
    mixer_saturation: str = spec(choices=SATURATION_RULES, default="prioritised")
    derivative_filter: DerivativeFilterParams | None = spec(default=None)
    eps_compensation: bool = spec(default=True)
    filter_start: str = spec(choices=FILTER_STARTS, default="bumpless")

    def validate(self) -> str | None:
        if self.kind == "ibs_cf" and (
            self.command_filter is None or self.tracking_differentiator is None
        ):
            return "kind ibs_cf needs 'command_filter' and 'tracking_differentiator'"
        if self.kind == "ibs" and (self.command_filter or self.tracking_differentiator):
            return "kind ibs takes no 'command_filter' or 'tracking_differentiator'"
        if self.kind == "ibs" and (not self.eps_compensation or self.filter_start != "bumpless"):
            return "kind ibs has no filters: 'eps_compensation' and 'filter_start' are IBS-CF's"
        if self.kind == "ibs_cf" and self.derivative_filter is not None:
            return "kind ibs_cf filters by eqs 41-43: 'derivative_filter' is IBS's"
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
# The hot path is written for CPython: scalars and 3-tuples, no numpy, no
# generator expressions (tools/bench.py measures it against a numpy version).


class Trig(NamedTuple):
    """Sines and cosines of the current attitude x1, computed once per step.
    ``tt``/``ict`` are tan(theta) and 1/cos(theta) with theta clamped to
    +-g0_pitch_max_rad, for g0 (eq 3/7)."""

    sphi: float
    cphi: float
    sth: float
    cth: float
    spsi: float
    cpsi: float
    tt: float
    ict: float


def trig_of(euler: Vec3, pitch_max: float) -> Trig:
    phi, theta, psi = euler
    th = pitch_max if theta > pitch_max else -pitch_max if theta < -pitch_max else theta
    return Trig(
        math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta),
        math.sin(psi), math.cos(psi), math.tan(th), 1.0 / math.cos(th),
    )  # fmt: skip


def g0_mul(t: Trig, v: Vec3) -> Vec3:
    """g0 v (eq 3: body rates -> Euler rates)."""
    v0, v1, v2 = v
    sphi, cphi, _sth, _cth, _spsi, _cpsi, tt, ict = t
    return (
        v0 + sphi * tt * v1 + cphi * tt * v2,
        cphi * v1 - sphi * v2,
        sphi * ict * v1 + cphi * ict * v2,
    )


def g0_t_mul(t: Trig, v: Vec3) -> Vec3:
    """g0^T v (eqs 22, 53)."""
    v0, v1, v2 = v
    sphi, cphi, _sth, _cth, _spsi, _cpsi, tt, ict = t
    return (
        v0,
        sphi * tt * v0 + cphi * v1 + sphi * ict * v2,
        cphi * tt * v0 - sphi * v1 + cphi * ict * v2,
    )


def g0_inv_mul(t: Trig, v: Vec3) -> Vec3:
    """g0^-1 v (eqs 13, 46: Euler rates -> body rates); bounded for every attitude."""
    v0, v1, v2 = v
    sphi, cphi, sth, cth, _spsi, _cpsi, _tt, _ict = t
    return (v0 - sth * v2, cphi * v1 + sphi * cth * v2, -sphi * v1 + cphi * cth * v2)


def attitude_error(x1d: Vec3, x1: Vec3) -> Vec3:
    """x1d - x1 with the yaw difference wrapped to [-pi, pi) (eqs 10, 44)."""
    return (x1d[0] - x1[0], x1d[1] - x1[1], wrap_pi(x1d[2] - x1[2]))


def integrate_clamped(xi: Vec3, z: Vec3, dt: float, lim: float) -> Vec3:
    """xi + z dt (rectangle rule), each component clamped to +-lim (anti-windup)."""
    a, b, c = xi[0] + z[0] * dt, xi[1] + z[1] * dt, xi[2] + z[2] * dt
    return (
        lim if a > lim else -lim if a < -lim else a,
        lim if b > lim else -lim if b < -lim else b,
        lim if c > lim else -lim if c < -lim else c,
    )


class RotationalModel:
    """f1 and g1^-1 of eq 7 from the nominal vehicle (eq 8's coefficients), applied in
    :meth:`moments`."""

    def __init__(self, vehicle: VehicleParams) -> None:
        I = vehicle.inertia_kg_m2
        self.Ix, self.Iy, self.Iz = I.x, I.y, I.z
        self.cf1 = (I.y - I.z) / I.x
        self.cf2 = vehicle.rotor_inertia_kg_m2 / I.x
        self.cf3 = (I.z - I.x) / I.y
        self.cf4 = vehicle.rotor_inertia_kg_m2 / I.y
        self.cf5 = (I.x - I.y) / I.z

    def moments(
        self, omega: Vec3, Omega_T: float, g0t_z: Vec3, rate_dot: Vec3, A2: Vec3, z2: Vec3
    ) -> Vec3:
        """v2 = g1^-1 (-f1 + g0^T z + rate-dot + A2 z2), g1^-1 = diag(Ix, Iy, Iz):
        eq 22 (IBS: z = z1, rate-dot = v1-dot) and eq 53 (IBS-CF: z = zbar1,
        rate-dot = v1f-dot)."""
        p, q, r = omega
        f1x = self.cf1 * q * r - self.cf2 * q * Omega_T  # f1 of eq 7
        f1y = self.cf3 * p * r + self.cf4 * p * Omega_T
        f1z = self.cf5 * p * q
        return (
            self.Ix * (-f1x + g0t_z[0] + rate_dot[0] + A2[0] * z2[0]),
            self.Iy * (-f1y + g0t_z[1] + rate_dot[1] + A2[1] * z2[1]),
            self.Iz * (-f1z + g0t_z[2] + rate_dot[2] + A2[2] * z2[2]),
        )


def _axis_law(
    l2: float,
    a3: float,
    a4: float,
    xi2: float,
    x3d: float,
    dx3d: float,
    ddx3d: float,
    x3: float,
    x4: float,
) -> tuple[float, float, float]:
    """Eqs 25-40 for one axis -> (z3, z4, right side of eq 37 without -f2)."""
    z3 = x3d - x3  # eq 25
    v3 = l2 * xi2 + dx3d + a3 * z3  # eq 28
    z4 = v3 - x4  # eq 32
    dv3 = ddx3d + a3 * (dx3d - x4) + l2 * z3  # eq 40
    return z3, z4, z3 + dv3 + a4 * z4  # eq 37: z3 + v3-dot + A4 z4  # fmt: skip


class TranslationalLaw:
    """Steps 3-4 (eqs 25-40), shared by IBS and IBS-CF.

    Internal state: xi2, the integral of the position error z3 (eq 25),
    integrated by the rectangle rule at the controller rate.
    """

    def __init__(self, vehicle: VehicleParams, gains: Gains, limits: Limits) -> None:
        self.m = vehicle.mass_kg
        self.g = vehicle.gravity_m_s2
        self.limits = limits
        self._axes = tuple(zip(gains.Lambda2_1_s2, gains.A3_1_s, gains.A4_1_s, strict=True))
        self.sin_tilt_max = math.sin(limits.tilt_max_rad)
        self.cos_tilt_max = math.cos(limits.tilt_max_rad)
        self.xi2: Vec3 = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.xi2 = (0.0, 0.0, 0.0)

    def compute(
        self, x3: Vec3, x4: Vec3, t: Trig, x3d: Vec3, dx3d: Vec3, ddx3d: Vec3
    ) -> tuple[float, float, float, Vec3, Vec3, Vec3]:
        """-> (U1, phi_d, theta_d, z3, z4, a_cmd); does not change the state.

        a_cmd is the acceleration eq 37 asks of the thrust vector, g2 v4 + f2
        (world ENU, gravity removed), before the domain clamps.
        """
        (lx, ax3, ax4), (ly, ay3, ay4), (lz, az3, az4) = self._axes
        xi2 = self.xi2
        z3x, z4x, a_x = _axis_law(lx, ax3, ax4, xi2[0], x3d[0], dx3d[0], ddx3d[0], x3[0], x4[0])
        z3y, z4y, a_y = _axis_law(ly, ay3, ay4, xi2[1], x3d[1], dx3d[1], ddx3d[1], x3[1], x4[1])
        z3z, z4z, a_z = _axis_law(lz, az3, az4, xi2[2], x3d[2], dx3d[2], ddx3d[2], x3[2], x4[2])
        lim = self.limits
        # z row of g2 (ERRATA 2): c_phi c_theta U1 / m = a_z + g (f2 = (0, 0, -g)),
        # solved for U1 first, with the current attitude
        tilt_cos = t.cphi * t.cth
        if tilt_cos < self.cos_tilt_max:
            tilt_cos = self.cos_tilt_max
        U1 = self.m * (a_z + self.g) / tilt_cos
        U1 = (
            lim.thrust_min_N
            if U1 < lim.thrust_min_N
            else lim.thrust_max_N
            if U1 > lim.thrust_max_N
            else U1
        )
        # the rotated 2x2 block: (U1/m) [[s_psi, c_psi], [-c_psi, s_psi]] [v4_1, v4_2] = [a_x, a_y]
        k = self.m / U1
        v41 = k * (t.spsi * a_x - t.cpsi * a_y)  # = sin(phi_d)
        smax = self.sin_tilt_max
        phi_d = math.asin(smax if v41 > smax else -smax if v41 < -smax else v41)  # eq 39
        v42 = k * (t.cpsi * a_x + t.spsi * a_y) / math.cos(phi_d)  # = sin(theta_d)
        theta_d = math.asin(smax if v42 > smax else -smax if v42 < -smax else v42)  # eq 39
        return U1, phi_d, theta_d, (z3x, z3y, z3z), (z4x, z4y, z4z), (a_x, a_y, a_z)

    def advance(self, z3: Vec3, dt: float) -> None:
        """xi2 += z3 dt (eq 25), clamped (anti-windup)."""
        self.xi2 = integrate_clamped(self.xi2, z3, dt, self.limits.position_integral_max_m_s)

    def hover_U(self) -> tuple[float, float, float, float]:
        return (self.m * self.g, 0.0, 0.0, 0.0)


class Cascade:
    """The step template of both controllers: steps 3-4 (shared), then the
    controller's steps 1-2 (``_rotational``), then the inverse mixer.

    A subclass keeps all its internal signals in one immutable ``state``
    tuple, replaced (never mutated) after each successful step, so a step can
    be replayed from a saved state: ``ctrl.state = saved`` (and
    ``ctrl.translational.xi2``).

    ``diag`` holds the subclass's steps 1-2 signals (:attr:`DIAG_ROTATIONAL`, each
    a 3-vector, in that order), then steps 3-4's (:attr:`DIAG_TRANSLATIONAL`);
    :meth:`diag_columns` names their components for a log, without a step.
    """

    DIAG_ROTATIONAL: tuple[str, ...] = ()  # declared by the subclass
    DIAG_TRANSLATIONAL: tuple[str, ...] = ("z3", "z4", "xi2", "a_cmd")
    # the controller protocol (offboard/controllers/protocol.py); name and
    # default_config are the subclass's
    output_levels = ("motors", "thrust_torque", "rates", "attitude")
    Params = ControllerParams

    def __init__(self, vehicle: VehicleParams, params: ControllerParams) -> None:
        self.vehicle = vehicle
        self.params = params
        self.gains = params.gains
        self.limits = params.limits
        self.translational = TranslationalLaw(vehicle, params.gains, params.limits)
        self.rot = RotationalModel(vehicle)
        self.mixer = Mixer(vehicle, params.mixer_saturation)
        self.state = None  # set by the subclass's reset()

    def diag_columns(self) -> list[str]:
        """``diag_<name>_<i>`` for every component of ``diag``, in its order."""
        names = (*self.DIAG_ROTATIONAL, *self.DIAG_TRANSLATIONAL)
        return [f"diag_{n}_{i}" for n in names for i in range(3)]

    def prepare(self, dt: float) -> None:
        """Precompute what depends on the control period dt [s], so that the first
        step costs what the others do (called before the loop; optional)."""

    def step(self, x: VehicleState, ref: RefSample, dt: float) -> ControlOutput:
        """One control period of length dt [s] (the state is held over it)."""
        t = trig_of(x.euler_rad, self.limits.g0_pitch_max_rad)
        U1, phi_d, theta_d, z3, z4, a_cmd = self.translational.compute(
            x.pos_enu, x.vel_enu, t, ref.pos_enu, ref.vel_enu, ref.acc_enu
        )
        x1d = (phi_d, theta_d, ref.yaw_rad)
        U234, rates, new_state, diag = self._rotational(x, t, x1d, ref.yaw_rate_rad_s, dt)
        U = (U1, U234[0], U234[1], U234[2])
        if not math.isfinite(
            U1 + U234[0] + U234[1] + U234[2] + rates[0] + rates[1] + rates[2] + phi_d + theta_d
        ):
            return self._fallback(ref.yaw_rad)
        self.state = new_state
        self.translational.advance(z3, dt)
        w, saturated = self.mixer.rotor_speeds(U)
        diag["z3"] = z3
        diag["z4"] = z4
        diag["xi2"] = self.translational.xi2
        diag["a_cmd"] = a_cmd
        return ControlOutput(U, x1d, rates, w, saturated, False, diag)

    def _rotational(self, x: VehicleState, t: Trig, x1d: Vec3, dpsi_d: float, dt: float):
        """Steps 1-2 -> ((U2, U3, U4), tracked body rates, new state, diag)."""
        raise NotImplementedError

    def _fallback(self, psi_d: float) -> ControlOutput:
        U = self.translational.hover_U()
        w, saturated = self.mixer.rotor_speeds(U)
        return ControlOutput(U, (0.0, 0.0, psi_d), (0.0, 0.0, 0.0), w, saturated, True, {})
