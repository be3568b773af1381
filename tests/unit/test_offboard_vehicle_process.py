"""How offboard starts the bundled vehicle: its command line and the CPU split."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import pytest

from offboard.config import load_offboard_config
from offboard.vehicle_process import (
    LOCKSTEP_SPIN_S,
    can_separate_cpus,
    separate_cpus,
    vehicle_command,
)
from quadcore.config import resolve_path


def _cfg(**changes):
    cfg = load_offboard_config()
    return dataclasses.replace(cfg, **changes)


def test_lockstep_command_polls_only_when_cpus_can_be_separated(tmp_path):
    scenario = resolve_path("configs/scenario/paper_helix.yaml")
    cmd = vehicle_command(_cfg(lockstep=True), scenario, 250.0, tmp_path)
    assert cmd[cmd.index("--lockstep-rate-hz") + 1] == "250.0"
    spin = "--lockstep-spin-s" in cmd
    assert spin == can_separate_cpus()
    if spin:
        assert float(cmd[cmd.index("--lockstep-spin-s") + 1]) == LOCKSTEP_SPIN_S
    cfg = _cfg(lockstep=True)
    cfg = dataclasses.replace(cfg, bundled=dataclasses.replace(cfg.bundled, separate_cpus=False))
    assert "--lockstep-spin-s" not in vehicle_command(cfg, scenario, 250.0, tmp_path)
    assert "--lockstep" not in vehicle_command(_cfg(lockstep=False), scenario, 250.0, tmp_path)


@pytest.mark.skipif(not can_separate_cpus(), reason="needs Linux and >= 2 usable CPUs")
def test_separate_cpus_pins_both_processes_to_different_cpus():
    before = os.sched_getaffinity(0)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        ours, theirs = separate_cpus(child.pid)
        assert ours != theirs and {ours, theirs} <= before
        assert os.sched_getaffinity(0) == {ours}
        assert os.sched_getaffinity(child.pid) == {theirs}
    finally:
        child.kill()
        child.wait()
        os.sched_setaffinity(0, before)  # the rest of the test session keeps its CPUs
