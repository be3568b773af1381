"""The airframe: physical parameters, rotor geometry and the mixer (paper eq 4).

Frames: body FLU (x forward, y left, z up), as the paper's eq 1 implies
(z up, thrust along +z_body). A rotor spinning counter-clockwise seen from
above turns about +z_body; its spin sign is s = +1, clockwise s = -1.

Mixer for rotor i at (x_i, y_i) with speed w_i [rad/s]:

    U1 = b * sum(w_i^2)                  collective thrust [N], along +z_body
    U2 = b * sum( y_i * w_i^2)           roll moment about +x_body [N m]
    U3 = b * sum(-x_i * w_i^2)           pitch moment about +y_body [N m]
    U4 = d * sum(-s_i * w_i^2)           yaw moment about +z_body [N m]
    Omega_T = sum(s_i * w_i)             signed rotor speed sum of eq 2 [rad/s]

A CCW rotor (s = +1) is driven by a +z motor torque, whose reaction on the
body is -z: hence the -s_i in U4. The rotor angular momentum I_pz * Omega_T
along +z_body gives the gyroscopic terms -I_pz q Omega_T, +I_pz p Omega_T of eq 2.

Layouts:
- ``plus`` (paper eq 4): rotor 1 left (0, +l), 2 rear (-l, 0), 3 right (0, -l),
  4 front (+l, 0); 1 and 3 spin CCW, 2 and 4 CW. Then eq 4 reads
  U2 = b l (w1^2 - w3^2), U3 = b l (w2^2 - w4^2) and, with the yaw-row misprint
  corrected (ERRATA 1), U4 = d (-w1^2 + w2^2 - w3^2 + w4^2), and
  Omega_T = w1 - w2 + w3 - w4 exactly as in eq 2.
- ``quad_x`` (PX4 "Quadrotor x" motor order, used by HIL_ACTUATOR_CONTROLS):
  1 front-right, 2 rear-left, 3 front-left, 4 rear-right at distance l from
  the centre (45 degrees); 1 and 2 spin CCW, 3 and 4 CW.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadcore.config import must_be_below, spec

LAYOUTS = ("plus", "quad_x")
# what the inverse mixer does with a request the rotors cannot meet (Mixer.rotor_speeds)
SATURATION_RULES = ("prioritised", "clip")


@dataclass(frozen=True)
class Inertia:
    x: float = spec(min=0.0, min_exclusive=True)
    y: float = spec(min=0.0, min_exclusive=True)
    z: float = spec(min=0.0, min_exclusive=True)


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of one quadrotor (configs/vehicle/*.yaml)."""

    mass_kg: float = spec(min=0.0, min_exclusive=True)
    gravity_m_s2: float = spec(min=0.0, min_exclusive=True)
    inertia_kg_m2: Inertia = spec()
    rotor_inertia_kg_m2: float = spec(min=0.0)  # I_pz
    thrust_coeff_N_s2: float = spec(min=0.0, min_exclusive=True)  # b
    drag_coeff_N_m_s2: float = spec(min=0.0, min_exclusive=True)  # d
    arm_length_m: float = spec(min=0.0, min_exclusive=True)  # l_a
    layout: str = spec(choices=LAYOUTS)
    esc_gain_1_s: float | None = spec(min=0.0, min_exclusive=True)  # K_m; null: ideal ESC
    rotor_speed_min_rad_s: float = spec(min=0.0)
    rotor_speed_max_rad_s: float = spec(min=0.0, min_exclusive=True)

    def validate(self) -> str | None:
        below = must_be_below(self, "rotor_speed_min_rad_s", "rotor_speed_max_rad_s")
        if below:
            return below
        if self.thrust_max_N <= self.mass_kg * self.gravity_m_s2:
            return (
                f"the rotors cannot lift the vehicle: max thrust {self.thrust_max_N:.2f} N "
                f"<= weight {self.mass_kg * self.gravity_m_s2:.2f} N"
            )
        return None

    @property
    def thrust_max_N(self) -> float:
        return 4.0 * self.thrust_coeff_N_s2 * self.rotor_speed_max_rad_s**2

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Rotor speed at which the four rotors carry the weight (eq 4, U1 = m g)."""
        return math.sqrt(self.mass_kg * self.gravity_m_s2 / (4.0 * self.thrust_coeff_N_s2))


def rotor_geometry(layout: str, arm_length_m: float) -> tuple[tuple[float, float, float], ...]:
    """(x_i [m], y_i [m], spin sign s_i) of the four rotors in body FLU."""
    l = arm_length_m
    if layout == "plus":
        return ((0.0, l, 1.0), (-l, 0.0, -1.0), (0.0, -l, 1.0), (l, 0.0, -1.0))
    if layout == "quad_x":
        a = l / math.sqrt(2.0)
        return ((a, -a, 1.0), (-a, a, 1.0), (a, a, -1.0), (-a, -a, -1.0))
    raise ValueError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")


class Mixer:
    """Eq 4 for a given geometry, its inverse and the rotor speed saturation.

    ``saturation`` is the rule for a request the rotors cannot meet:
    ``prioritised`` (the default, and the vehicle's FC mixer) gives way in the
    order roll/pitch > thrust > yaw (:meth:`rotor_speeds`); ``clip`` clamps each
    rotor's squared speed to its limits on its own (per-rotor clipping: the
    roll and pitch moments are then what is left after the clamps)."""

    def __init__(self, params: VehicleParams, saturation: str = "prioritised") -> None:
        if saturation not in SATURATION_RULES:
            known = ", ".join(SATURATION_RULES)
            raise ValueError(f"unknown mixer saturation rule {saturation!r}; known: {known}")
        self.params = params
        self.saturation = saturation
        self._clip = saturation == "clip"
        geo = rotor_geometry(params.layout, params.arm_length_m)
        b, d = params.thrust_coeff_N_s2, params.drag_coeff_N_m_s2
        self.spin = tuple(s for (_x, _y, s) in geo)
        # Rows: U1, U2, U3, U4; columns: w_i^2.
        self.matrix = (
            tuple(b for _ in geo),
            tuple(b * y for (_x, y, _s) in geo),
            tuple(-b * x for (x, _y, _s) in geo),
            tuple(-d * s for (_x, _y, s) in geo),
        )
        self.inverse = _invert4(self.matrix)
        shares = [row[0] for row in self.inverse]
        if max(shares) - min(shares) > 1e-9 * abs(shares[0]):
            raise ValueError("the collective thrust must be shared equally by the rotors")
        self._thrust_share = shares[0]
        self.w_min = params.rotor_speed_min_rad_s
        self.w_max = params.rotor_speed_max_rad_s
        self._sq_lo, self._sq_hi = self.w_min**2, self.w_max**2
        tol = 1e-12 * self._sq_hi  # round-off is not saturation
        self._sq_lo_tol, self._sq_hi_tol = self._sq_lo - tol, self._sq_hi + tol

    def forward(self, w: tuple[float, ...] | list[float]) -> tuple[float, float, float, float]:
        """Rotor speeds [rad/s] -> (U1 [N], U2, U3, U4 [N m]). Written out (no
        generator, no sum(): the vehicle logs it for every truth row), the same
        products summed left to right as the plant's step (sim_bridge/dynamics/plant.py)."""
        w1, w2, w3, w4 = w
        s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
        (a1, a2, a3, a4), (b1, b2, b3, b4), (c1, c2, c3, c4), (d1, d2, d3, d4) = self.matrix
        return (
            a1 * s1 + a2 * s2 + a3 * s3 + a4 * s4,
            b1 * s1 + b2 * s2 + b3 * s3 + b4 * s4,
            c1 * s1 + c2 * s2 + c3 * s3 + c4 * s4,
            d1 * s1 + d2 * s2 + d3 * s3 + d4 * s4,
        )

    def signed_speed_sum(self, w: tuple[float, ...] | list[float]) -> float:
        """Omega_T of eq 2."""
        return sum(s * wi for s, wi in zip(self.spin, w, strict=True))

    def rotor_speeds(self, U: tuple[float, ...] | list[float]) -> tuple[tuple[float, ...], bool]:
        """Inverse of eq 4 with saturation: (U1..U4) -> (w_1..w_4 [rad/s], saturated).

        When the exact inverse asks for a squared speed outside [w_min^2, w_max^2],
        the request gives way in the order roll/pitch > thrust > yaw, as PX4's
        mixer does without airmode:
        1. roll and pitch are kept; only if they alone exceed the rotors'
           spread are they scaled down together (direction kept);
        2. the collective thrust is shifted as little as possible to make room
           for roll and pitch;
        3. yaw is scaled down (never reversed) to fit around that collective.
        With the ``clip`` rule each squared speed is clamped to [w_min^2, w_max^2]
        on its own instead. ``saturated`` says that the applied U differs from the
        request.
        """
        lo, hi = self._sq_lo, self._sq_hi
        inv = self.inverse
        U1, U2, U3, U4 = U
        (a1, a2, a3, a4), (b1, b2, b3, b4), (c1, c2, c3, c4), (d1, d2, d3, d4) = inv
        s1 = a1 * U1 + a2 * U2 + a3 * U3 + a4 * U4
        s2 = b1 * U1 + b2 * U2 + b3 * U3 + b4 * U4
        s3 = c1 * U1 + c2 * U2 + c3 * U3 + c4 * U4
        s4 = d1 * U1 + d2 * U2 + d3 * U3 + d4 * U4
        lt, ht = self._sq_lo_tol, self._sq_hi_tol
        if lt <= s1 <= ht and lt <= s2 <= ht and lt <= s3 <= ht and lt <= s4 <= ht:
            sqrt = math.sqrt
            return (
                sqrt(lo if s1 < lo else hi if s1 > hi else s1),
                sqrt(lo if s2 < lo else hi if s2 > hi else s2),
                sqrt(lo if s3 < lo else hi if s3 > hi else s3),
                sqrt(lo if s4 < lo else hi if s4 > hi else s4),
            ), False
        if self._clip:  # per-rotor clipping (NaN passes, as above)
            sqrt = math.sqrt
            return (
                sqrt(lo if s1 < lo else hi if s1 > hi else s1),
                sqrt(lo if s2 < lo else hi if s2 > hi else s2),
                sqrt(lo if s3 < lo else hi if s3 > hi else s3),
                sqrt(lo if s4 < lo else hi if s4 > hi else s4),
            ), True
        rp = [row[1] * U2 + row[2] * U3 for row in inv]
        yw = [row[3] * U4 for row in inv]
        if not math.isfinite(sum(rp) + sum(yw) + U1):  # moments beyond float range
            c = math.sqrt(min(max(self._thrust_share * U1, lo), hi)) if math.isfinite(U1) else 0.0
            return (c, c, c, c), True
        span = hi - lo
        rp_range = max(rp) - min(rp)
        if rp_range > span:  # 1. roll/pitch alone do not fit
            scale = span / rp_range  # (not r * span / rp_range: that can overflow)
            rp = [r * scale for r in rp]
        # 2. the collective closest to the request that leaves room for roll/pitch
        c = self._thrust_share * U1
        c = min(max(c, lo - min(rp)), hi - max(rp))
        # 3. the largest yaw fraction k in [0, 1] with lo <= c + rp_i + k yw_i <= hi
        k = 1.0
        for r, y in zip(rp, yw, strict=True):
            if y > 0.0:
                k = min(k, (hi - c - r) / y)
            elif y < 0.0:
                k = min(k, (lo - c - r) / y)
        k = max(k, 0.0)
        return tuple(
            [math.sqrt(min(max(c + r + k * y, lo), hi)) for r, y in zip(rp, yw, strict=True)]
        ), True


def _invert4(m: tuple[tuple[float, ...], ...]) -> tuple[tuple[float, ...], ...]:
    """Inverse of a 4x4 matrix by Gauss-Jordan elimination with partial pivoting."""
    n = 4
    a = [list(row) + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(m)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(a[r][col]))
        if abs(a[pivot][col]) < 1e-300:
            raise ValueError("mixer matrix is singular: check the rotor layout and spin signs")
        a[col], a[pivot] = a[pivot], a[col]
        inv_p = 1.0 / a[col][col]
        a[col] = [v * inv_p for v in a[col]]
        for r in range(n):
            if r != col:
                f = a[r][col]
                a[r] = [vr - f * vc for vr, vc in zip(a[r], a[col], strict=True)]
    return tuple(tuple(row[n:]) for row in a)
