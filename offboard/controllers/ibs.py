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

Internal state (:class:`IBSState`): xi1 (eq 10, rectangle rule), the previous
x1d and v1 for the differences.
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
    g0_t_mul,
    integrate_clamped,
)
from quadcore.airframe import VehicleParams


class IBSState(NamedTuple):
    xi1: Vec3  # integral of z1 [rad s]
    x1d_prev: Vec3 | None  # x1d of the previous step (None before the first)
    v1_prev: Vec3 | None  # v1 of the previous step


class IBSController(Cascade):
    name = "ibs"
    default_config = "configs/controller/ibs.yaml"
    DIAG_ROTATIONAL = ("z1", "z2", "xi1", "v1", "dx1d", "dv1")

    def __init__(self, vehicle: VehicleParams, params: ControllerParams) -> None:
        super().__init__(vehicle, params)
        self.reset()

    def reset(self) -> None:
        self.state = IBSState((0.0, 0.0, 0.0), None, None)
        self.translational.reset()

    def _rotational(self, x: VehicleState, t: Trig, x1d: Vec3, dpsi_d: float, dt: float):
        G = self.gains
        L1, A1, A2 = G.Lambda1_1_s2, G.A1_1_s, G.A2_1_s
        s = self.state
        # x1d-dot: backward difference (psi_d-dot analytic)
        if s.x1d_prev is None:
            dx1d = (0.0, 0.0, dpsi_d)
        else:
            dx1d = ((x1d[0] - s.x1d_prev[0]) / dt, (x1d[1] - s.x1d_prev[1]) / dt, dpsi_d)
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
        # eq 22: v2 = g1^-1 (-f1 + g0^T z1 + v1-dot + A2 z2)
        U234 = self.rot.moments(x.omega_flu, x.rotor_speed_sum_rad_s, g0_t_mul(t, z1), dv1, A2, z2)
        xi1_next = integrate_clamped(xi1, z1, dt, self.limits.attitude_integral_max_rad_s)
        diag = {"z1": z1, "z2": z2, "xi1": xi1, "v1": v1, "dx1d": dx1d, "dv1": dv1}
        return U234, v1, IBSState(xi1_next, x1d, v1), diag
