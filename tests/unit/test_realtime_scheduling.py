"""SCHED_FIFO for the real-time loops (quadcore/io/realtime.py): asked for, it is what
the process runs under (or the refusal says why), its children do not inherit it,
and it is undone."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from quadcore.io.realtime import set_fifo_priority, set_normal_scheduling

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux only")

CHILD_POLICY = "import os; print(os.sched_getscheduler(0))"


def test_priority_zero_leaves_the_scheduler_alone():
    before = os.sched_getscheduler(0)
    assert set_fifo_priority(0) == "SCHED_OTHER (real-time priority off)"
    assert os.sched_getscheduler(0) == before


def test_fifo_applied_or_refused_with_the_reason_and_never_inherited():
    got = set_fifo_priority(7)
    try:
        policy = os.sched_getscheduler(0)
        child = subprocess.run([sys.executable, "-c", CHILD_POLICY], capture_output=True,
                               text=True, check=True)  # fmt: skip
        if got == "SCHED_FIFO 7":
            assert policy & ~getattr(os, "SCHED_RESET_ON_FORK", 0) == os.SCHED_FIFO
            assert os.sched_getparam(0).sched_priority == 7
        else:  # an ordinary user: the kernel's reason, and nothing changed
            assert got.startswith("SCHED_OTHER (SCHED_FIFO 7 refused: "), got
            assert policy == os.SCHED_OTHER
        # a child (the vehicle, a figure script) starts under the normal scheduler
        assert int(child.stdout) == os.SCHED_OTHER
    finally:
        set_normal_scheduling()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
