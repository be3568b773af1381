"""The bundled vehicle never outlives its offboard: killed outright (SIGKILL, no
clean-up runs), offboard takes its vehicle with it (PR_SET_PDEATHSIG, set by
offboard/vehicle_process.py through quadcore.io.realtime.die_with_parent)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.helpers import REPO
from tests.integration.offboard_run import offboard_cmd, wait_for_phase

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc"),
]


def children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


def running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def test_sigkill_of_offboard_ends_its_vehicle(tmp_path):
    log_dir = tmp_path / "runs"
    cmd = offboard_cmd("--lockstep", "--no-figures", log_dir=log_dir)
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for_phase(log_dir, "fly", timeout=60)
        vehicles = [c for c in children(proc.pid) if running(c)]
        assert len(vehicles) == 1  # the bundled vehicle, flying
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        end = time.monotonic() + 10.0
        while running(vehicles[0]) and time.monotonic() < end:
            time.sleep(0.05)
        assert not running(vehicles[0]), "the vehicle outlived its offboard"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
