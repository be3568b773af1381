"""Integral backstepping, IBS (paper section III, eqs 9-40).

Steps 3-4 (position) are :class:`~offboard.controllers.common.TranslationalLaw`;
this module is steps 1-2 (attitude, body rate).

Derivatives that the paper leaves to the implementer (ERRATA, "What the
paper leaves open"): x1d-dot and v1-dot are backward differences at the
controller rate, (x_k - x_{k-1}) / dt, except psi_d-dot, which the reference
gives analytically. On the first step (no previous sample) both are zero.
This is the practical choice on a real vehicle, and it is what makes IBS's
moments spike when a disturbance step makes x1d-dot jump: the jump in v1
divided by dt enters v1-dot (eq 22). The spike scales with the controller rate.

Option ``derivative_filter`` (common.DerivativeFilterParams; off by default):
both differences pass through a first-order low-pass of bandwidth w, exact
for the difference held over the period, d_k = delta_k + e^(-w dt) (d_{k-1} -
delta_k), so the spike of a jump J is about w J instead of J / dt (a fair
baseline beside IBS-CF, whose command filter bounds it by Gamma J). psi_d-dot
stays analytic.

Internal state (:class:`IBSState`): xi1 (eq 10, rectangle rule), the previous
x1d and v1 for the differences, and the filtered derivatives (zero when the
filter is off).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from offboard.controllers.common import (
    Cascade,
    ControllerParams,
    Trig,
    Vec3,
    VehicleState,
    attitude_error,
    g0_inv_mul,
    g0_t_mul,
    integrate_clamped,
)
from quadcore.airframe import VehicleParams


class IBSState(NamedTuple):
    xi1: Vec3  # integral of z1 [rad s]
    x1d_prev: Vec3 | None  # x1d of the previous step (None before the first)
    v1_prev: Vec3 | None  # v1 of the previous step
    dx1d_f: Vec3 = (0.0, 0.0, 0.0)  # filtered x1d-dot (derivative_filter only)
    dv1_f: Vec3 = (0.0, 0.0, 0.0)  # filtered v1-dot (derivative_filter only)


def low_pass(raw: Vec3, prev: Vec3, f: Vec3) -> Vec3:
    """d_k = delta_k + e^(-w dt) (d_k-1 - delta_k) per axis, f = e^(-w dt): the exact
    ZOH step of d' = w (delta - d) (DerivativeFilterParams)."""
    return (
        raw[0] + f[0] * (prev[0] - raw[0]),
        raw[1] + f[1] * (prev[1] - raw[1]),
        raw[2] + f[2] * (prev[2] - raw[2]),
    )


class IBSController(Cascade):
    name = "ibs"
    default_config = "configs/controller/ibs.yaml"
    DIAG_ROTATIONAL = ("z1", "z2", "xi1", "v1", "dx1d", "dv1")

    def __init__(self, vehicle: VehicleParams, params: ControllerParams) -> None:
        super().__init__(vehicle, params)
        self._filter_dt: float | None = None
        self._fx: Vec3 | None = None  # e^(-w dt) of the x1d-dot filter (None: raw)
        self._fv: Vec3 | None = None  # ... of the v1-dot filter
        self.reset()

    def prepare(self, dt: float) -> None:
        """The derivative filters' factors e^(-w dt) for period dt (if configured)."""
        f = self.params.derivative_filter
        if f is not None and dt != self._filter_dt:
            self._fx = (*(math.exp(-w * dt) for w in f.x1d_bandwidth_1_s), 0.0)
            self._fv = tuple(math.exp(-w * dt) for w in f.v1_bandwidth_1_s)
            self._filter_dt = dt

    def reset(self) -> None:
        self.state = IBSState((0.0, 0.0, 0.0), None, None)
        self.translational.reset()

    def _rotational(self, x: VehicleState, t: Trig, x1d: Vec3, dpsi_d: float, dt: float):
        G = self.gains
        L1, A1, A2 = G.Lambda1_1_s2, G.A1_1_s, G.A2_1_s
        s = self.state
        if self.params.derivative_filter is not None:
            self.prepare(dt)
        fx, fv = self._fx, self._fv
        # x1d-dot: backward difference (psi_d-dot analytic)
        if s.x1d_prev is None:
            dx1d = (0.0, 0.0, dpsi_d)
        else:
            dx1d = ((x1d[0] - s.x1d_prev[0]) / dt, (x1d[1] - s.x1d_prev[1]) / dt, dpsi_d)
            if fx is not None:  # low-passed (roll, pitch; the yaw factor is 0: analytic)
                dx1d = low_pass(dx1d, s.dx1d_f, fx)
        z1 = attitude_error(x1d, x.euler_rad)  # eq 10
        xi1 = s.xi1
        # eq 13: v1 = g0^-1 (Lambda1 xi1 + x1d-dot + A1 z1)
        v1 = g0_inv_mul(t, (
            L1[0] * xi1[0] + dx1d[0] + A1[0] * z1[0],
            L1[1] * xi1[1] + dx1d[1] + A1[1] * z1[1],
            L1[2] * xi1[2] + dx1d[2] + A1[2] * z1[2],
        ))  # fmt: skip
        p, q, r = x.omega_flu
        z2 = (v1[0] - p, v1[1] - q, v1[2] - r)  # eq 17
        # v1-dot: backward difference
        vp = s.v1_prev
        if vp is None:
            dv1 = (0.0, 0.0, 0.0)
        else:
            dv1 = ((v1[0] - vp[0]) / dt, (v1[1] - vp[1]) / dt, (v1[2] - vp[2]) / dt)
            if fv is not None:
                dv1 = low_pass(dv1, s.dv1_f, fv)
        # eq 22: v2 = g1^-1 (-f1 + g0^T z1 + v1-dot + A2 z2)
        U234 = self.rot.moments(x.omega_flu, x.rotor_speed_sum_rad_s, g0_t_mul(t, z1), dv1, A2, z2)
        xi1_next = integrate_clamped(xi1, z1, dt, self.limits.attitude_integral_max_rad_s)
        diag = {"z1": z1, "z2": z2, "xi1": xi1, "v1": v1, "dx1d": dx1d, "dv1": dv1}
        if fx is None:
            return U234, v1, IBSState(xi1_next, x1d, v1), diag
        return U234, v1, IBSState(xi1_next, x1d, v1, dx1d, dv1), diag
