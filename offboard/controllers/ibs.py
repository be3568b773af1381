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
    Vec3,
    VehicleState,
    attitude_error,
    clamp3,
    g0_inv_mul,
    g0_matrix,
    mat_t_mul,
)
from quadcore.airframe import VehicleParams


class IBSState(NamedTuple):
    xi1: Vec3  # integral of z1 [rad s]
    x1d_prev: Vec3 | None  # x1d of the previous step (None before the first)
    v1_prev: Vec3 | None  # v1 of the previous step


class IBSController(Cascade):
    def __init__(self, vehicle: VehicleParams, params: ControllerParams) -> None:
        super().__init__(vehicle, params)
        self.reset()

    def reset(self) -> None:
        self.state = IBSState((0.0, 0.0, 0.0), None, None)
        self.translational.reset()

    def _rotational(self, x: VehicleState, x1d: Vec3, dpsi_d: float, dt: float):
        G, L = self.gains, self.limits
        L1, A1, A2 = G.Lambda1_1_s2, G.A1_1_s, G.A2_1_s
        phi, theta, _psi = x.euler_rad
        s = self.state
        # x1d-dot: backward difference (psi_d-dot analytic)
        if s.x1d_prev is None:
            dx1d = (0.0, 0.0, dpsi_d)
        else:
            dx1d = (
                (x1d[0] - s.x1d_prev[0]) / dt,
                (x1d[1] - s.x1d_prev[1]) / dt,
                dpsi_d,
            )
        z1 = attitude_error(x1d, x.euler_rad)  # eq 10
        xi1 = s.xi1
        # eq 13: v1 = g0^-1 (Lambda1 xi1 + x1d-dot + A1 z1)
        v1 = g0_inv_mul(
            phi, theta, tuple(L1[i] * xi1[i] + dx1d[i] + A1[i] * z1[i] for i in range(3))
        )
        omega = x.omega_flu
        z2 = (v1[0] - omega[0], v1[1] - omega[1], v1[2] - omega[2])  # eq 17
        # v1-dot: backward difference
        if s.v1_prev is None:
            dv1 = (0.0, 0.0, 0.0)
        else:
            dv1 = tuple((v1[i] - s.v1_prev[i]) / dt for i in range(3))
        g0 = g0_matrix(phi, theta, L.g0_pitch_max_rad)
        g0tz1 = mat_t_mul(g0, z1)
        f1 = self.rot.f1(omega, x.rotor_speed_sum_rad_s)
        # eq 22: v2 = g1^-1 (-f1 + g0^T z1 + v1-dot + A2 z2)
        U234 = self.rot.moments(tuple(-f1[i] + g0tz1[i] + dv1[i] + A2[i] * z2[i] for i in range(3)))
        xi1_next = clamp3(
            (xi1[0] + z1[0] * dt, xi1[1] + z1[1] * dt, xi1[2] + z1[2] * dt),
            L.attitude_integral_max_rad_s,
        )
        diag = {"z1": z1, "z2": z2, "xi1": xi1, "v1": v1, "dx1d": dx1d, "dv1": dv1}
        return U234, v1, IBSState(xi1_next, x1d, v1), diag
