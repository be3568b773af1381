"""Exact zero-order-hold discretisations of IBS-CF's linear filters.

The controller runs at a fixed period dt and holds its inputs over the
period, so each linear filter has an exact discrete form (no integration
error at any rate):

- first-order lag x' = k (u - x)          -> x+ = u + e^(-k dt) (x - u)
  (eq 41's command filter with k = Gamma; eq 53's eps with k = A1)
- the linear tracking differentiator of eqs 42-43, per axis, in error
  coordinates e = alpha1 - x1d (x1d held): [e, alpha2]' = [[0, 1], [-F1, -F2]] [e, alpha2],
  so [e, alpha2]+ = expm(M dt) [e, alpha2] and alpha1+ = x1d + e+.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm


def lag_factor(k: float, dt: float) -> float:
    """e^(-k dt): x+ = u + f (x - u) for x' = k (u - x) with u held."""
    return math.exp(-k * dt)


def lag_input_gain(k: float, dt: float) -> float:
    """(1 - e^(-k dt)) / k: x+ = f x + g w for x' = -k x + w with w held."""
    return -math.expm1(-k * dt) / k


def td_transition(F1: float, F2: float, dt: float) -> tuple[float, float, float, float]:
    """expm([[0, 1], [-F1, -F2]] dt) as (a11, a12, a21, a22)."""
    Phi = expm(np.array([[0.0, 1.0], [-F1, -F2]]) * dt)
    return (float(Phi[0, 0]), float(Phi[0, 1]), float(Phi[1, 0]), float(Phi[1, 1]))
