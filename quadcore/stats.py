"""Small statistics both processes report with (pure)."""

from __future__ import annotations

import math
from collections.abc import Collection


def percentile(xs: Collection[float], q: float) -> float:
    """The nearest-rank ``q``-th percentile of ``xs`` (q in [0, 100]); nan if empty."""
    if not xs:
        return math.nan
    s = sorted(xs)
    i = min(len(s) - 1, max(0, math.ceil(q / 100.0 * len(s)) - 1))
    return s[i]
