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
initialises alpha1 = x1d, alpha2 = 0, v1f = v1 and eps = 0 (bumpless start);
with ``filter_start: measured`` it starts them at the measured state instead:
alpha1 = x1, alpha2 = g0 x2 (the measured Euler rates), v1f = x2. The yaw
channel of the differentiator works on wrapped differences.

With ``eps_compensation: false`` eps stays zero, so zbar1 = z1~ (eqs 50, 53
without the compensation: the plain command-filtered law).

Internal state (:class:`IBSCFState`): xi1~ (eq 44, rectangle rule), alpha1,
alpha2, v1f, eps.
"""

from __future__ import annotations

from typing import NamedTuple

from offboard.controllers.common import (
    Cascade,
    ControllerParams,
    Trig,
    Vec3,
    VehicleState,
    attitude_error,
    g0_inv_mul,
    g0_mul,
    g0_t_mul,
    integrate_clamped,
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
    name = "ibs_cf"
    default_config = "configs/controller/ibs_cf.yaml"
    DIAG_ROTATIONAL = ("z1", "z2", "zbar1", "xi1", "v1", "v1f", "eps", "alpha1", "alpha2", "dv1f")

    def __init__(self, vehicle: VehicleParams, params: ControllerParams) -> None:
        super().__init__(vehicle, params)
        self._disc_dt: float | None = None
        self._eps_on = params.eps_compensation
        self._measured_start = params.filter_start == "measured"
        self.reset()

    def reset(self) -> None:
        zero = (0.0, 0.0, 0.0)
        self.state = IBSCFState(zero, None, zero, None, zero)
        self.translational.reset()

    def prepare(self, dt: float) -> None:
        """The filters' transition factors for period dt, computed once before the
        loop (offboard/controllers/filters.py)."""
        if dt != self._disc_dt:
            self._discretise(dt)

    def _discretise(self, dt: float) -> None:
        """Cache the exact transition factors for period dt."""
        cf, td = self.params.command_filter, self.params.tracking_differentiator
        A1 = self.gains.A1_1_s
        self._cf_f = tuple(lag_factor(g, dt) for g in cf.Gamma_1_s)
        self._eps_f = tuple(lag_factor(a, dt) for a in A1)
        self._eps_g = tuple(lag_input_gain(a, dt) for a in A1)
        self._td = tuple(
            td_transition(f1, f2, dt) for f1, f2 in zip(td.F1_1_s2, td.F2_1_s, strict=True)
        )
        self._disc_dt = dt

    def _eps_next(self, eps: Vec3, gdv: Vec3, xi1: Vec3) -> Vec3:
        """eq 53 over one period, exact for inputs held (filters.py): eps-dot = -A1 eps + w,
        w = -Lambda1 xi1~ + g0 (v1 - v1f), with gdv = g0 (v1 - v1f). With
        eps_compensation off eps stays at its start, 0."""
        if not self._eps_on:
            return eps
        ef, eg, L1 = self._eps_f, self._eps_g, self.gains.Lambda1_1_s2
        return (
            ef[0] * eps[0] + eg[0] * (gdv[0] - L1[0] * xi1[0]),
            ef[1] * eps[1] + eg[1] * (gdv[1] - L1[1] * xi1[1]),
            ef[2] * eps[2] + eg[2] * (gdv[2] - L1[2] * xi1[2]),
        )

    def _rotational(self, x: VehicleState, t: Trig, x1d: Vec3, dpsi_d: float, dt: float):
        if dt != self._disc_dt:
            self._discretise(dt)
        G = self.gains
        L1, A1, A2 = G.Lambda1_1_s2, G.A1_1_s, G.A2_1_s
        Gm = self.params.command_filter.Gamma_1_s
        s = self.state
        if s.alpha1 is None and self._measured_start:  # the filters start at the measured state
            s = s._replace(alpha1=x.euler_rad, alpha2=g0_mul(t, x.omega_flu), v1f=x.omega_flu)
        alpha1 = x1d if s.alpha1 is None else s.alpha1  # eq 42: x1f^d = alpha1
        al2 = s.alpha2  # eq 42: x1f^d-dot = alpha2
        z1 = attitude_error(alpha1, x.euler_rad)  # eq 44: z1~ = x1f^d - x1
        xi1 = s.xi1
        # eq 46: v1 = g0^-1 (Lambda1 xi1~ + x1f^d-dot + A1 z1~)
        v1 = g0_inv_mul(t, (
            L1[0] * xi1[0] + al2[0] + A1[0] * z1[0],
            L1[1] * xi1[1] + al2[1] + A1[1] * z1[1],
            L1[2] * xi1[2] + al2[2] + A1[2] * z1[2],
        ))  # fmt: skip
        v1f = v1 if s.v1f is None else s.v1f
        p, q, r = x.omega_flu
        z2 = (v1f[0] - p, v1f[1] - q, v1f[2] - r)  # eq 48: z2~ = v1f - x2
        eps = s.eps
        zbar1 = (z1[0] - eps[0], z1[1] - eps[1], z1[2] - eps[2])  # eq 50
        dv = (v1[0] - v1f[0], v1[1] - v1f[1], v1[2] - v1f[2])
        dv1f = (Gm[0] * dv[0], Gm[1] * dv[1], Gm[2] * dv[2])  # eq 41: v1f-dot
        # eq 53: v2 = g1^-1 (-f1 + g0^T zbar1 + v1f-dot + A2 z2~)
        omega, Omega_T = x.omega_flu, x.rotor_speed_sum_rad_s
        U234 = self.rot.moments(omega, Omega_T, g0_t_mul(t, zbar1), dv1f, A2, z2)

        # --- propagate the filters over [t_k, t_k+1) (exact ZOH, filters.py)
        cf = self._cf_f  # eq 41: v1f+ = v1 - e^(-Gamma dt) (v1 - v1f)
        v1f_next = (v1[0] - cf[0] * dv[0], v1[1] - cf[1] * dv[1], v1[2] - cf[2] * dv[2])
        gdv = g0_mul(t, dv)  # eq 53's g0 (v1 - v1f)
        eps_next = self._eps_next(eps, gdv, xi1)
        # eq 43 in error coordinates e = alpha1 - x1d (wrapped in yaw)
        (a11, a12, a21, a22), (b11, b12, b21, b22), (c11, c12, c21, c22) = self._td
        e0, e1 = alpha1[0] - x1d[0], alpha1[1] - x1d[1]
        e2 = wrap_pi(alpha1[2] - x1d[2])
        alpha1_next = (
            x1d[0] + a11 * e0 + a12 * al2[0],
            x1d[1] + b11 * e1 + b12 * al2[1],
            x1d[2] + c11 * e2 + c12 * al2[2],
        )
        alpha2_next = (a21 * e0 + a22 * al2[0], b21 * e1 + b22 * al2[1], c21 * e2 + c22 * al2[2])
        xi1_next = integrate_clamped(xi1, z1, dt, self.limits.attitude_integral_max_rad_s)
        new_state = IBSCFState(xi1_next, alpha1_next, alpha2_next, v1f_next, eps_next)
        diag = {
            "z1": z1, "z2": z2, "zbar1": zbar1, "xi1": xi1, "v1": v1, "v1f": v1f,
            "eps": eps, "alpha1": alpha1, "alpha2": al2, "dv1f": dv1f,
        }  # fmt: skip
        return U234, v1f, new_state, diag
