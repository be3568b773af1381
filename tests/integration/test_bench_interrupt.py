"""Ctrl-C or SIGTERM in the middle of the benchmark's offboard section: the
command exits 130 and no process it started (its run, offboard, the bundled
sim_bridge) is left running (tools/bench_procs.py). About 20 s each."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers import REPO
from tests.unit.test_bench_procs import alive, descendants, gone_soon


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@pytest.mark.slow
@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_stopping_the_bench_in_the_offboard_section_leaves_no_vehicle(tmp_path, how):
    """ctrl-c: SIGINT to the bench's process group, as a terminal sends it;
    sigterm: to the bench's process only (``kill PID``, ``timeout``)."""
    cmd = [sys.executable, "-m", "tools.bench", "--runs", "1", "--only", "offboard"]
    # a session of its own: SIGINT to its group is what a terminal's Ctrl-C sends
    bench = subprocess.Popen(
        [*cmd, "--out", str(tmp_path)], cwd=REPO, start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    seen: set[int] = set()
    vehicle = None
    end = time.monotonic() + 120
    try:
        while vehicle is None and time.monotonic() < end and bench.poll() is None:
            for pid in descendants(bench.pid):
                seen.add(pid)
                if "sim_bridge" in _cmdline(pid):
                    vehicle = pid
            time.sleep(0.1)
        assert vehicle is not None, "the offboard section never started its vehicle"
        time.sleep(1.0)  # flying
        seen.update(descendants(bench.pid))
        if how == "ctrl-c":
            os.killpg(bench.pid, signal.SIGINT)
        else:
            bench.send_signal(signal.SIGTERM)
        assert bench.wait(timeout=60) == 130
    finally:
        if bench.poll() is None:
            bench.kill()
    assert all(gone_soon(pid) for pid in seen), [(p, _cmdline(p)) for p in seen if alive(p)]
