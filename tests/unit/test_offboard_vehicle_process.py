"""How offboard starts the bundled vehicle: its command line and the CPU pair."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import pytest

from offboard.config import load_offboard_config
from offboard.vehicle_process import LOCKSTEP_SPIN_S, CpuPair, can_separate_cpus, vehicle_command
from quadcore.config import resolve_path

SCENARIO = resolve_path("configs/scenario/paper_helix.yaml")


def test_lockstep_command_polls_only_with_cpus_of_its_own(tmp_path):
    cfg = dataclasses.replace(load_offboard_config(), lockstep=True)
    cmd = vehicle_command(cfg, SCENARIO, 250.0, tmp_path, spin=True)
    assert cmd[cmd.index("--lockstep-rate-hz") + 1] == "250.0"
    assert float(cmd[cmd.index("--lockstep-spin-s") + 1]) == LOCKSTEP_SPIN_S
    assert "--lockstep-spin-s" not in vehicle_command(cfg, SCENARIO, 250.0, tmp_path)
    real_time = dataclasses.replace(cfg, lockstep=False)
    cmd = vehicle_command(real_time, SCENARIO, 250.0, tmp_path, spin=True)
    assert "--lockstep" not in cmd and "--lockstep-spin-s" not in cmd


@pytest.mark.skipif(not can_separate_cpus(), reason="needs Linux and >= 2 usable CPUs")
def test_cpu_pair_pins_both_processes_and_is_never_shared():
    before = os.sched_getaffinity(0)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    pair = CpuPair.claim()
    try:
        assert pair is not None and pair.ours != pair.theirs
        assert {pair.ours, pair.theirs} <= before
        # a second claim (another offboard run) gets a disjoint pair or none at all
        other = CpuPair.claim()
        if other is not None:
            assert {other.ours, other.theirs}.isdisjoint({pair.ours, pair.theirs})
            other.release()
        assert pair.pin(child.pid)
        assert os.sched_getaffinity(0) == {pair.ours}
        assert os.sched_getaffinity(child.pid) == {pair.theirs}
    finally:
        child.kill()
        child.wait()
        if pair is not None:
            pair.release()
    assert os.sched_getaffinity(0) == before  # released: all CPUs again
    again = CpuPair.claim()  # and the pair is free again
    assert again is not None
    again.release()
