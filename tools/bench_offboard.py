"""offboard measurements for tools/bench.py (section ``offboard``): whole
``offboard`` runs against the bundled vehicle, each a fresh pair of processes.

- real time at 250 and 500 Hz: the vehicle started airborne in Hold at the
  helix start; offboard prestreams, switches to OFFBOARD and settles there (no
  climb) as a deployment does, so the phase lock has converged before the
  flight, and the figures are those of the flight phase
  (``timing_flight`` of the run's summary.json): rate, tick lateness, state
  age, controller + I/O, end-to-end latency (offboard's estimate and, where the
  vehicle reports it, the vehicle's own measurement), and both processes' CPU
  share while flying (offboard reads the vehicle's /proc/PID/stat as the FLY
  phase begins and ends: ``flight_cpu_vehicle_s``), with the vehicle's physics
  lateness over its whole run (airborne from its first step);
- lockstep: the whole command ``offboard --lockstep --no-figures`` as a user
  runs it (start on the ground, takeoff, the 20 s paper flight, landing),
  timed from the start of the process to its exit, with its flight phase's
  real-time factor.
"""

from __future__ import annotations

import json
import socket
import sys
import tempfile
import time
from pathlib import Path

from tools.bench_procs import run_bounded

REPO = Path(__file__).resolve().parent.parent
# airborne at the helix start in Hold: prestream, switch, settle, then the flight (a
# start in OFFBOARD would fly before the phase lock has its arrivals: ~40 ticks of a
# 5 s flight's 1250 unlocked, more than its p99)
FLIGHT_ONLY = ["--start", "hover", "--end", "hold", "--no-figures"]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_offboard(args: list[str]) -> dict:
    """``python -m offboard`` with ``args`` (plus a free port and a temporary log
    folder): its summary.json, the bundled vehicle's statistics (its
    vehicle/stats.json) and the command's wall time from process start to exit. offboard and its
    vehicle end with the measurement, whatever ends it (tools/bench_procs.py)."""
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "offboard", "--udp", str(free_port()), "--log-dir", d, *args]
        t0 = time.monotonic()
        p = run_bounded(cmd, cwd=REPO, timeout_s=300)  # the vehicle ends with it
        wall = time.monotonic() - t0
        if p.left_behind:  # a vehicle that outlived its offboard loaded what came next
            raise RuntimeError(f"offboard left {p.left_behind} running")
        runs = list(Path(d).glob("*/summary.json"))
        if p.returncode != 0 or not runs:
            print(p.stdout, p.stderr, sep="\n", file=sys.stderr)
            last = [ln for ln in (p.stdout + p.stderr).splitlines() if ln.strip()][-1:]
            raise RuntimeError(f"offboard exit {p.returncode}: {' '.join(last)}")
        vstats = runs[0].parent / "vehicle" / "stats.json"  # written as the vehicle stops
        return {
            "summary": json.loads(runs[0].read_text()),
            "vehicle_stats": json.loads(vstats.read_text()) if vstats.exists() else {},
            "command_wall_s": wall,
        }


def _pct(num: float | None, den: float | None) -> float | None:
    return 100.0 * num / den if num is not None and den else None


def figures(run: dict) -> dict:
    """The bench's figures of one offboard run (real time or lockstep)."""
    s, v = run["summary"], run["vehicle_stats"]
    t = s["timing_flight"]
    e = s.get("e2e_latency") or {}  # offboard's estimate beside the vehicle's measurement
    ev = e.get("vehicle") or {}  # the vehicle's measurement on both clocks
    return {
        "achieved_rate_hz": t["achieved_rate_hz"],
        "rate_error_pct": 100 * (t["achieved_rate_hz"] / t["target_rate_hz"] - 1),
        "deadline_rate_hz": t.get("deadline_rate_hz"),  # skipped (overrun) deadlines too
        "tick_lateness_ms": {
            "p50": t["lateness_p50_ms"],
            "p99": t["lateness_p99_ms"],
            "max": t["lateness_max_ms"],
        },
        "overruns": t["overruns"],
        "controller_plus_io_us": {"p50": t["compute_p50_us"], "p99": t["compute_p99_us"]},
        "state_age_p50_ms": t["state_age_p50_ms"],
        "e2e_estimate_ms": {"p50": t["e2e_latency_p50_ms"], "p99": t["e2e_latency_p99_ms"]},
        "e2e_vehicle_measured_ms": {
            "p50": e.get("measured_p50_ms"),
            "p99": e.get("measured_p99_ms"),
            "clock": e.get("measured_clock"),
        },
        "e2e_vehicle_measured_by_clock_ms": {
            c: {"p50": ev.get(f"{c}_p50_ms"), "p99": ev.get(f"{c}_p99_ms")}
            for c in ("wall", "vehicle")
        },
        "flight_time_s": s["flight_time_s"],
        "flight_wall_s": s["flight_wall_s"],
        "flight_real_time_factor": s["flight_time_s"] / s["flight_wall_s"]
        if s["flight_wall_s"]
        else None,
        "offboard_cpu_share_flying_pct": _pct(s["flight_cpu_offboard_s"], s["flight_wall_s"]),
        "vehicle_cpu_share_flying_pct": _pct(
            s.get("flight_cpu_vehicle_s"), s.get("flight_cpu_vehicle_window_s")
        ),
        "vehicle_physics_lateness_ms": {
            "p50": v.get("lateness_p50_ms"),
            "p99": v.get("lateness_p99_ms"),
            "max": v.get("lateness_max_ms"),
        },
        "vehicle_lockstep_integrate_us_per_period": 1e6
        * v["lockstep_integrate_s"]
        / v["lockstep_steps"]
        if v.get("lockstep_steps")
        else None,
        "tracking_rmse_m": s["tracking_rmse_m"],
        "command_wall_s": run["command_wall_s"],
    }


def realtime_flight(scenario: Path, rate_hz: float, extra: tuple[str, ...] = ()) -> dict:
    """IBS-CF at the motors level in real time, flight phase only (``extra``: more
    offboard options, e.g. ``--no-phase-lock``)."""
    args = ["--controller", "ibs_cf", "--output", "motors", *FLIGHT_ONLY, *extra]
    run = run_offboard([*args, "--rate-hz", f"{rate_hz:g}", "--scenario", str(scenario)])
    return {**figures(run), **wakeup_figures(run["summary"])}


# the scheduler as it was before issue 16: no phase lock, no spin before the deadlines
FREE_RUNNING = ("--no-phase-lock", "--spin-us", "0")
# the phase lock with a 1 ms spin before each deadline (the default is scheduler.spin_s)
LONG_SPIN = ("--spin-us", "1000")
# both loops under the normal scheduler (the default is SCHED_FIFO 20 where allowed)
NORMAL = ("--fifo-priority", "0")


def wakeup_figures(s: dict) -> dict:
    """Real time: offboard's loop CPU share and the part the spin before each deadline
    costs (``realtime_cpu``), and where the phase lock ended (``link.phase_lock``)."""
    rt, lock = s.get("realtime_cpu") or {}, s["link"].get("phase_lock") or {}
    t = s.get("timing_flight") or {}
    return {
        "scheduling": rt.get("scheduling"),
        "held_ticks": t.get("held_ticks"),
        "hold_max_ms": t.get("hold_max_ms"),
        "offboard_loop_cpu_share_pct": _pct(rt.get("cpu_share_of_core"), 1.0),
        "spin_cpu_share_pct": _pct(rt.get("spin_share_of_core"), 1.0),
        "spin_us": rt["spin_s"] * 1e6 if rt else None,
        "phase_locked": lock.get("locked"),
        "phase_lock_reason": lock.get("reason"),
        "phase_lock_margin_ms": lock.get("margin_ms"),
    }


def lockstep_whole_command() -> dict:
    """``offboard --lockstep --no-figures`` (the configured defaults otherwise)."""
    return figures(run_offboard(["--lockstep", "--no-figures"]))
