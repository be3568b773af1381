"""Exact zero-order-hold discretisations of IBS-CF's linear filters.

The controller runs at a fixed period dt and holds its inputs over the
period, so each linear filter has an exact discrete form (no integration
error at any rate):

- first-order lag x' = k (u - x)          -> x+ = u + e^(-k dt) (x - u)
  (eq 41's command filter with k = Gamma; eq 53's eps with k = A1)
- the linear tracking differentiator of eqs 42-43, per axis, in error
  coordinates e = alpha1 - x1d (x1d held): [e, alpha2]' = [[0, 1], [-F1, -F2]] [e, alpha2],
  so [e, alpha2]+ = expm(M dt) [e, alpha2] and alpha1+ = x1d + e+.

expm of that 2x2 matrix is written in closed form (Cayley-Hamilton / Putzer:
expm(M t) = e^(s t) [(c - s h) I + h M] with s = trace / 2 = -F2 / 2, d = s^2 - F1,
c = cosh, cos or 1 and h = sinh(q t) / q, sin(q t) / q or t for d > 0, < 0, = 0,
q = sqrt(|d|)): no numpy or scipy in the controller (scipy's import was the larger
part of offboard's import time), and equal to scipy's expm to 1e-12 relative
(tests/unit/test_controllers.py).
"""

from __future__ import annotations

import math


def lag_factor(k: float, dt: float) -> float:
    """e^(-k dt): x+ = u + f (x - u) for x' = k (u - x) with u held."""
    return math.exp(-k * dt)


def lag_input_gain(k: float, dt: float) -> float:
    """(1 - e^(-k dt)) / k: x+ = f x + g w for x' = -k x + w with w held."""
    return -math.expm1(-k * dt) / k


def td_transition(F1: float, F2: float, dt: float) -> tuple[float, float, float, float]:
    """expm([[0, 1], [-F1, -F2]] dt) as (a11, a12, a21, a22), in closed form (module
    docstring)."""
    s = -0.5 * F2
    d = s * s - F1
    if d > 0.0:
        q = math.sqrt(d)
        c, h = math.cosh(q * dt), math.sinh(q * dt) / q
    elif d < 0.0:
        q = math.sqrt(-d)
        c, h = math.cos(q * dt), math.sin(q * dt) / q
    else:  # critically damped: a double eigenvalue
        c, h = 1.0, dt
    g = math.exp(s * dt)
    diag = c - s * h  # the coefficient of I
    return (g * diag, g * h, -F1 * g * h, g * (diag - F2 * h))
