"""offboard measurements for tools/bench.py (section ``offboard``): real time at
250 and 500 Hz, and the lockstep paper scenario, each a whole ``offboard`` run.
Run through ``python -m tools.bench --only offboard`` on an idle machine.

Each case runs ``python -m offboard`` against the bundled vehicle started
airborne in OFFBOARD at the helix start (no takeoff), so the figures are those
of the 20 s flight phase (``timing_flight`` of the run's summary.json).
Targets (issue 4): real time 250 Hz - achieved rate within 0.2 %, lateness
p99 <= 1 ms, controller + I/O per tick <= 200 us, end-to-end latency p50 <=
0.5 ms; lockstep - the 20 s scenario at 250 Hz in <= 2.5 s of wall time.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BASE = ["--start", "hover", "--start-mode", "offboard", "--end", "hold", "--no-figures"]
CASES = {
    "realtime_250hz": [],
    "realtime_500hz": ["--rate-hz", "500"],
    "lockstep_250hz": ["--lockstep"],
}


def free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_case(extra: list[str], controller: str, output: str) -> dict:
    with tempfile.TemporaryDirectory() as d:
        cmd = [
            sys.executable, "-m", "offboard", "--udp", str(free_port()), "--log-dir", d,
            "--controller", controller, "--output", output, *BASE, *extra,
        ]  # fmt: skip
        p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
        runs = list(Path(d).glob("*/summary.json"))
        if p.returncode != 0 or not runs:
            raise RuntimeError(f"offboard failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
        return json.loads(runs[0].read_text())
