"""Fly many in-process runs on a few processes (the study's engine).

:func:`fly_many` groups the setups as tools/batched_loop.py ``batch_plan``
does (runs that can share a batch fly together, the rest one by one on the
scalar path: the same floats either way), spreads the groups over a process
pool, largest first, and returns ``reduce(log, setup)`` for each setup in
order, so that only the figures a caller needs (not whole logs) cross the
process boundary.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor

from tools.batched_loop import batch_plan, run_batched
from tools.closed_loop import RunLog, RunSetup, loop_timing


def cpu_seconds() -> float:
    """CPU seconds of this process and of its finished (reaped) worker processes: what
    a study cost, whatever the machine's load made of its wall time."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _identity(log: RunLog, _setup: RunSetup) -> RunLog:
    return log


def _fly(task: tuple[str, list[RunSetup], Callable]) -> list:
    path, setups, reduce = task
    if path == "batched":
        blog = run_batched(setups)
        return [reduce(blog.run_log(b), s) for b, s in enumerate(setups)]
    return [reduce(s.run(), s) for s in setups]


def _cost(path: str, setups: list[RunSetup]) -> float:
    """A rough CPU cost, to start the longest tasks first."""
    s = setups[0]
    n_sub, _dtp, _dtc, n_ticks = loop_timing(s.scenario, s.control_rate_hz)
    per_run = n_ticks * (1.0 + 0.5 * n_sub)
    return per_run * (6.0 + 0.15 * len(setups)) if path == "batched" else per_run * len(setups)


def fly_many(
    setups: Sequence[RunSetup],
    workers: int = 2,
    reduce: Callable[[RunLog, RunSetup], object] = _identity,
    batch: bool = True,
) -> list:
    """``reduce(log, setup)`` of every setup, in order (``reduce`` must be picklable:
    a module-level function)."""
    tasks, where = [], []
    for path, idx in batch_plan(setups, batch):
        if path == "batched":
            tasks.append((path, [setups[i] for i in idx], reduce))
            where.append(idx)
        else:
            for i in idx:
                tasks.append((path, [setups[i]], reduce))
                where.append([i])
    order = sorted(range(len(tasks)), key=lambda j: -_cost(tasks[j][0], tasks[j][1]))
    results: list = [None] * len(setups)
    if workers <= 1 or len(tasks) <= 1:
        done = [_fly(tasks[j]) for j in order]
    else:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            done = list(ex.map(_fly, [tasks[j] for j in order]))
    for j, res in zip(order, done, strict=True):
        for i, r in zip(where[j], res, strict=True):
            results[i] = r
    return results
