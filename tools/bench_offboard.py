"""Benchmark of the offboard loop (not a test): real time at 250 and 500 Hz,
and the lockstep paper scenario. Run on an idle machine:

    PYTHONPATH=. python tools/bench_offboard.py [--repeat 3] [--json out.json]

Each case runs ``python -m offboard`` against the bundled vehicle started
airborne in OFFBOARD at the helix start (no takeoff), so the figures are those
of the 20 s flight phase (``timing_flight`` of the run's summary.json).
Targets (issue 4): real time 250 Hz - achieved rate within 0.2 %, lateness
p99 <= 1 ms, controller + I/O per tick <= 200 us, end-to-end latency p50 <=
0.5 ms; lockstep - the 20 s scenario at 250 Hz in <= 2.5 s of wall time.
"""

from __future__ import annotations

import argparse
import json
import statistics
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--controller", default="ibs_cf")
    ap.add_argument("--output", default="motors")
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    results: dict[str, list[dict]] = {}
    for name in args.cases:
        for _ in range(args.repeat):
            s = run_case(CASES[name], args.controller, args.output)
            t = s["timing_flight"]
            row = {
                "achieved_rate_hz": t["achieved_rate_hz"],
                "rate_error_pct": 100 * (t["achieved_rate_hz"] / t["target_rate_hz"] - 1),
                "lateness_p50_ms": t["lateness_p50_ms"],
                "lateness_p99_ms": t["lateness_p99_ms"],
                "lateness_max_ms": t["lateness_max_ms"],
                "overruns": t["overruns"],
                "compute_p50_us": t["compute_p50_us"],
                "compute_p99_us": t["compute_p99_us"],
                "state_age_p50_ms": t["state_age_p50_ms"],
                "e2e_p50_ms": t["e2e_latency_p50_ms"],
                "e2e_p99_ms": t["e2e_latency_p99_ms"],
                "flight_wall_s": s["flight_wall_s"],
                "tracking_rmse_m": s["tracking_rmse_m"],
            }
            results.setdefault(name, []).append(row)
            print(name, json.dumps({k: round(v, 4) for k, v in row.items()}), flush=True)
    print("\nmedians over", args.repeat, "run(s):")
    for name, rows in results.items():
        med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
        if name.startswith("lockstep"):
            print(f"  {name}: 20 s scenario in {med['flight_wall_s']:.2f} s wall (target <= 2.5 s)")
        else:
            print(
                f"  {name}: rate {med['achieved_rate_hz']:.2f} Hz "
                f"({med['rate_error_pct']:+.3f} %), "
                f"lateness p50/p99/max {med['lateness_p50_ms']:.3f}/{med['lateness_p99_ms']:.3f}/"
                f"{med['lateness_max_ms']:.3f} ms, overruns {med['overruns']:.0f}, "
                f"controller+I/O p50/p99 {med['compute_p50_us']:.0f}/"
                f"{med['compute_p99_us']:.0f} us, "
                f"state age p50 {med['state_age_p50_ms']:.3f} ms, "
                f"e2e p50/p99 {med['e2e_p50_ms']:.3f}/{med['e2e_p99_ms']:.3f} ms"
            )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
