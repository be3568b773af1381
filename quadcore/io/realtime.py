"""The timer slack of the calling thread (Linux prctl), shared by both processes."""

from __future__ import annotations

import ctypes

PR_SET_TIMERSLACK = 29  # linux/prctl.h


def set_timer_slack(ns: int) -> bool:
    """prctl(PR_SET_TIMERSLACK, ns): sleeps wake within ``ns`` of their deadline
    instead of the default 50 us (PERFORMANCE_NOTES). False where it is not
    available (not Linux, no libc)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
