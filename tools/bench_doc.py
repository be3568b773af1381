"""The targets of the issues and the performance page (docs/performance.md) of
``python -m tools.bench``, written from its bench.json only.

Every number and version on the page is inserted by :class:`~tools.bench_report.Page`
from the results, so the page holds no figure that is not in the JSON of the same
invocation (tests/unit/test_bench.py); the prose explains mechanisms and quotes
measured figures only through it.
"""

from __future__ import annotations

from tools.bench_report import Page, Target, get_path, ran, render_table, unsourced_numbers

FULL_ONLY = ("monte_carlo",)  # slow: tools/bench.py runs them in --full, or when named

RT250, RT500, LK = "realtime_250hz", "realtime_500hz", "lockstep_whole_command"
TARGETS: tuple[Target, ...] = (
    # issue 2: the controller and the plant in process
    Target("IBS-CF controller step (whole cascade)", "2",
           ("controller", "per_call_us", "ibs_cf_step", "median"), "<=", 25, "us"),
    Target("plant step (rigid body RK4 + 4 rotors)", "2",
           ("plant", "per_call_us", "plant_rk4_step", "median"), "<=", 70, "us"),
    Target("20 s paper scenario in process (1 kHz physics, 250 Hz control)", "2",
           ("closed_loop", "paper_scenario_20s_wall_s", "median"), "<=", 1.5, "s"),
    # issue 3: the vehicle process
    Target("vehicle, disarmed on the ground: CPU share", "3",
           ("vehicle", "idle_on_ground", "cpu_share_pct"), "<=", 40, "% of a core"),
    Target("vehicle, disarmed on the ground: physics lateness p99", "3",
           ("vehicle", "idle_on_ground", "physics_lateness_ms", "p99"), "<=", 1, "ms"),
    Target("vehicle flying the paper scenario (250 Hz, real time): CPU share", "3",
           ("offboard", RT250, "vehicle_cpu_share_flying_pct"), "<=", 40, "% of a core"),
    Target("vehicle flying: physics lateness p99", "3",
           ("offboard", RT250, "vehicle_physics_lateness_ms", "p99"), "<=", 1, "ms"),
    Target("vehicle lockstep, minimal 250 Hz client: real-time factor", "3",
           ("vehicle", "lockstep_default_streams", "real_time_factor"), ">=", 10, "x"),
    # issue 4: the offboard process
    Target("offboard 250 Hz: achieved rate error", "4",
           ("offboard", RT250, "rate_error_pct"), "within", 0.2, "%"),
    Target("offboard 250 Hz: tick lateness p99", "4",
           ("offboard", RT250, "tick_lateness_ms", "p99"), "<=", 1, "ms"),
    Target("offboard 250 Hz: controller + I/O per tick p50", "4",
           ("offboard", RT250, "controller_plus_io_us", "p50"), "<=", 200, "us"),
    Target("offboard 250 Hz: end-to-end latency p50 (offboard's estimate)", "4",
           ("offboard", RT250, "e2e_estimate_ms", "p50"), "<=", 0.5, "ms"),
    Target("offboard lockstep: the 20 s paper flight at 250 Hz, wall time", "4",
           ("offboard", LK, "flight_wall_s"), "<=", 2.5, "s"),
    # issue 12: sweeps
    Target("batched in-process throughput, one core (best batch size)", "12",
           ("sweep", "best_batched_veh_s_per_wall_s"), ">=", 300, "vehicle-s per s"),
    Target("Dask's own overhead over the batched loop", "12",
           ("sweep", "dask_overhead_pct"), "<=", 15, "%"),
    Target("the 1,000-run Monte Carlo spec, wall time", "12",
           ("monte_carlo", "wall_s"), "<=", 180, "s"),
    # issue 16: deployment timing near the floor
    Target("e2e p50 measured at the vehicle, 250 Hz", "16",
           ("offboard", RT250, "e2e_vehicle_measured_ms", "p50"), "<=", 0.25, "ms"),
    Target("e2e p99 measured at the vehicle, 250 Hz", "16",
           ("offboard", RT250, "e2e_vehicle_measured_ms", "p99"), "<=", 0.5, "ms"),
    Target("e2e p50 measured at the vehicle, 500 Hz", "16",
           ("offboard", RT500, "e2e_vehicle_measured_ms", "p50"), "<=", 0.25, "ms"),
    Target("e2e p99 measured at the vehicle, 500 Hz", "16",
           ("offboard", RT500, "e2e_vehicle_measured_ms", "p99"), "<=", 0.5, "ms"),
    Target("state age p50, 250 Hz (phase lock)", "16",
           ("offboard", RT250, "state_age_p50_ms"), "<=", 0.1, "ms"),
    Target("state age p50, 500 Hz (phase lock)", "16",
           ("offboard", RT500, "state_age_p50_ms"), "<=", 0.1, "ms"),
    Target("tick lateness p99, 250 Hz", "16",
           ("offboard", RT250, "tick_lateness_ms", "p99"), "<=", 0.1, "ms"),
    Target("tick lateness p99, 500 Hz", "16",
           ("offboard", RT500, "tick_lateness_ms", "p99"), "<=", 0.1, "ms"),
    Target("lockstep: flight phase real-time factor", "16",
           ("offboard", LK, "flight_real_time_factor"), ">=", 15, "x"),
    Target("lockstep: the whole `offboard --lockstep --no-figures` command", "16",
           ("offboard", LK, "command_wall_s"), "<=", 3, "s"),
    Target("vehicle flying the paper scenario (250 Hz, real time): CPU share", "16",
           ("offboard", RT250, "vehicle_cpu_share_flying_pct"), "<=", 15, "% of a core"),
    Target("vehicle flying: physics lateness p99", "16",
           ("offboard", RT250, "vehicle_physics_lateness_ms", "p99"), "<=", 0.2, "ms"),
)  # fmt: skip

A = ("aggregate", "sections")


def _has(page: Page, *path) -> bool:
    return get_path(page.data, (*A, *path)) is not None


def _errors(page: Page, target: dict) -> str:
    """Why runs that ran a target's section did not measure it: the error the
    section (or its case) recorded nearest to the target's figure."""
    found = []
    for j, run in enumerate(page.data["runs"]):
        path = ("runs", j, "sections", *target["path"])
        if not ran(target["path"][0], run) or isinstance(get_path(page.data, path), int | float):
            continue
        for n in range(len(target["path"]), 0, -1):
            err = ("runs", j, "sections", *target["path"][:n], "error")
            if isinstance(get_path(page.data, err), str):
                found.append(f"run {page.val(('runs', j, 'run'))}: {page.val(err)}")
                break
    return f" ({'; '.join(found)})" if found else ""


def _targets(page: Page) -> list[str]:
    out = [
        "| what | issue | target | median [min..max] of runs | worst run | |",
        "|---|---|---|---|---|---|",
    ]
    for i, t in enumerate(page.data["targets"]):
        p = ("targets", i)
        verdict = page.val((*p, "verdict"))
        section = page.val((*p, "path", 0))
        if t["verdict"] == "not run":
            spread = worst = "not run"
            how = "`--full`" if t["path"][0] in FULL_ONLY else "the default selection"
            verdict = (
                f"**{verdict}**: section `{section}` was not selected (it runs in {how},"
                f" or add `--once {section}`)"
            )
        elif t["runs_measured"]:
            lo, hi = page.val((*p, "min_of_runs")), page.val((*p, "max_of_runs"))
            spread = f"{page.val((*p, 'median_of_runs'))} [{lo}..{hi}]"
            worst = page.val((*p, "worst"))
            whys = []
            if t["runs_missed"]:
                whys.append(
                    f"missed in {page.val((*p, 'runs_missed'))} of "
                    f"{page.val((*p, 'runs_measured'))} measured runs"
                )
            if t["runs_measured"] < t["runs_total"]:
                whys.append(
                    f"measured in {page.val((*p, 'runs_measured'))} of "
                    f"{page.val((*p, 'runs_total'))} runs"
                )
            if not t["met"]:
                verdict = f"**{verdict}**: " + "; ".join(whys) + _errors(page, t)
            if t["runs_total"] < t["runs_of_invocation"]:
                verdict += (
                    f" (section `{section}` ran in {page.val((*p, 'runs_total'))} of the"
                    f" {page.val((*p, 'runs_of_invocation'))} runs: `--once`)"
                )
        else:
            spread = worst = "not measured"
            verdict = f"**{verdict}**{_errors(page, t)}"
        out.append(
            f"| {page.val((*p, 'what'))} | {page.val((*p, 'issue'))} | {page.val((*p, 'op'))} "
            f"{page.val((*p, 'limit'), 'g')} {page.val((*p, 'unit'))} | {spread} | {worst} | "
            f"{verdict} |"
        )
    return out


def _three_ways(page: Page) -> list[str]:
    if not (_has(page, "controller", "per_call_us") and _has(page, "plant", "per_call_us")):
        return []
    c, pl = (*A, "controller"), (*A, "plant")
    rows = [
        ("IBS-CF step", (*c, "per_call_us"), "ibs_cf_step", "plain_ibs_cf_step",
         "numpy_ibs_cf_step", (*c, "ratios"), "plain_ibs_cf / ibs_cf", "numpy_ibs_cf / ibs_cf"),
        ("plant RK4 step", (*pl, "per_call_us"), "plant_rk4_step", "plain_plant_rk4_step",
         "numpy_plant_rk4_step", (*pl, "ratios"), "plain_plant / plant", "numpy_plant / plant"),
    ]  # fmt: skip
    out = [
        "## The same step three ways",
        "",
        "The project's fast path (plain Python, hand-unrolled: scalars in locals, no",
        "helper calls), the same math in plain Python as usually first written",
        "(tools/bench_plain.py: lists and small vector helpers) and the numpy twin",
        "(tools/bench_baselines.py: small arrays, matrices for the diagonal gains),",
        "alternating in one process; the twins are checked to compute the same floats",
        "(tests/unit/test_bench.py). Per call, us, median [min..max] of runs:",
        "",
        "| step | fast path | plain Python | numpy twin | plain / fast | numpy / fast |",
        "|---|---|---|---|---|---|",
    ]
    for label, per, fast, plain, twin, rat, r_plain, r_twin in rows:
        out.append(
            f"| {label} | {page.agg((*per, fast, 'median'))} | {page.agg((*per, plain, 'median'))}"
            f" | {page.agg((*per, twin, 'median'))} | {page.agg((*rat, r_plain))} | "
            f"{page.agg((*rat, r_twin))} |"
        )
    return [*out, ""]


def _rotorpy(page: Page) -> list[str]:
    if get_path(page.data, (*A, "rotorpy", "available")) is not True:
        return []
    r = (*A, "rotorpy")
    names = {
        "ours": "ours (RK4, exact ESC, plain Python)",
        "rotorpy_shipped": "RotorPy as shipped (scipy solve_ivp, adaptive RK45)",
        "rotorpy_rk4": "RotorPy's own dynamics under fixed-step RK4 (equal work)",
    }
    out = [
        "## RotorPy, as shipped and at equal integration work",
        "",
        f"RotorPy {page.val((*r, 'rotorpy_version'))}, no drag, rotor commands wobbling"
        " around hover as in flight, one step of our physics period per call. As shipped,",
        "`Multirotor.step` calls scipy's adaptive solve_ivp each step; the equal-work",
        "row drives its dynamics function (`_s_dot_fn`, what it hands solve_ivp) with",
        "the same fixed-step RK4 as ours, so that ratio compares implementations, and",
        "the shipped one adds the adaptive integrator's extra evaluations.",
        "",
        "| plant | us per step | dynamics evaluations per step | real-time factor |",
        "|---|---|---|---|",
    ]
    for k, label in names.items():
        out.append(
            f"| {label} | {page.agg((*r, 'per_step_us', k, 'median'))} | "
            f"{page.agg((*r, 'rhs_evaluations_per_step', k))} | "
            f"{page.agg((*r, 'real_time_factor', k))} |"
        )
    rat = (*r, "ratios")
    out += [
        "",
        f"RotorPy as shipped costs {page.agg((*rat, 'rotorpy_shipped / ours'))} times ours"
        f" per step; at equal work {page.agg((*rat, 'rotorpy_rk4 / ours (equal work)'))}"
        " times, so the implementation accounts for that factor and the adaptive",
        f"integrator for the remaining {page.agg((*rat, 'rotorpy_shipped / rotorpy_rk4'))}.",
        "",
    ]
    return out


def _latency(page: Page) -> list[str]:
    if not _has(page, "offboard", RT250):
        return []
    o = (*A, "offboard")
    out = [
        "## End-to-end latency: offboard's estimate, the vehicle's measurement, the floor",
        "",
        "State sampled at the vehicle to setpoint in effect there, motors level, real",
        "time, flight phase only (after the prestream, the switch to OFFBOARD and the",
        "settle at the helix start: the phase lock has converged when the flight begins).",
        "The estimate is offboard's (state age + its own send",
        "time + half the best TIMESYNC round trip); the measurement is the bundled",
        "vehicle's own, per setpoint (`e2e_latency` in the run's summary.json, on the",
        "clock offboard's summary names; both clocks are in the table at the end; not",
        "measured where the vehicle does not report it). ms, median [min..max] of runs:",
        "",
        "| rate | estimate p50 | estimate p99 | vehicle-measured p50 | vehicle-measured p99 |"
        " its clock | state age p50 |",
        "|---|---|---|---|---|---|---|",
    ]
    for rate in (RT250, RT500):
        if not _has(page, "offboard", rate):
            continue
        p = (*o, rate)
        out.append(
            f"| {page.key(p)} | {page.agg((*p, 'e2e_estimate_ms', 'p50'))} | "
            f"{page.agg((*p, 'e2e_estimate_ms', 'p99'))} | "
            f"{page.agg((*p, 'e2e_vehicle_measured_ms', 'p50'))} | "
            f"{page.agg((*p, 'e2e_vehicle_measured_ms', 'p99'))} | "
            f"{page.val((*p, 'e2e_vehicle_measured_ms', 'clock'))} | "
            f"{page.agg((*p, 'state_age_p50_ms'))} |"
        )
    out += [
        "",
        "Both processes' CPU share over the same flights (offboard's own CPU time, and",
        "the vehicle's read from its /proc/PID/stat as the flight phase begins and",
        "ends), with the vehicle's physics lateness over its whole run (airborne from",
        "its first step):",
        "",
        "| rate | offboard CPU, % of a core | vehicle CPU, % of a core | vehicle physics"
        " lateness p99, ms |",
        "|---|---|---|---|",
    ]
    for rate in (RT250, RT500):
        if _has(page, "offboard", rate):
            p = (*o, rate)
            out.append(
                f"| {page.key(p)} | {page.agg((*p, 'offboard_cpu_share_flying_pct'))} | "
                f"{page.agg((*p, 'vehicle_cpu_share_flying_pct'))} | "
                f"{page.agg((*p, 'vehicle_physics_lateness_ms', 'p99'))} |"
            )
    fl = ("aggregate", "comparisons", "e2e_floor")
    if get_path(page.data, fl):
        out += [
            "",
            "The floor, from this run's parts: what the path must cost with nothing",
            "waiting (pymavlink's generic encode and decode as timed in section `codec`,",
            "half the raw UDP loopback round trip of section `udp` per hop, the IBS-CF",
            "step of section `controller`):",
            "",
            "| part | us |",
            "|---|---|",
        ]
        for k in get_path(page.data, fl):
            if k.endswith("_us"):
                out.append(f"| {page.key((*fl, k))} | {page.agg((*fl, k))} |")
        out += [
            f"| total | {page.agg((*fl, 'total_ms'))} ms |",
            "",
            "p50 over the floor, offboard's estimate: "
            f"{page.agg((*fl, 'estimate_p50_over_floor_250hz'))} (`realtime_250hz`), "
            f"{page.agg((*fl, 'estimate_p50_over_floor_500hz'))} (`realtime_500hz`); the",
            "vehicle's measurement: "
            f"{page.agg((*fl, 'measured_p50_over_floor_250hz'))} and "
            f"{page.agg((*fl, 'measured_p50_over_floor_500hz'))}. The state age column is",
            "the part of it a state waits for offboard's next tick; the rest above the",
            "floor is the processes waking from their sleeps and being scheduled.",
        ]
    return [*out, "", *_e2e_where(page)]


WHERE_ROWS = (
    ("vehicle_wake_up_late_ms", "the vehicle wakes late for the published step"),
    ("state_to_offboard_ms", "publish, loopback hop, offboard wakes and decodes"),
    ("phase_lock_margin_ms", "the phase lock's margin (wait for the tick)"),
    ("tick_ms", "the tick: controller, encode, send"),
    ("setpoint_to_effect_ms", "hop back, the vehicle wakes, decodes, applies"),
    ("e2e_vehicle_measured_p50_ms", "e2e measured at the vehicle (p50)"),
)


def _e2e_where(page: Page) -> list[str]:
    """The e2e p50 split into its parts, per real-time rate (tools/bench.py e2e_where)."""
    rates = [r for r in ("250hz", "500hz") if get_path(page.data, ("aggregate", "comparisons",
                                                                   f"e2e_where_{r}"))]  # fmt: skip
    if not rates:
        return []
    out = [
        "Where the measured e2e p50 goes, from the same flights' medians (they add up",
        "only roughly; the state age is TIMESYNC-mapped, so an offset error moves time",
        "between the second and the fifth row; `python -m tools.bench` e2e_where), ms:",
        "",
        "| part | " + " | ".join(f"`realtime_{r}`" for r in rates) + " |",
        "|---|" + "---|" * len(rates),
    ]
    for key, text in WHERE_ROWS:
        cells = [page.agg(("aggregate", "comparisons", f"e2e_where_{r}", key)) for r in rates]
        out.append(f"| {text} | " + " | ".join(cells) + " |")
    out += [
        "",
        "Each part runs after a sleep on this VM, several times its back-to-back cost",
        "(the section on what a sleep costs, below).",
        "",
    ]
    return out


FREE = "realtime_250hz_free_running"
LONG_SPIN = "realtime_250hz_spin_1ms"
NORMAL = "realtime_250hz_normal_scheduler"


def _wakeup(page: Page) -> list[str]:
    """Issue 16's scheduler (phase lock, spin) beside the one before it, same run."""
    if not (_has(page, "offboard", RT250) and _has(page, "offboard", FREE)):
        return []
    o = (*A, "offboard")
    out = [
        "## Phase-locked ticks and the spin, beside the free-running scheduler",
        "",
        "The same flight twice: `realtime_250hz` with the phase lock and the spin",
        "before each deadline (the defaults), `realtime_250hz_free_running` without",
        "either (`--no-phase-lock`, no spin: the scheduler before them). The",
        "phase lock moves the tick grid to just after the state arrivals",
        "(docs/offboard.md); the spin polls the socket for the last part of each",
        "wait instead of sleeping (its CPU share is the column below);",
        "`realtime_250hz_spin_1ms` (when measured) spins for the last millisecond instead:",
        "what hiding this machine's wake-up tail costs in CPU. `realtime_250hz_normal_scheduler`",
        "runs both loops under the normal scheduler (`scheduler.fifo_priority` off); the",
        "others under the scheduling their row names. Held ticks waited (at most the",
        "hold bound) past their deadline for a late state (docs/offboard.md, phase lock).",
        "",
        "| run | scheduling | state age p50, ms | tick lateness p99, ms |"
        " e2e at the vehicle p50, ms | e2e at the vehicle p99, ms | held ticks |"
        " offboard CPU, % | spin CPU, % | locked at the end |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for rate in (RT250, FREE, LONG_SPIN, NORMAL):
        if not _has(page, "offboard", rate):
            continue
        p = (*o, rate)
        out.append(
            f"| {page.key(p)} | {page.val((*p, 'scheduling'))} | "
            f"{page.agg((*p, 'state_age_p50_ms'))} | "
            f"{page.agg((*p, 'tick_lateness_ms', 'p99'))} | "
            f"{page.agg((*p, 'e2e_vehicle_measured_ms', 'p50'))} | "
            f"{page.agg((*p, 'e2e_vehicle_measured_ms', 'p99'))} | "
            f"{page.agg((*p, 'held_ticks'))} | "
            f"{page.agg((*p, 'offboard_loop_cpu_share_pct'))} | "
            f"{page.agg((*p, 'spin_cpu_share_pct'))} | {page.val((*p, 'phase_locked'))} |"
        )
    return [*out, ""]


def _scheduling(page: Page) -> list[str]:
    """SCHED_FIFO beside busy processes, and the cost of a computation after a sleep."""
    out = []
    b = (*A, "lateness", "beside_busy_processes")
    if _has(page, "lateness", "beside_busy_processes", "normal_scheduler"):
        out += [
            "## Real-time priority beside busy processes",
            "",
            f"offboard's wait (sleep to {page.agg((*b, 'spin_us'))} us before each",
            f"{page.agg((*b, 'rate_hz'))} Hz deadline, then poll) with",
            f"{page.agg((*b, 'busy_processes'))} busy processes (one per CPU) beside it,",
            "under the normal scheduler and under SCHED_FIFO at priority",
            f"{page.agg((*b, 'fifo_priority'))} (`scheduler.fifo_priority`; what the kernel",
            f"gave: {page.val((*b, 'sched_fifo_got'))}), alternated; lateness, us (section",
            "`lateness`):",
            "",
            "| scheduler | p50 | p99 | max |",
            "|---|---|---|---|",
        ]
        for name in ("normal_scheduler", "sched_fifo"):
            p = (*b, name)
            out.append(
                f"| {page.key(p)} | {page.agg((*p, 'p50_us'))} | {page.agg((*p, 'p99_us'))} | "
                f"{page.agg((*p, 'max_us'))} |"
            )
        out.append("")
    c = (*A, "controller")
    if _has(page, "controller", "ibs_cf_step_after_sleep_us"):
        out += [
            "## What a sleep costs the computation after it",
            "",
            "The IBS-CF step, us: back to back (the replay of section `controller`)",
            f"{page.agg((*c, 'per_call_us', 'ibs_cf_step', 'median'))}; each call right",
            f"after a {page.agg((*c, 'ibs_cf_step_after_sleep_us', 'sleep_ms'))} ms sleep, as a"
            " real-time tick runs it",
            f"{page.agg((*c, 'ibs_cf_step_after_sleep_us', 'median'))} (p75",
            f"{page.agg((*c, 'ibs_cf_step_after_sleep_us', 'p75'))}). The floor above adds",
            "back-to-back figures; every stage of a real-time period (the vehicle's",
            "publish, offboard's decode and tick, the vehicle's apply) runs after a sleep.",
            "",
        ]
    return out


def _lockstep(page: Page) -> list[str]:
    out = []
    if _has(page, "vehicle", "lockstep_default_streams"):
        v = (*A, "vehicle", "lockstep_default_streams")
        out += [
            "## Where a lockstep period goes",
            "",
            "In lockstep the two processes alternate, so one control period costs the",
            "vehicle's work (its physics steps with the flight-controller loops, telemetry",
            "encoding, decoding the setpoint) plus the client's (decoding, the controller,",
            "encoding, the send) plus two loopback hops and the wake-ups. With the minimal",
            "client (section `vehicle`), per period, us:",
            "",
            "| period | vehicle integrating | vehicle waiting for the client |",
            "|---|---|---|",
            f"| {page.agg((*v, 'period_us'))} | {page.agg((*v, 'vehicle_integrate_us_per_period'))}"
            f" | {page.agg((*v, 'vehicle_wait_us_per_period'))} |",
            "",
        ]
    if _has(page, "offboard", LK):
        lk = (*A, "offboard", LK)
        out += [
            "The whole command `offboard --lockstep --no-figures` (start, takeoff, the",
            f"paper flight, landing) took {page.agg((*lk, 'command_wall_s'))} s; its flight"
            f" phase ran at {page.agg((*lk, 'flight_real_time_factor'))} x real time, the",
            f"vehicle integrating {page.agg((*lk, 'vehicle_lockstep_integrate_us_per_period'))}"
            f" us per period and offboard's controller + I/O taking "
            f"{page.agg((*lk, 'controller_plus_io_us', 'p50'))} us (p50).",
            "",
        ]
    return out


def _sweep(page: Page) -> list[str]:
    if not _has(page, "sweep", "throughput"):
        return []
    t = (*A, "sweep", "throughput")
    out = [
        "## Sweeps: batched and scalar in process, Dask",
        "",
        "Simulated vehicle-seconds per second of one process on one core (section",
        "`sweep`, tools/bench_sweep.py; the paper scenario, IBS-CF), per wall second and",
        "per CPU second (the wall figure drops with the machine's load, the CPU figure",
        "much less):",
        "",
        "| path | per wall second | per CPU second | x scalar (wall) |",
        "|---|---|---|---|",
    ]
    for k, v in get_path(page.data, t).items():
        if isinstance(v, dict) and "veh_s_per_wall_s" in v:
            ratio = page.agg((*t, k, "ratio_to_scalar_wall")) if "ratio_to_scalar_wall" in v else ""
            out.append(
                f"| {page.key((*t, k))} | {page.agg((*t, k, 'veh_s_per_wall_s'))} | "
                f"{page.agg((*t, k, 'veh_s_per_cpu_s'))} | {ratio} |"
            )
    d = (*A, "sweep", "dask")
    if _has(page, "sweep", "dask", "overhead"):
        out += [
            "",
            f"Dask on a one-worker LocalCluster, the same {page.agg((*d, 'runs'))} runs"
            f" called directly and as tasks: its own overhead (wall of the tasks seen"
            f" from the client over their wall inside the worker) "
            f"{page.agg((*A, 'sweep', 'dask_overhead_pct'))} %; cluster start-up "
            f"{page.agg((*d, 'cluster_startup_s'))} s.",
        ]
    if _has(page, "monte_carlo", "wall_s"):
        mc = (*A, "monte_carlo")
        out += [
            "",
            f"The Monte Carlo spec `{page.val((*mc, 'spec'))}` from scratch with the default"
            f" LocalCluster: {page.agg((*mc, 'wall_s'))} s.",
        ]
    return [*out, ""]


def _growth(page: Page) -> list[str]:
    if not _has(page, "growth", "duration_spread_pct"):
        return []
    g = (*A, "growth")
    return [
        "## How cost grows",
        "",
        "Wall time per simulated second of the in-process loop, from the shortest to the",
        f"longest run of section `growth`, varies by {page.agg((*g, 'duration_spread_pct'))} %:",
        "cost linear in the simulated duration shows no more than the machine's noise",
        "there. Per physics step the cost should fall as the physics rate rises (the",
        "controller's fixed rate shares its cost among more steps) towards the plant",
        "step alone: `wall_per_physics_step_us` in section `growth` below.",
        "",
    ]


def _machine(page: Page) -> list[str]:
    m = ("machine",)
    out = [
        f"Written by `{page.val(('command',))}` (run from the repository's root, it"
        f" regenerates this page), started {page.val(('started_utc',))} UTC,"
        f" finished {page.val(('finished_utc',))} UTC ({page.val(('wall_s',), '.0f')} s in"
        f" all). Runs of the whole benchmark: {page.val(('runs_requested',))}, each a fresh"
        f" process, in {page.val(('mode',))} mode.",
        "",
        f"Machine: {page.val((*m, 'cpus'))} CPUs ({page.val((*m, 'cpu_model'))}), kernel "
        f"{page.val((*m, 'kernel'))}, Python {page.val((*m, 'python'))}, numpy "
        f"{page.val((*m, 'numpy'))}, scipy {page.val((*m, 'scipy'))}, pymavlink "
        f"{page.val((*m, 'pymavlink'))}, fastcrc {page.val((*m, 'fastcrc'))}, RotorPy "
        f"{page.val((*m, 'rotorpy'))}, Dask {page.val((*m, 'dask'))}.",
        "",
        "Load average (the kernel's one, five and fifteen minute figures) at the start and the",
        "end of each run, and the CPU time the hypervisor gave to others while this VM wanted",
        "it (steal, /proc/stat, over the run; no scheduler inside the VM can win it back):",
        "",
        "| run | started (UTC) | load at start | load at end | steal, % | wall s | exit code |"
        " processes it left running (killed) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, _r in enumerate(page.data["runs"]):
        p = ("runs", i)
        load = [
            ", ".join(page.val((*p, k, j), ".2f") for j in range(3))
            for k in ("loadavg_start", "loadavg_end")
        ]
        out.append(
            f"| {page.val((*p, 'run'))} | {page.val((*p, 'started_utc'))} | {load[0]} | "
            f"{load[1]} | {page.val((*p, 'cpu_steal_pct'), '.2f')} | "
            f"{page.val((*p, 'wall_s'), '.0f')} | {page.val((*p, 'exit_code'))} | "
            f"{page.val((*p, 'processes_left_behind'))} |"
        )
    return out


def _build(results: dict) -> tuple[Page, str]:
    page = Page(results)
    marked = "\n".join(
        [
            "# Performance",
            "",
            *_machine(page),
            "",
            "How to read it: a figure is the median of the runs with the min..max across",
            "runs in brackets (inside a run it is itself a median over repeats; the table",
            "at the end gives the within-run p25..p75 too). A target is met only if every",
            "run that ran its section measured it and the worst run meets it (the max for",
            "an upper bound, the min for a lower bound); otherwise it is shown not met with",
            "the worst value. Every target of the issues is listed: one whose section this",
            "command did not run says so.",
            "Comparisons are ratios of two things measured in the same run, alternating.",
            "Absolute figures move with the machine's load (see the load averages above);",
            "the ratios much less. This page is written only by `python -m tools.bench",
            "--doc`: every number on it is in the bench.json of the same invocation. The",
            "benchmark is not part of the tests' pass/fail.",
            "",
            "## Targets of the issues",
            "",
            *_targets(page),
            "",
            *_three_ways(page),
            *_rotorpy(page),
            *_latency(page),
            *_wakeup(page),
            *_scheduling(page),
            *_lockstep(page),
            *_sweep(page),
            *_growth(page),
            "## The whole table",
            "",
            "Every figure of every section, median [min..max] of runs:",
            "",
            "```",
            render_table(page),
            "```",
            "",
        ]
    )
    return page, marked


def performance_doc(results: dict) -> tuple[str, str, Page]:
    """(page text, the text with its JSON pieces still marked, the Page)."""
    page, marked = _build(results)
    bad = unsourced_numbers(marked, page)
    if bad:  # the writer's own rule: never write a number that is not in the JSON
        raise AssertionError(f"performance page: numbers not from the results: {bad[:10]}")
    return page.final(marked), marked, page


def summary_text(results: dict) -> str:
    """What the command prints: the targets and the whole table."""
    page = Page(results)
    marked = "\n".join(
        [
            "== targets (median [min..max] of runs; worst run)",
            *_targets(page),
            "",
            render_table(page),
        ]
    )
    return page.final(marked)
