"""Command-filtered integral backstepping, IBS-CF (paper section IV, eqs 41-54).

Steps 3-4 (position) are the same law as IBS (eqs 28, 37, 39, 40:
:class:`~offboard.controllers.common.TranslationalLaw`); steps 1-2 replace
the analytic derivatives by filters:

- the tracking differentiator (eqs 42-43) turns x1d into x1f^d = alpha1 and
  its derivative alpha2 (ERRATA 7: eq 46's x1f^d-dot is alpha2);
- the command filter (eq 41) turns v1 into v1f and its derivative Gamma (v1 - v1f);
- eps (eq 53) compensates the filtering error; eqs 51 and 53 are implemented
  as printed (ERRATA 8: V2 omits the xi term and eps-dot carries -Lambda1 xi).

Discretisation (offboard/controllers/filters.py): every filter is linear with
its input held over the control period, so each is propagated exactly. The
filter states at t_k come from inputs up to t_{k-1}; the inputs computed at t_k
(x1d, v1, the eps forcing) drive them over [t_k, t_k+1). The first step
initialises alpha1 = x1d, alpha2 = 0, v1f = v1 and eps = 0 (bumpless start).
The yaw channel of the differentiator works on wrapped differences.

Internal state (:class:`IBSCFState`): xi1~ (eq 44, rectangle rule), alpha1,
alpha2, v1f, eps.
"""

from __future__ import annotations

from typing import NamedTuple

from offboard.controllers.common import (
    Cascade,
    ControllerParams,
    Vec3,
    VehicleState,
    attitude_error,
    clamp3,
    g0_inv_mul,
    g0_matrix,
    mat_mul,
    mat_t_mul,
)
from offboard.controllers.filters import lag_factor, lag_input_gain, td_transition
from quadcore.airframe import VehicleParams
from quadcore.rotations import wrap_pi


class IBSCFState(NamedTuple):
    xi1: Vec3  # integral of z1~ [rad s]
    alpha1: Vec3 | None  # x1f^d (None before the first step)
    alpha2: Vec3  # x1f^d-dot
    v1f: Vec3 | None  # filtered v1
    eps: Vec3  # filtered unachieved part of v1


class IBSCFController(Cascade):
    def __init__(self, vehicle: VehicleParams, params: ControllerParams) -> None:
        super().__init__(vehicle, params)
        self._disc_dt: float | None = None
        self.reset()

    def reset(self) -> None:
        zero = (0.0, 0.0, 0.0)
        self.state = IBSCFState(zero, None, zero, None, zero)
        self.translational.reset()

    def _discretise(self, dt: float) -> None:
        """Cache the exact transition factors for period dt."""
        cf, td, A1 = (
            self.params.command_filter,
            self.params.tracking_differentiator,
            self.gains.A1_1_s,
        )
        self._cf_f = tuple(lag_factor(g, dt) for g in cf.Gamma_1_s)
        self._eps_f = tuple(lag_factor(a, dt) for a in A1)
        self._eps_g = tuple(lag_input_gain(a, dt) for a in A1)
        self._td = tuple(
            td_transition(f1, f2, dt) for f1, f2 in zip(td.F1_1_s2, td.F2_1_s, strict=True)
        )
        self._disc_dt = dt

    def _rotational(self, x: VehicleState, x1d: Vec3, dpsi_d: float, dt: float):
        if dt != self._disc_dt:
            self._discretise(dt)
        G, L = self.gains, self.limits
        L1, A1, A2 = G.Lambda1_1_s2, G.A1_1_s, G.A2_1_s
        Gamma = self.params.command_filter.Gamma_1_s
        phi, theta, _psi = x.euler_rad
        s = self.state
        alpha1 = x1d if s.alpha1 is None else s.alpha1  # eq 42: x1f^d = alpha1
        alpha2 = s.alpha2  # eq 42: x1f^d-dot = alpha2
        z1 = attitude_error(alpha1, x.euler_rad)  # eq 44: z1~ = x1f^d - x1
        xi1 = s.xi1
        # eq 46: v1 = g0^-1 (Lambda1 xi1~ + x1f^d-dot + A1 z1~)
        v1 = g0_inv_mul(
            phi, theta, tuple(L1[i] * xi1[i] + alpha2[i] + A1[i] * z1[i] for i in range(3))
        )
        v1f = v1 if s.v1f is None else s.v1f
        omega = x.omega_flu
        z2 = (v1f[0] - omega[0], v1f[1] - omega[1], v1f[2] - omega[2])  # eq 48
        eps = s.eps
        zbar1 = (z1[0] - eps[0], z1[1] - eps[1], z1[2] - eps[2])  # eq 50
        dv1f = tuple(Gamma[i] * (v1[i] - v1f[i]) for i in range(3))  # eq 41
        g0 = g0_matrix(phi, theta, L.g0_pitch_max_rad)
        g0tzb = mat_t_mul(g0, zbar1)
        f1 = self.rot.f1(omega, x.rotor_speed_sum_rad_s)
        # eq 53: v2 = g1^-1 (-f1 + g0^T zbar1 + v1f-dot + A2 z2~)
        U234 = self.rot.moments(
            tuple(-f1[i] + g0tzb[i] + dv1f[i] + A2[i] * z2[i] for i in range(3))
        )

        # --- propagate the filters over [t_k, t_k+1) (exact ZOH, filters.py)
        # eq 41: v1f+ = v1 + e^(-Gamma dt) (v1f - v1)
        cf = self._cf_f
        v1f_next = tuple(v1[i] + cf[i] * (v1f[i] - v1[i]) for i in range(3))
        # eq 53: eps-dot = -A1 eps + w, w = -Lambda1 xi1~ + g0 (v1 - v1f)
        g0dv = mat_mul(g0, (v1[0] - v1f[0], v1[1] - v1f[1], v1[2] - v1f[2]))
        ef, eg = self._eps_f, self._eps_g
        eps_next = tuple(ef[i] * eps[i] + eg[i] * (-L1[i] * xi1[i] + g0dv[i]) for i in range(3))
        # eq 43 in error coordinates e = alpha1 - x1d (wrapped in yaw)
        a1n, a2n = [], []
        for i in range(3):
            e = alpha1[i] - x1d[i] if i < 2 else wrap_pi(alpha1[i] - x1d[i])
            p11, p12, p21, p22 = self._td[i]
            a1n.append(x1d[i] + p11 * e + p12 * alpha2[i])
            a2n.append(p21 * e + p22 * alpha2[i])
        xi1_next = clamp3(
            (xi1[0] + z1[0] * dt, xi1[1] + z1[1] * dt, xi1[2] + z1[2] * dt),
            L.attitude_integral_max_rad_s,
        )
        new_state = IBSCFState(xi1_next, tuple(a1n), tuple(a2n), v1f_next, eps_next)
        diag = {
            "z1": z1,
            "z2": z2,
            "zbar1": zbar1,
            "xi1": xi1,
            "v1": v1,
            "v1f": v1f,
            "eps": eps,
            "alpha1": alpha1,
            "alpha2": alpha2,
            "dv1f": dv1f,
        }
        return U234, v1f, new_state, diag
