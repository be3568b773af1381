"""Linux settings both processes use: the timer slack of the calling thread, a child
that dies with its parent, and real-time (SCHED_FIFO) scheduling for the fixed-rate
loops."""

from __future__ import annotations

import ctypes
import os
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


def set_fifo_priority(priority: int) -> str:
    """The calling process under SCHED_FIFO at ``priority`` (1..99), as PX4 runs its
    tasks on Linux and as a companion computer runs its control loop: a woken loop
    then preempts every normal (SCHED_OTHER) process at once, so other load no longer
    lengthens its wake-up tail (docs/offboard.md, Timing). Children do not inherit it
    (SCHED_RESET_ON_FORK). ``priority`` 0: leave the scheduling as it is.

    Returns what the process now runs under, for the events log: "SCHED_FIFO 20",
    or "SCHED_OTHER" with the reason when it was not asked for or the kernel refused
    (no CAP_SYS_NICE / RLIMIT_RTPRIO: an ordinary user; not Linux)."""
    if priority <= 0:
        return "SCHED_OTHER (real-time priority off)"
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_OTHER (no SCHED_FIFO on this system)"
    policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except OSError as e:
        return f"SCHED_OTHER (SCHED_FIFO {priority} refused: {e.strerror})"
    return f"SCHED_FIFO {priority}"


def set_normal_scheduling() -> None:
    """Back to SCHED_OTHER after :func:`set_fifo_priority` (a no-op where unsupported)."""
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
