"""How offboard starts the bundled vehicle: its command line and the CPU pair."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import pytest

from offboard.config import load_offboard_config
from offboard.vehicle_process import (
    LOCKSTEP_SPIN_S,
    CpuPair,
    can_separate_cpus,
    lockstep_spin_pays,
    vehicle_command,
)
from quadcore.config import resolve_path
from tests.helpers import REPO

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


def test_lockstep_polls_only_with_a_cpu_to_spare_besides_the_pair():
    assert not lockstep_spin_pays(2, 0.0)  # 2 CPUs: the pair takes both, nothing spare
    assert lockstep_spin_pays(4, 0.5) and lockstep_spin_pays(3, 0.0)
    assert not lockstep_spin_pays(4, 1.5)  # another busy process or two: sleep instead
    assert not lockstep_spin_pays(8, 6.0)


def test_every_path_given_to_the_vehicle_is_absolute(tmp_path, monkeypatch):
    """A relative run folder and a user's relative scenario reach the child as
    absolute paths, so they name the same files whatever its working directory."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_scenario.yaml").write_text(SCENARIO.read_text())
    base = load_offboard_config()
    cfg = dataclasses.replace(
        base,
        scenario_config="my_scenario.yaml",
        bundled=dataclasses.replace(base.bundled, start_mode="offboard"),  # a derived config
    )
    (tmp_path / "runs/r1").mkdir(parents=True)
    cmd = vehicle_command(cfg, resolve_path(cfg.scenario_config), 250.0, Path("runs/r1"))
    paths = {flag: Path(cmd[cmd.index(flag) + 1]) for flag in ("--config", "--scenario",
                                                               "--vehicle", "--log")}  # fmt: skip
    assert all(p.is_absolute() for p in paths.values()), paths
    assert paths["--scenario"] == tmp_path / "my_scenario.yaml"
    assert paths["--log"] == tmp_path / "runs/r1/vehicle"
    assert paths["--config"] == tmp_path / "runs/r1/sim_bridge_config.yaml"


needs_two_cpus = pytest.mark.skipif(not can_separate_cpus(), reason="needs Linux and >= 2 CPUs")

# holds the first pair in LOCK_DIR until its stdin closes
HOLDER = (
    "import sys; from pathlib import Path; from offboard.vehicle_process import CpuPair; "
    "p = CpuPair.claim(Path(sys.argv[1])); print(p.ours, p.theirs, flush=True); sys.stdin.read()"
)


@needs_two_cpus
def test_cpu_pair_pins_both_processes_and_is_never_shared(tmp_path):
    # its own lock directory: other offboard runs on this machine do not take its pairs
    before = os.sched_getaffinity(0)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    pair = CpuPair.claim(tmp_path)
    try:
        assert pair is not None and pair.ours != pair.theirs
        assert {pair.ours, pair.theirs} <= before
        # a second claim (another offboard run) gets a disjoint pair or none at all
        other = CpuPair.claim(tmp_path)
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
    again = CpuPair.claim(tmp_path)  # and the pair is free again
    assert again is not None
    again.release()


@needs_two_cpus
def test_a_pair_held_by_another_process_is_not_claimed(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(tmp_path)], cwd=REPO, text=True,
        stdin=subprocess.PIPE, stdout=subprocess.PIPE,
    )  # fmt: skip
    try:
        held = {int(c) for c in holder.stdout.readline().split()}
        assert len(held) == 2
        mine = CpuPair.claim(tmp_path)
        if mine is not None:  # more than two CPUs: another pair
            assert {mine.ours, mine.theirs}.isdisjoint(held)
            mine.release()
        else:
            assert len(os.sched_getaffinity(0)) < 4  # no second pair to take
    finally:
        holder.stdin.close()
        holder.wait(10)
    mine = CpuPair.claim(tmp_path)  # the holder exited: its pair is free
    assert mine is not None and {mine.ours, mine.theirs} == held
    mine.release()


def test_a_launch_starts_the_vehicle_and_an_abandoned_one_leaves_nothing(tmp_path):
    """offboard/launch.py: the port bound and the bundled vehicle running (its start-up
    overlaps offboard's); abandoned (offboard failed to build): the vehicle stopped,
    its CPUs freed, no run folder, the port free again."""
    import socket

    from offboard.config import replace_nested
    from offboard.launch import Launch
    from tests.helpers import free_udp_port

    port = free_udp_port()
    cfg = replace_nested(load_offboard_config(), "link.port", port)
    cfg = replace_nested(replace_nested(cfg, "lockstep", True), "log.directory", str(tmp_path))
    launch = Launch.begin(cfg)
    assert launch.vehicle is not None and launch.vehicle.proc.exited() is None
    assert launch.run_dir.parent == tmp_path and (launch.run_dir / "vehicle.log").exists()
    assert launch.resolved.period_s == 0.004 and launch.resolved.controller_cls.name == "ibs_cf"
    launch.abandon()
    assert launch.vehicle.proc.exited() is not None and launch.vehicle.cpu_pair is None
    assert not launch.run_dir.exists()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))  # released
