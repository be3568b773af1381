"""Helpers for offboard process tests: run ``python -m offboard`` on free
ports, find its run folder, read its summary and ticks."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import yaml

from offboard.runlog import read_ticks
from tests.helpers import REPO, free_udp_port


def short_scenario(tmp_path: Path, duration_s: float, name: str = "paper_helix.yaml") -> Path:
    data = yaml.safe_load((REPO / "configs/scenario" / name).read_text())
    data["duration_s"] = duration_s
    p = tmp_path / f"scenario_{duration_s:g}s.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def sim_config_with(tmp_path: Path, **fc: object) -> Path:
    data = yaml.safe_load((REPO / "configs/sim_bridge/default.yaml").read_text())
    data["fc"].update(fc)
    p = tmp_path / "sim_bridge.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def offboard_cmd(*args: str, port: int | None = None, log_dir: Path) -> list[str]:
    port = port or free_udp_port()
    return [sys.executable, "-m", "offboard", "--udp", str(port), "--log-dir", str(log_dir), *args]


class Result:
    def __init__(self, proc: subprocess.CompletedProcess, log_dir: Path) -> None:
        self.rc = proc.returncode
        self.stdout, self.stderr = proc.stdout, proc.stderr
        dirs = sorted(p for p in log_dir.iterdir() if p.is_dir()) if log_dir.exists() else []
        self.run_dir = dirs[-1] if dirs else None

    @property
    def summary(self) -> dict:
        return json.loads((self.run_dir / "summary.json").read_text())

    @property
    def ticks(self) -> dict:
        return read_ticks(self.run_dir / "ticks.csv")

    @property
    def events(self) -> str:
        return (self.run_dir / "events.log").read_text()

    def __repr__(self) -> str:
        return f"rc={self.rc}\nstdout:\n{self.stdout[-3000:]}\nstderr:\n{self.stderr[-3000:]}"


def run_offboard(*args: str, log_dir: Path, timeout: float = 120.0, port: int | None = None):
    cmd = offboard_cmd(*args, port=port, log_dir=log_dir)
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout)
    return Result(proc, log_dir)


def vertical_error_m(ticks: dict) -> tuple[float, float]:
    """RMSE and max of the vertical tracking error z - z_ref [m] over the flight ticks.
    The 3D error of the paper helix is dominated by its start (the reference begins
    moving while the vehicle is at rest), the same for any thrust scale; the vertical
    error is where a thrust-scale error shows (tests/integration/test_offboard_lockstep.py)."""
    ez = [z - r for p, z, r in zip(ticks["phase"], ticks["z_m"], ticks["ref_z_m"], strict=True)
          if p == "fly"]  # fmt: skip
    return math.sqrt(sum(e * e for e in ez) / len(ez)), max(abs(e) for e in ez)


def wait_for_phase(log_dir: Path, phase: str, timeout: float) -> Path:
    """Wait until a run folder below log_dir logs a tick in ``phase``."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        for d in log_dir.glob("*/events.log"):
            if f"-> {phase}" in d.read_text():
                return d.parent
        time.sleep(0.05)
    raise TimeoutError(f"no run reached phase {phase} within {timeout} s")
