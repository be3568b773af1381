"""Reference trajectories with analytic derivatives (world ENU, z up).

Each trajectory is a pure function of time returning a :class:`RefSample`:
position, velocity and acceleration (the controllers need x3d, its first and
second derivatives: eqs 25, 28, 40) and yaw with its rate (eq 10's psi_d and
its derivative, the third row of x1d-dot).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

from quadcore.scenario import HelixSpec, HoverSpec, PointToPointSpec, ReferenceSpec


class RefSample(NamedTuple):
    pos_enu: tuple[float, float, float]  # x3d [m]
    vel_enu: tuple[float, float, float]  # x3d-dot [m/s]
    acc_enu: tuple[float, float, float]  # x3d-ddot [m/s^2]
    yaw_rad: float  # psi_d
    yaw_rate_rad_s: float  # psi_d-dot


class Trajectory(Protocol):
    def sample(self, t: float) -> RefSample: ...


def min_jerk(t: float, duration: float) -> tuple[float, float, float]:
    """Quintic min-jerk blend s(t) in [0, 1] with s', s'' zero at both ends.

    s = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = t / T clamped to [0, 1]. This is
    eq 55's polynomial with a_z2 = 0 (ERRATA 11): z = z0 + (z1 - z0) s.
    """
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= duration:
        return 1.0, 0.0, 0.0
    tau = t / duration
    t2, t3 = tau * tau, tau * tau * tau
    s = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / duration
    dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (duration * duration)
    return s, ds, dds


class Helix:
    """Eq 55: circle of radius R at angular rate w, min-jerk climb, constant yaw."""

    def __init__(self, spec: HelixSpec) -> None:
        self.spec = spec

    def sample(self, t: float) -> RefSample:
        sp = self.spec
        R, w = sp.radius_m, sp.angular_rate_rad_s
        cx, cy = sp.center_enu_m
        c, s = math.cos(w * t), math.sin(w * t)
        b, db, ddb = min_jerk(t, sp.climb_time_s)
        dz = sp.z_end_m - sp.z_start_m
        return RefSample(
            (cx + R * c, cy + R * s, sp.z_start_m + dz * b),
            (-R * w * s, R * w * c, dz * db),
            (-R * w * w * c, -R * w * w * s, dz * ddb),
            sp.yaw_rad,  # eq 55, fourth line: psi_d(t) = 0 (ERRATA 5), here configurable
            0.0,
        )


class Hover:
    def __init__(self, spec: HoverSpec) -> None:
        self._sample = RefSample(
            tuple(spec.position_enu_m), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), spec.yaw_rad, 0.0
        )

    def sample(self, t: float) -> RefSample:
        return self._sample


class PointToPoint:
    """Straight leg from start to end, min-jerk in time, at rest at both ends."""

    def __init__(self, spec: PointToPointSpec) -> None:
        self.spec = spec
        self._d = tuple(e - s for s, e in zip(spec.start_enu_m, spec.end_enu_m, strict=True))

    def sample(self, t: float) -> RefSample:
        sp = self.spec
        b, db, ddb = min_jerk(t - sp.start_time_s, sp.duration_s)
        d = self._d
        return RefSample(
            tuple(s0 + di * b for s0, di in zip(sp.start_enu_m, d, strict=True)),
            tuple(di * db for di in d),
            tuple(di * ddb for di in d),
            sp.yaw_rad,
            0.0,
        )


def make_trajectory(spec: ReferenceSpec) -> Trajectory:
    if spec.kind == "helix":
        return Helix(spec.helix)
    if spec.kind == "hover":
        return Hover(spec.hover)
    if spec.kind == "point_to_point":
        return PointToPoint(spec.point_to_point)
    raise ValueError(f"unknown reference kind {spec.kind!r}")
