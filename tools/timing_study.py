"""Timing study: the paper scenario over MAVLink in lockstep across injected
latency x controller rate, IBS and IBS-CF (``--controllers``: any, e.g. se3,px4_cascade),
with and without latency
compensation. Writes docs/timing_study.md (table + findings) and a JSON of
all runs.

    python -m tools.timing_study [--jobs 2] [--out docs/timing_study.md]
    python -m tools.timing_study --render     # re-write the Markdown from the JSON

Every run is the real thing: ``python -m offboard --lockstep`` against the
bundled sim_bridge started airborne in OFFBOARD at the helix start, motors
output level, the vehicle's simulated uplink latency = the injected latency
(the setpoint answering the state at t_k acts from t_k + latency, on the
vehicle's 1 kHz physics grid). Lockstep makes each run deterministic and
independent of the machine's load. The compensator (offboard/timing/latency.py)
predicts the state forward by the latency, replaying the commands in flight
with the controller's nominal model; in lockstep it is told the injected
latency (compensation.latency_s), which it could not measure.

``--persona ardupilot`` flies the same grid against the ArduCopter persona
(sim_bridge/personas/ardupilot.py), started airborne in GUIDED, at the rates
level by default (ArduCopter's GUIDED takes attitude or body-rate targets,
no motor outputs); the state is LOCAL_POSITION_NED + ATTITUDE_QUATERNION, and
ArduCopter's 3 ms stream cap keeps 500 Hz at 333 Hz of state. Its tables go
to docs/timing_study_ardupilot.md/.json unless --out/--json say otherwise.

Stability: "stable" = the 20 s flight completed with max error < 1 m;
"poor" = completed, max error >= 1 m; "div@t" = aborted when the tracking
error exceeded 5 m at t seconds (offboard's divergence guard, exit 7).
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
LATENCIES_MS = (0, 5, 10, 20, 50)
RATES_HZ = (50, 100, 250, 500)
CONTROLLERS = ("ibs", "ibs_cf")
COMPENSATION = (False, True)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_one(
    controller: str,
    rate_hz: int,
    latency_ms: int,
    comp: bool,
    persona: str = "px4",
    output: str = "motors",
) -> dict:
    with tempfile.TemporaryDirectory() as d:
        cmd = [
            sys.executable, "-m", "offboard", "--lockstep", "--udp", str(free_port()),
            "--persona", persona,
            "--log-dir", d, "--controller", controller, "--output", output,
            "--rate-hz", str(rate_hz), "--latency-ms", str(latency_ms),
            "--start", "hover", "--start-mode", "offboard", "--end", "hold", "--no-figures",
            "--compensate" if comp else "--no-compensate",
        ]  # fmt: skip
        if comp:
            cmd += ["--compensation-latency-ms", str(latency_ms)]
        t0 = time.monotonic()
        p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
        wall = time.monotonic() - t0
        runs = list(Path(d).glob("*/summary.json"))
        if not runs:
            print(f"run failed ({p.returncode}): {p.stderr[-2000:]}", file=sys.stderr)
            s = {"exit_code": p.returncode, "exit_name": "NO_SUMMARY", "flight_time_s": 0.0}
        else:
            s = json.loads(runs[0].read_text())
    completed = s["exit_code"] == 0
    status = (
        ("stable" if s["tracking_max_error_m"] < 1.0 else "poor")
        if completed
        else f"div@{s['flight_time_s']:.1f}"
        if s.get("exit_name") == "DIVERGED"
        else s["exit_name"]
    )
    return {
        "controller": controller,
        "rate_hz": rate_hz,
        "latency_ms": latency_ms,
        "compensation": comp,
        "status": status,
        "exit": s["exit_name"],
        "rmse_m": s.get("tracking_rmse_m"),
        "max_error_m": s.get("tracking_max_error_m"),
        "U1_rms_N": s.get("effort_U1_rms"),
        "U2_max_N_m": s.get("effort_U2_max_abs"),
        "U3_max_N_m": s.get("effort_U3_max_abs"),
        "moments_integral": s.get("effort_moments_integral_N2_m2_s"),
        "flight_time_s": s["flight_time_s"],
        "wall_s": wall,
    }


def cell(r: dict) -> str:
    if r["status"] == "stable":
        return f"{100 * r['rmse_m']:.1f}"
    if r["status"] == "poor":
        return f"{100 * r['rmse_m']:.0f} (poor)"
    return r["status"]


def effort_cell(r: dict) -> str:
    if r["status"] not in ("stable", "poor"):
        return "-"

    def moment(v: float) -> str:  # a run that completed with blown-up moments
        return f"{v:.2f}" if v < 1e4 else ">1e4"

    return f"{moment(r['U2_max_N_m'])}/{moment(r['U3_max_N_m'])}"


def table(results: list[dict], fmt) -> list[str]:
    lines = [
        "| controller | comp. | rate Hz | " + " | ".join(f"{L} ms" for L in LATENCIES_MS) + " |",
        "| --- | --- | --- | " + " | ".join("---" for _ in LATENCIES_MS) + " |",
    ]
    idx = {(r["controller"], r["compensation"], r["rate_hz"], r["latency_ms"]): r for r in results}
    for c in dict.fromkeys(r["controller"] for r in results):  # in the order flown
        for comp in COMPENSATION:
            for rate in RATES_HZ:
                cells = [
                    fmt(idx[(c, comp, rate, L)]) if (c, comp, rate, L) in idx else "n/a"
                    for L in LATENCIES_MS
                ]
                lines.append(
                    f"| {c} | {'on' if comp else 'off'} | {rate} | " + " | ".join(cells) + " |"
                )
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=2, help="runs in parallel (each uses ~1 core)")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "timing_study.md")
    ap.add_argument("--json", type=Path, default=REPO / "docs" / "timing_study.json")
    ap.add_argument("--quick", action="store_true", help="250 Hz only")
    ap.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help="comma-separated controller names (any offboard --controller value: the "
        "built-ins se3, px4_cascade, a plug-in; docs/controllers.md)",
    )
    ap.add_argument("--render", action="store_true", help="no runs: re-write --out from --json")
    ap.add_argument(
        "--persona",
        choices=("px4", "ardupilot"),
        default="px4",
        help="the bundled vehicle's autopilot persona (ardupilot: started airborne in GUIDED)",
    )
    ap.add_argument(
        "--output",
        choices=("motors", "thrust_torque", "rates", "attitude"),
        help="setpoint level (default: motors for px4, rates for ardupilot, whose GUIDED "
        "takes attitude or body-rate targets only)",
    )
    args = ap.parse_args()
    output = args.output or ("rates" if args.persona == "ardupilot" else "motors")
    if args.persona != "px4":  # the PX4 study's files stay the PX4 study's
        if args.out == REPO / "docs" / "timing_study.md":
            args.out = REPO / "docs" / f"timing_study_{args.persona}.md"
        if args.json == REPO / "docs" / "timing_study.json":
            args.json = REPO / "docs" / f"timing_study_{args.persona}.json"
    if args.render:
        data = json.loads(args.json.read_text())
        write_markdown(args.out, data["runs"], data["elapsed_s"], data["jobs"])
        print(f"wrote {args.out} from {args.json}")
        return 0
    rates = (250,) if args.quick else RATES_HZ
    jobs = [
        (c, rate, L, comp)
        for c in args.controllers.split(",")
        for comp in COMPENSATION
        for rate in rates
        for L in LATENCIES_MS
    ]
    t0 = time.monotonic()
    with ThreadPoolExecutor(args.jobs) as ex:
        results = []
        for r in ex.map(lambda j: run_one(*j, persona=args.persona, output=output), jobs):
            results.append(r)
            print(
                f"{r['controller']:6s} comp={'on ' if r['compensation'] else 'off'} "
                f"{r['rate_hz']:3d} Hz {r['latency_ms']:2d} ms: {r['status']:8s} "
                f"rmse {r['rmse_m'] or math.nan:.4f} m  ({r['wall_s']:.1f} s)",
                flush=True,
            )
    elapsed = time.monotonic() - t0
    args.json.write_text(
        json.dumps({"elapsed_s": elapsed, "jobs": args.jobs, "runs": results}, indent=1)
    )
    write_markdown(args.out, results, elapsed, args.jobs)
    print(f"wrote {args.out} and {args.json} in {elapsed:.0f} s")
    return 0


def write_markdown(out: Path, results: list[dict], elapsed: float, jobs: int) -> None:
    """The tables of ``results``; a "What it shows" section already in ``out`` is kept."""
    md = [
        "<!-- generated by tools/timing_study.py; the findings section is kept on re-runs -->",
        "# Timing study: latency x controller rate over MAVLink (lockstep)",
        "",
        __doc__.split("\n\n", 1)[1].split("\n\n    PYTHONPATH")[0].strip(),
        "",
        "Every cell is one complete MAVLink lockstep run (offboard process <-> sim_bridge "
        f"process over UDP). {len(results)} runs took {elapsed:.0f} s with {jobs} in "
        "parallel. Full data: docs/timing_study.json.",
        "",
        "## Position tracking RMSE [cm] over the 20 s paper helix",
        "",
        *table(results, cell),
        "",
        "## Peak roll/pitch moments max|U2| / max|U3| [N m] (control effort)",
        "",
        *table(results, effort_cell),
        "",
    ]
    text = "\n".join(md)
    if out.exists():
        old = out.read_text()
        marker = "## What it shows"
        if marker in old:
            text += "\n" + old[old.index(marker) :]
    out.write_text(text)


if __name__ == "__main__":
    sys.exit(main())
