"""Linux prctl settings both processes use: the timer slack of the calling thread,
and a child that dies with its parent."""

from __future__ import annotations

import ctypes
import signal

PR_SET_PDEATHSIG = 1  # linux/prctl.h
PR_SET_TIMERSLACK = 29


def set_timer_slack(ns: int) -> bool:
    """prctl(PR_SET_TIMERSLACK, ns): sleeps wake within ``ns`` of their deadline
    instead of the default 50 us (PERFORMANCE_NOTES). False where it is not
    available (not Linux, no libc)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def die_with_parent() -> None:
    """prctl(PR_SET_PDEATHSIG, SIGTERM), for ``subprocess.Popen(preexec_fn=...)``: the
    child gets SIGTERM when the process that started it dies, even by SIGKILL, so a
    vehicle never outlives its offboard. A no-op where prctl is not available (not
    Linux); the parent's own clean-up then still stops the child on a normal exit."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass
