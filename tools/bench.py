"""The project's one benchmark command.

    python -m tools.bench                     # quick mode, 3 runs
    python -m tools.bench --runs 5 --full     # full mode, 5 runs
    python -m tools.bench --only controller,plant --runs 1
    python -m tools.bench --runs 3 --once monte_carlo --doc docs/performance.md

The last command writes docs/performance.md (quick mode, 3 runs, the 1,000-run
Monte Carlo in the first run only: it alone takes minutes).

The whole benchmark is run ``--runs`` times (default 3), each run a fresh
process (nothing cached or warmed between runs); a section named in --once runs
in the first of them only. Every figure is reported as the median of the runs
with the min..max across runs; a figure that is itself a median over repeats
inside a run keeps its within-run p25..p75. A target is met only if every run
that ran its section measured it and the worst run meets it; every target is
listed, one whose section did not run as not run. Comparisons are
ratios of two things measured in the same run, alternating, so they hold on a
noisy shared machine.

Prints the targets and the table, writes runs/bench/bench.json (every run's
figures, the aggregate, the targets, the machine and each run's load average)
and, with --doc, the Markdown page (docs/performance.md), written from that
JSON only (tools/bench_report.py). Not part of the test suite's pass/fail
(tests/unit/test_bench.py smoke-runs it and checks the page's rules). Every
process a measurement starts ends with it, on Ctrl-C and SIGTERM too
(tools/bench_procs.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path

# single-core figures (the sweep's throughput is per core): no BLAS threads, set
# before numpy is first imported
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from tools import bench_sections as micro  # noqa: E402
from tools.bench_doc import FULL_ONLY  # noqa: E402
from tools.bench_fastpath import bench_codec_fastpath  # noqa: E402
from tools.bench_procs import interrupt_on_signals, run_bounded  # noqa: E402
from tools.bench_report import aggregate, finite_or_none, get_path, judge  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


# ------------------------------------------------------ process sections
def bench_vehicle(q: bool) -> dict:
    """The sim_bridge process alone: CPU share and physics lateness in real time
    while it sits disarmed on the ground (1 kHz physics, ODOMETRY at 250 Hz,
    default streams), and the lockstep real-time factor driven by a minimal 250 Hz
    client (tools/lockstep_client.py). Its CPU share while flying is in
    section ``offboard``."""
    from tools.bench_sim_bridge import bench_lockstep, bench_realtime

    steps = 1250 if q else 5000
    return {
        "idle_on_ground": bench_realtime(5.0 if q else 20.0),
        "lockstep_default_streams": bench_lockstep(steps, False),
        "lockstep_odometry_only": bench_lockstep(steps, True),
    }


def bench_offboard(q: bool) -> dict:
    """Whole ``offboard`` runs against the bundled vehicle (tools/bench_offboard.py):
    real time at 250 and 500 Hz (IBS-CF, motors level, flight phase only, after a
    prestream, the switch and a settle at the helix start; quick
    mode flies 5 s of the paper scenario instead of 20 s), at 250 Hz once more
    free-running without the spin (the scheduler before issue 16) and once with a
    1 ms spin instead of the configured one, and the whole command
    ``offboard --lockstep --no-figures`` (takeoff, the 20 s flight, landing)."""
    import yaml

    from quadcore.config import to_dict
    from quadcore.scenario import load_scenario
    from tools.bench_offboard import (
        FREE_RUNNING,
        LONG_SPIN,
        NORMAL,
        lockstep_whole_command,
        realtime_flight,
    )

    sc = load_scenario(micro.SCENARIO_FILE)
    dur = 5.0 if q else sc.duration_s
    out: dict = {"realtime_flight_s": dur}

    def case(name: str, fn: Callable[[], dict]) -> None:
        try:
            out[name] = fn()
        except Exception as exc:  # one failed run (e.g. a vehicle lost under load) is shown
            out[name] = {"error": f"{type(exc).__name__}: {exc}"}
            print(traceback.format_exc(), file=sys.stderr)

    with tempfile.TemporaryDirectory() as d:
        scen = Path(d) / "scenario.yaml"
        scen.write_text(yaml.safe_dump(to_dict(dataclasses.replace(sc, duration_s=dur))))
        case("realtime_250hz", lambda: realtime_flight(scen, 250.0))
        case("realtime_500hz", lambda: realtime_flight(scen, 500.0))
        # beside them: the scheduler without the phase lock and the spin (issue 16)
        case("realtime_250hz_free_running", lambda: realtime_flight(scen, 250.0, FREE_RUNNING))
        # and with a 1 ms spin: what a wake-up tail of this VM's size costs to hide
        case("realtime_250hz_spin_1ms", lambda: realtime_flight(scen, 250.0, LONG_SPIN))
        # and under the normal scheduler (the default is SCHED_FIFO 20 where allowed)
        case("realtime_250hz_normal_scheduler", lambda: realtime_flight(scen, 250.0, NORMAL))
    case("lockstep_whole_command", lockstep_whole_command)
    lk = out["lockstep_whole_command"]
    grid = ("achieved_rate_hz", "rate_error_pct", "deadline_rate_hz", "tick_lateness_ms")
    for k in (*grid, "state_age_p50_ms"):
        lk.pop(k, None)  # lockstep has no wall-clock grid: these say nothing there
    return out


def bench_sweep(q: bool) -> dict:
    """Batched in-process throughput beside the scalar path, and Dask's own overhead
    (tools/bench_sweep.py). --full runs bench_sweep's full set; quick mode a lighter
    one than ``python -m tools.bench_sweep`` (the scalar path and two batch sizes,
    the largest included; 64 runs for Dask; two repeats each), since the whole
    benchmark is repeated --runs times."""
    from tools.bench_sweep import bench_sweep as sweep
    from tools.bench_sweep import dask_overhead, throughput

    if not q:
        res = sweep(quick=False, mc=False)
    else:
        res = {"throughput": throughput(2.0, [128, 512], 2)}
        res["throughput"]["duration_s"] = 2.0
        try:
            res["dask"] = dask_overhead(2.0, 64, 32, repeats=2)
        except ImportError as exc:
            res["dask"] = {"skipped": f"{exc.name} missing: pip install -e '.[sweep]'"}
    batched = [
        v["veh_s_per_wall_s"]
        for k, v in res["throughput"].items()
        if k.startswith("batched") and isinstance(v, dict)
    ]
    res["best_batched_veh_s_per_wall_s"] = max(batched) if batched else None
    overhead = res.get("dask", {}).get("overhead")
    res["dask_overhead_pct"] = 100 * overhead if overhead is not None else None
    return res


def bench_monte_carlo(q: bool) -> dict:
    """The 1,000-run Monte Carlo spec from scratch with the default LocalCluster
    (tools/bench_sweep.py); only in --full or when named in --only."""
    from tools.bench_sweep import monte_carlo

    with tempfile.TemporaryDirectory() as d:
        return monte_carlo(Path(d) / "monte_carlo")


SECTIONS: dict[str, Callable[[bool], dict]] = {
    "controller": micro.bench_controller,
    "plant": micro.bench_plant,
    "closed_loop": micro.bench_closed_loop,
    "growth": micro.bench_growth,
    "codec": micro.bench_codec,
    "codec_fastpath": bench_codec_fastpath,
    "udp": micro.bench_udp,
    "lateness": micro.bench_lateness,
    "rotorpy": micro.bench_rotorpy,
    "vehicle": bench_vehicle,
    "offboard": bench_offboard,
    "sweep": bench_sweep,
    "monte_carlo": bench_monte_carlo,
}


def comparisons(sections: dict) -> dict:
    """Figures derived from several sections of the same run."""

    def g(d: dict, *path: str):
        return get_path(d, path)

    out: dict = {}
    codec, ctl = sections.get("codec", {}), sections.get("controller", {})
    udp, off, cl, veh = (sections.get(k, {}) for k in ("udp", "offboard", "closed_loop", "vehicle"))
    # the floor of state sample -> setpoint in effect at the motors level, from
    # this run's parts (pymavlink's generic encode and decode, as section codec)
    parts = {
        "vehicle_encodes_ODOMETRY_us": g(codec, "ODOMETRY", "encode_us", "median"),
        "loopback_hop_us": None,
        "offboard_decodes_ODOMETRY_us": g(codec, "ODOMETRY", "decode_us", "median"),
        "ibs_cf_step_us": g(ctl, "per_call_us", "ibs_cf_step", "median"),
        "offboard_encodes_HIL_ACTUATOR_CONTROLS_us": g(
            codec, "HIL_ACTUATOR_CONTROLS", "encode_us", "median"
        ),
        "loopback_hop_back_us": None,
        "vehicle_decodes_HIL_ACTUATOR_CONTROLS_us": g(
            codec, "HIL_ACTUATOR_CONTROLS", "decode_us", "median"
        ),
    }
    rtt = g(udp, "raw_udp_rtt_us", "median")
    if rtt is not None:
        parts["loopback_hop_us"] = parts["loopback_hop_back_us"] = rtt / 2
    if all(v is not None for v in parts.values()):
        floor_ms = sum(parts.values()) * 1e-3
        out["e2e_floor"] = {**parts, "total_ms": floor_ms}
        for rate in ("250hz", "500hz"):
            rt = off.get(f"realtime_{rate}", {})
            est = g(rt, "e2e_estimate_ms", "p50")
            meas = g(rt, "e2e_vehicle_measured_ms", "p50")
            out["e2e_floor"][f"estimate_p50_over_floor_{rate}"] = est / floor_ms if est else None
            out["e2e_floor"][f"measured_p50_over_floor_{rate}"] = meas / floor_ms if meas else None
    for rate in ("250hz", "500hz"):
        where = e2e_where(off.get(f"realtime_{rate}", {}))
        if where:
            out[f"e2e_where_{rate}"] = where
    lk = off.get("lockstep_whole_command", {})
    rtf_in = g(cl, "rtf_physics_1000Hz", "median")
    if rtf_in and lk.get("flight_real_time_factor"):
        out["offboard lockstep RTF / in-process RTF"] = lk["flight_real_time_factor"] / rtf_in
    mini = g(veh, "lockstep_default_streams", "real_time_factor")
    if rtf_in and mini:
        out["vehicle lockstep RTF (minimal client) / in-process RTF"] = mini / rtf_in
    return out


def e2e_where(rt: dict) -> dict | None:
    """Where a real-time flight's e2e p50 (measured at the vehicle) goes, from the
    medians of its parts (medians of different distributions: they add up only
    roughly): the vehicle's wake-up lateness at the published step; the state's way
    to offboard (publish, loopback hop, offboard's wake-up and decode: the state age
    less the others); the phase lock's margin; the tick (controller, encode, send);
    the way back (hop, the vehicle's wake-up, decode and apply: the measured e2e less
    the state age and the tick). The state age is TIMESYNC-mapped: an error of the
    offset moves a part between the first and the last row."""
    age = rt.get("state_age_p50_ms")
    meas = get_path(rt, ("e2e_vehicle_measured_ms", "p50"))
    late = get_path(rt, ("vehicle_physics_lateness_ms", "p50"))
    margin = rt.get("phase_lock_margin_ms")
    tick = get_path(rt, ("controller_plus_io_us", "p50"))
    if None in (age, meas, late, margin, tick) or not rt.get("phase_locked"):
        return None
    tick_ms = tick * 1e-3
    return {
        "vehicle_wake_up_late_ms": late,
        "state_to_offboard_ms": age - margin - late,
        "phase_lock_margin_ms": margin,
        "tick_ms": tick_ms,
        "setpoint_to_effect_ms": meas - age - tick_ms,
        "e2e_vehicle_measured_p50_ms": meas,
    }


# ------------------------------------------------------------------ one run
def machine() -> dict:
    """What the figures were measured on (the load is recorded per run)."""
    from importlib.metadata import PackageNotFoundError, version

    def ver(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpus": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "cpu_model": model,
        "kernel": platform.release(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        **{p: ver(p) for p in ("numpy", "scipy", "pymavlink", "fastcrc", "rotorpy", "dask")},
    }


def cpu_ticks() -> tuple[int, int] | None:
    """(steal, total) clock ticks of all CPUs since boot, from /proc/stat's first line:
    steal is the time the hypervisor ran something else while this VM wanted a CPU.
    None where there is no /proc/stat."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def steal_pct(before: tuple[int, int] | None, after: tuple[int, int] | None) -> float | None:
    """The share [%] of the CPUs' time the hypervisor took between two cpu_ticks()."""
    if before is None or after is None or after[1] <= before[1]:
        return None
    return 100.0 * (after[0] - before[0]) / (after[1] - before[1])


def run_once(names: list[str], quick: bool) -> dict:
    """Every selected section once, in this process, in order."""
    out: dict = {
        "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "loadavg_start": list(os.getloadavg()),
        "sections_selected": names,
        "sections": {},
    }
    ticks0 = cpu_ticks()
    t_run = time.perf_counter()
    for name in names:
        t0 = time.perf_counter()
        print(f"[bench]   {name} ...", file=sys.stderr, flush=True)
        try:
            r = SECTIONS[name](quick)
        except Exception as exc:  # a section that cannot run says so in the table
            r = {"error": f"{type(exc).__name__}: {(str(exc).splitlines() or [''])[0]}"}
            print(traceback.format_exc(), file=sys.stderr)
        r["section_wall_s"] = time.perf_counter() - t0
        out["sections"][name] = r
    out["comparisons"] = comparisons(out["sections"])
    out["loadavg_end"] = list(os.getloadavg())
    out["cpu_steal_pct"] = steal_pct(ticks0, cpu_ticks())
    out["wall_s"] = time.perf_counter() - t_run
    return finite_or_none(out)


# --------------------------------------------------------------- N runs
def run_many(
    names: list[str], quick: bool, runs: int, out: Path, once: tuple[str, ...] = ()
) -> list[dict]:
    """``runs`` fresh processes (``--run-one``), one after the other; the sections
    in ``once`` in the first only. Each run and whatever it starts end before the
    next begins (tools/bench_procs.py), on Ctrl-C too."""
    results = []
    for i in range(1, runs + 1):
        sel = [n for n in names if i == 1 or n not in once]
        path = (out / f"run{i}.json").resolve()
        path.unlink(missing_ok=True)
        cmd = [sys.executable, "-m", "tools.bench", "--run-one", str(path), "--only", ",".join(sel)]
        cmd += [] if quick else ["--full"]
        print(f"[bench] run {i} of {runs}", file=sys.stderr, flush=True)
        done = run_bounded(cmd, cwd=REPO, capture=False, grace_s=30)
        r = json.loads(path.read_text()) if path.exists() else {"sections": {}}
        r.update(run=i, exit_code=done.returncode, processes_left_behind=len(done.left_behind))
        r.setdefault("sections_selected", sel)
        results.append(r)
    return results


def command_line(args: argparse.Namespace) -> str:
    parts = ["python -m tools.bench"]
    if args.full:
        parts.append("--full")
    parts.append(f"--runs {args.runs}")
    if args.only:
        parts.append(f"--only {args.only}")
    if args.once:
        parts.append(f"--once {args.once}")
    if args.out != "runs/bench":
        parts.append(f"--out {args.out}")
    if args.doc:
        parts.append(f"--doc {args.doc}")
    return " ".join(parts)


def combine(runs: list[dict], args: argparse.Namespace, names: list[str], t0: float) -> dict:
    from tools.bench_doc import TARGETS

    return finite_or_none(
        {
            "command": command_line(args),
            "mode": "full" if args.full else "quick",
            "runs_requested": args.runs,
            "sections_selected": names,
            "started_utc": runs[0].get("started_utc") if runs else None,
            "finished_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
            "wall_s": time.perf_counter() - t0,
            "machine": machine(),
            "runs": runs,
            "aggregate": {
                "sections": aggregate([r.get("sections") for r in runs]),
                "comparisons": aggregate([r.get("comparisons") for r in runs]),
            },
            "targets": [judge(t, runs) for t in TARGETS],  # every one, run or not
        }
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--full", action="store_true", help="full mode (more repeats, longer runs)")
    ap.add_argument("--runs", type=int, default=3, help="whole runs, each a fresh process (3)")
    ap.add_argument(
        "--only",
        default="",
        help=f"comma-separated sections of: {', '.join(SECTIONS)} (default: all; "
        f"{', '.join(FULL_ONLY)} only in --full)",
    )
    ap.add_argument(
        "--once",
        default="",
        help="comma-separated sections to run in the first run only (added to the "
        "selection; their targets are judged on that run), e.g. monte_carlo",
    )
    ap.add_argument("--out", default="runs/bench", help="folder for bench.json (runs/bench)")
    ap.add_argument("--doc", metavar="FILE", help="also write the Markdown page (its folder too)")
    ap.add_argument("--run-one", metavar="JSON", help=argparse.SUPPRESS)  # one run, this process
    args = ap.parse_args(argv)
    names = [s for s in args.only.split(",") if s] or [
        s for s in SECTIONS if args.full or s not in FULL_ONLY
    ]
    once = tuple(s for s in args.once.split(",") if s)
    names += [s for s in once if s not in names]
    unknown = [s for s in names if s not in SECTIONS]
    if unknown:
        print(
            f"bench: unknown section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}",
            file=sys.stderr,
        )
        return 2
    if args.runs < 1:
        print("bench: --runs must be at least 1", file=sys.stderr)
        return 2
    if args.run_one:
        Path(args.run_one).write_text(json.dumps(run_once(names, not args.full), indent=1))
        return 0
    from tools.bench_doc import performance_doc, summary_text

    t0 = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        runs = run_many(names, not args.full, args.runs, out, once)
    except KeyboardInterrupt as exc:
        print(f"bench: interrupted ({exc or 'Ctrl-C'}); every process it started has ended",
              file=sys.stderr)  # fmt: skip
        return 130
    results = combine(runs, args, names, t0)
    (out / "bench.json").write_text(json.dumps(results, indent=1))
    print(summary_text(results))
    if args.doc:
        doc = Path(args.doc)
        doc.parent.mkdir(parents=True, exist_ok=True)
        doc.write_text(performance_doc(results)[0])
        print(f"written {doc}")
    print(f"written {out / 'bench.json'}")
    failed = [r["run"] for r in results["runs"] if r["exit_code"] != 0]
    if failed:
        print(f"bench: run(s) {failed} exited with an error", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    interrupt_on_signals()  # SIGINT, SIGTERM: KeyboardInterrupt, every child ends with it
    sys.exit(main())
