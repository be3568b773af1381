"""The paper's equations and first-principles mechanics, written out for the tests.

Nothing here imports the project's laws: each function is the equation as the
paper (or rigid-body mechanics) states it, in numpy, so that a test can hold
the project's code against it. A test that used the project's own helpers as
its reference would pass for a misunderstanding shared by both.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


def g0(phi: float, theta: float) -> np.ndarray:
    """Eq 3 / eq 7's g0: body rates (p, q, r) -> Euler rates (phi, theta, psi)."""
    sp, cp, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array([[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]])


def wrap(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def rotation_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi): body -> world (the paper's eq 1)."""
    cf, sf, ct, st, cs, ss = (
        math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi),
        math.sin(psi),
    )  # fmt: skip
    rz = np.array([[cs, -ss, 0.0], [ss, cs, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]])
    return rz @ ry @ rx


def torque_for(
    inertia: tuple[float, float, float],
    rotor_inertia: float,
    omega_T: float,
    omega: tuple[float, float, float],
    alpha: tuple[float, float, float],
) -> np.ndarray:
    """Euler's equations for a rigid body carrying rotors with angular momentum
    h = I_pz Omega_T along +z_body: the body torque that gives angular
    acceleration ``alpha`` at rates ``omega``:

        tau = I alpha + omega x (I omega) + omega x h
    """
    J = np.diag(inertia)
    w = np.asarray(omega, dtype=float)
    h = np.array([0.0, 0.0, rotor_inertia * omega_T])
    return J @ np.asarray(alpha, dtype=float) + np.cross(w, J @ w) + np.cross(w, h)


def rk4(f: Callable[[np.ndarray], np.ndarray], y0, duration: float, n: int = 100) -> np.ndarray:
    """Classic RK4 of y' = f(y) over ``duration`` in n steps (autonomous: every
    input is held, as the controllers hold theirs over a period)."""
    y = np.asarray(y0, dtype=float)
    h = duration / n
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y
