"""The project's one benchmark command.

    python -m tools.bench            # quick mode, about a minute
    python -m tools.bench --full     # full mode, several minutes
    python -m tools.bench --only controller,plant --out runs/bench

Prints a table and writes JSON (default runs/bench/bench.json). Every figure
is a median over repeats with its spread (p25..p75); every comparison is a
ratio of two things measured in the same process run, alternating, so it
holds on a noisy shared machine. This is not part of the test suite's
pass/fail (tests/unit/test_bench.py only smoke-runs it on tiny sizes).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402

from offboard.controllers import VehicleState, load_controller_params, make_controller  # noqa: E402
from offboard.reference import make_trajectory  # noqa: E402
from quadcore.airframe import VehicleParams  # noqa: E402
from quadcore.config import load_config  # noqa: E402
from quadcore.scenario import load_scenario  # noqa: E402
from sim_bridge.dynamics.plant import QuadrotorPlant  # noqa: E402
from tools.bench_baselines import NumpyIBSCF, NumpyPlant  # noqa: E402
from tools.closed_loop import run_closed_loop  # noqa: E402

VEHICLE_FILE = "configs/vehicle/paper_plus.yaml"
SCENARIO_FILE = "configs/scenario/paper_helix.yaml"


# ---------------------------------------------------------------- statistics
def summary(samples: list[float], scale: float = 1.0) -> dict[str, float]:
    """Median, p25, p75 of samples times scale (1e6 for seconds -> us)."""
    s = sorted(v * scale for v in samples)
    q = statistics.quantiles(s, n=4) if len(s) >= 2 else [s[0], s[0], s[0]]
    return {"median": statistics.median(s), "p25": q[0], "p75": q[2], "n": len(s)}


def alternate(fns: dict[str, Callable[[], object]], repeats: int, inner: int) -> dict[str, dict]:
    """Time each fn ``inner`` calls per repeat, fns interleaved repeat by repeat.
    Returns per-call microsecond summaries."""
    samples: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(inner):
                fn()
            samples[name].append((time.perf_counter() - t0) / inner)
    return {k: summary(v, 1e6) for k, v in samples.items()}


def ratio(a: dict, b: dict) -> float:
    return a["median"] / b["median"]


# -------------------------------------------------------------- the sections
def flight_trace(duration_s: float) -> tuple[list[VehicleState], list]:
    """The (state, reference) sequence of the paper scenario's closed loop
    (IBS-CF, 250 Hz), to replay through a controller: the benchmark then times
    the steps of a real flight, disturbance steps included."""
    import dataclasses

    vehicle = load_config(VEHICLE_FILE, VehicleParams)
    sc = dataclasses.replace(load_scenario(SCENARIO_FILE), duration_s=duration_s)
    log = run_closed_loop(vehicle, load_controller_params("configs/controller/ibs_cf.yaml"), sc)
    traj = make_trajectory(sc.reference)
    states = [
        VehicleState(
            *(
                tuple(a[k].tolist())
                for a in (log.pos_enu, log.vel_enu, log.euler_rad, log.omega_flu)
            ),
            0.0,
        )  # Python floats
        for k in range(len(log.t))
    ]
    return states, [traj.sample(float(t)) for t in log.t]


def bench_controller(q: bool) -> dict:
    """Per-step cost of replaying the paper flight (5000 steps; 1250 in quick mode)."""
    vehicle = load_config(VEHICLE_FILE, VehicleParams)
    states, refs = flight_trace(5.0 if q else 20.0)
    pairs = list(zip(states, refs, strict=True))
    dt = 1 / 250
    params = {k: load_controller_params(f"configs/controller/{k}.yaml") for k in ("ibs", "ibs_cf")}

    def replay(kind):
        def run():
            c = make_controller(vehicle, params[kind])
            for x, r in pairs:
                c.step(x, r, dt)

        return run

    def replay_numpy():
        c = NumpyIBSCF(vehicle, params["ibs_cf"], dt)
        for x, r in pairs:
            c.step(x.pos_enu, x.vel_enu, x.euler_rad, x.omega_flu, 0.0, r, dt)

    r = alternate(
        {
            "ibs_step": replay("ibs"),
            "ibs_cf_step": replay("ibs_cf"),
            "numpy_ibs_cf_step": replay_numpy,
        },
        repeats=5 if q else 11,
        inner=1,
    )
    r = {
        k: {
            **v,
            "median": v["median"] / len(pairs),
            "p25": v["p25"] / len(pairs),
            "p75": v["p75"] / len(pairs),
        }
        for k, v in r.items()
    }
    return {
        "per_call_us": r,
        "steps_per_replay": len(pairs),
        "ratios": {
            "ibs_cf / numpy_ibs_cf": ratio(r["ibs_cf_step"], r["numpy_ibs_cf_step"]),
            "ibs / numpy_ibs_cf": ratio(r["ibs_step"], r["numpy_ibs_cf_step"]),
        },
        "target": "IBS-CF step <= 25 us",
    }


def bench_plant(q: bool) -> dict:
    vehicle = load_config(VEHICLE_FILE, VehicleParams)
    plant, naive = QuadrotorPlant(vehicle), NumpyPlant(vehicle)
    x = plant.hover_state((0.0, 0.0, 2.0))
    x[10:13] = [0.1, -0.2, 0.05]
    w = [520.0, 530.0, 525.0, 515.0]
    xn, wn, dn = np.array(x), np.array(w), np.zeros(6)
    fns = {
        "plant_rk4_step": lambda: plant.step(x, w, 1e-3),
        "numpy_plant_rk4_step": lambda: naive.step(xn, wn, 1e-3, dn),
    }
    r = alternate(fns, repeats=7 if q else 15, inner=300 if q else 2000)
    return {
        "per_call_us": r,
        "ratios": {"plant / numpy_plant": ratio(r["plant_rk4_step"], r["numpy_plant_rk4_step"])},
        "target": "plant RK4 step <= 70 us",
    }


def _closed_loop_wall_s(duration_s: float, physics_hz: float) -> float:
    import dataclasses

    vehicle = load_config(VEHICLE_FILE, VehicleParams)
    sc = dataclasses.replace(
        load_scenario(SCENARIO_FILE), duration_s=duration_s, physics_rate_hz=physics_hz
    )
    params = load_controller_params("configs/controller/ibs_cf.yaml")
    t0 = time.perf_counter()
    run_closed_loop(vehicle, params, sc)
    return time.perf_counter() - t0


def bench_closed_loop(q: bool) -> dict:
    """Real-time factor of the in-process loop (IBS-CF at 250 Hz) per physics rate,
    and the paper's 20 s scenario wall time at 1 kHz."""
    dur = 5.0 if q else 20.0
    out = {}
    rates = (500.0, 1000.0, 2000.0)
    samples = {r: [] for r in rates}
    for _ in range(3 if q else 5):
        for r in rates:
            samples[r].append(dur / _closed_loop_wall_s(dur, r))
    for r in rates:
        out[f"rtf_physics_{r:g}Hz"] = summary(samples[r])
    paper = [_closed_loop_wall_s(20.0, 1000.0) for _ in range(1 if q else 3)]
    out["paper_scenario_20s_wall_s"] = summary(paper)
    out["target"] = "20 s paper scenario (1 kHz physics, 250 Hz control) <= 1.5 s"
    return out


def bench_growth(q: bool) -> dict:
    """Wall time against simulated duration and physics rate (should be linear)."""
    durs = (2.5, 5.0, 10.0, 20.0) if q else (10.0, 20.0, 40.0, 80.0)
    by_dur = {f"{d:g}s": _closed_loop_wall_s(d, 1000.0) for d in durs}
    rates = (500.0, 1000.0, 2000.0, 4000.0)
    d = 2.5 if q else 10.0
    by_rate = {f"{r:g}Hz": _closed_loop_wall_s(d, r) for r in rates}
    per_s = [by_dur[f"{x:g}s"] / x for x in durs]
    per_step = [by_rate[f"{r:g}Hz"] / (d * r) for r in rates]
    return {
        "wall_s_by_duration": by_dur,
        "wall_per_sim_second": per_s,
        f"wall_s_by_physics_rate_{d:g}s": by_rate,
        "wall_per_physics_step_s": per_step,
        "linearity_duration_max_over_min": max(per_s) / min(per_s),
    }


def bench_codec(q: bool) -> dict:
    """pymavlink encode (msg + pack) and decode (parse_buffer) per message we send."""
    from pymavlink.dialects.v20 import common as mavlink2

    class _Sink:
        def write(self, b):
            pass

    tx = mavlink2.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    rx = mavlink2.MAVLink(_Sink())
    rx.robust_parsing = True
    q4 = [1.0, 0.0, 0.0, 0.0]
    builders = {
        "HEARTBEAT": lambda: tx.heartbeat_encode(2, 12, 129, 0x60000, 4),
        "ODOMETRY": lambda: tx.odometry_encode(
            123456,
            1,
            12,
            1.0,
            2.0,
            -3.0,
            q4,
            0.1,
            0.2,
            0.3,
            0.01,
            0.02,
            0.03,
            [float("nan")] * 21,
            [float("nan")] * 21,
        ),
        "SET_ATTITUDE_TARGET": lambda: tx.set_attitude_target_encode(
            1000, 1, 1, 0x07, q4, 0, 0, 0, 0.34
        ),
        "HIL_ACTUATOR_CONTROLS": lambda: tx.hil_actuator_controls_encode(
            123456, [0.5] * 4 + [0.0] * 12, 129, 0
        ),
        "SET_ACTUATOR_CONTROL_TARGET": lambda: tx.set_actuator_control_target_encode(
            123456, 0, 1, 1, [0.0, 0.1, 0.0, 0.34, 0, 0, 0, 0]
        ),
        "ACTUATOR_OUTPUT_STATUS": lambda: tx.actuator_output_status_encode(
            123456, 0xF, [520.0] * 4 + [0.0] * 28
        ),
        "TIMESYNC": lambda: tx.timesync_encode(0, 123456789),
    }
    out = {}
    inner = 200 if q else 2000
    for name, build in builders.items():
        frame = build().pack(tx)
        r = alternate(
            {"encode": lambda b=build: b().pack(tx), "decode": lambda f=frame: rx.parse_buffer(f)},
            repeats=5 if q else 11,
            inner=inner,
        )
        out[name] = {"encode_us": r["encode"], "decode_us": r["decode"], "bytes": len(frame)}
    try:
        import fastcrc  # noqa: F401

        out["fastcrc"] = True
    except ImportError:
        out["fastcrc"] = False
    return out


_ECHO = r"""
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
while True:
    data, addr = s.recvfrom(2048)
    if data == b"quit": break
    s.sendto(data, addr)
"""

_RESPONDER = r"""
import os, socket, sys
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as m
from offboard.controllers import VehicleState, load_controller_params, make_controller
from offboard.reference import make_trajectory
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.rotations import euler_from_quat
from quadcore.scenario import load_scenario
class W:
    def write(self, b): pass
veh = load_config(sys.argv[1], VehicleParams)
ctrl = make_controller(veh, load_controller_params("configs/controller/ibs_cf.yaml"))
ref = make_trajectory(load_scenario(sys.argv[2]).reference)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
rx, tx = m.MAVLink(W()), m.MAVLink(W(), srcSystem=255, srcComponent=190)
while True:
    data, addr = s.recvfrom(2048)
    if data == b"quit": break
    for msg in rx.parse_buffer(data) or []:
        # NED/FRD -> ENU/FLU (the attitude conversion is skipped: the cost is what counts)
        att = euler_from_quat(tuple(msg.q))
        x = VehicleState((msg.y, msg.x, -msg.z), (msg.vy, msg.vx, -msg.vz), att,
                         (msg.rollspeed, -msg.pitchspeed, -msg.yawspeed))
        out = ctrl.step(x, ref.sample(msg.time_usec * 1e-6), 0.004)
        sp = tx.set_attitude_target_encode(msg.time_usec // 1000, 1, 1, 0x07, [1, 0, 0, 0], 0, 0, 0,
                                           out.U[0] / 64.8)
        s.sendto(sp.pack(tx), addr)
"""


def _spawn(script: str, *args: str) -> tuple[subprocess.Popen, int]:
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    proc = subprocess.Popen(
        [sys.executable, "-c", script, *args], stdout=subprocess.PIPE, text=True, env=env
    )
    port = int(proc.stdout.readline())
    return proc, port


def bench_udp(q: bool) -> dict:
    """Raw UDP loopback round trip between two processes (the floor), and the
    state -> command exchange: ODOMETRY out, a process running IBS-CF answers
    with SET_ATTITUDE_TARGET (pymavlink both ends), measured at the sender."""
    from pymavlink.dialects.v20 import common as mavlink2

    class _Sink:
        def write(self, b):
            pass

    echo, p_echo = _spawn(_ECHO)
    resp, p_resp = _spawn(_RESPONDER, VEHICLE_FILE, SCENARIO_FILE)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    tx = mavlink2.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    rx = mavlink2.MAVLink(_Sink())
    n = 400 if q else 4000
    payload = b"x" * 64
    raw, e2e = [], []
    try:
        for k in range(n):  # alternate the two exchanges
            t0 = time.perf_counter()
            sock.sendto(payload, ("127.0.0.1", p_echo))
            sock.recvfrom(2048)
            raw.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            msg = tx.odometry_encode(
                k * 4000,
                1,
                12,
                1.0,
                2.0,
                -3.0,
                [1, 0, 0, 0],
                0,
                0,
                0,
                0,
                0,
                0,
                [float("nan")] * 21,
                [float("nan")] * 21,
            )
            sock.sendto(msg.pack(tx), ("127.0.0.1", p_resp))
            data, _ = sock.recvfrom(2048)
            rx.parse_buffer(data)
            e2e.append(time.perf_counter() - t0)
    finally:
        for p, port in ((echo, p_echo), (resp, p_resp)):
            sock.sendto(b"quit", ("127.0.0.1", port))
            p.wait(timeout=5)
    pct = lambda v, x: float(np.percentile(v, x))  # noqa: E731
    r = {
        "raw_udp_rtt_us": {**summary(raw, 1e6), "p99": pct(raw, 99) * 1e6},
        "state_to_command_rtt_us": {**summary(e2e, 1e6), "p99": pct(e2e, 99) * 1e6},
    }
    r["ratio state_to_command / raw_udp"] = (
        r["state_to_command_rtt_us"]["median"] / r["raw_udp_rtt_us"]["median"]
    )
    return r


def bench_rotorpy(q: bool) -> dict:
    """Plant-only real-time factor at 1 kHz physics: ours vs RotorPy's Multirotor
    (its own adaptive solve_ivp integrator), alternating, hover commands."""
    try:
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return {"available": False, "note": "rotorpy not installed (pip install rotorpy)"}
    dt, sim_s = 1e-3, (0.2 if q else 2.0)
    n = round(sim_s / dt)
    rp = Multirotor(quad_params, aero=False)
    w_h = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    rp_state = {
        "x": np.zeros(3),
        "v": np.zeros(3),
        "q": np.array([0, 0, 0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, w_h),
    }
    ctrl = {"cmd_motor_speeds": np.full(4, w_h)}
    vehicle = load_config(VEHICLE_FILE, VehicleParams)
    plant = QuadrotorPlant(vehicle)
    wh = [vehicle.hover_rotor_speed_rad_s] * 4

    def ours():
        x = plant.hover_state()
        for _ in range(n):
            x = plant.step(x, wh, dt)

    def theirs():
        s = dict(rp_state)
        for _ in range(n):
            s = rp.step(s, ctrl, dt)

    r = alternate({"ours": ours, "rotorpy": theirs}, repeats=3 if q else 5, inner=1)
    # alternate() reports microseconds per call; one call simulates sim_s
    rtf_ours = sim_s / (r["ours"]["median"] * 1e-6)
    rtf_rp = sim_s / (r["rotorpy"]["median"] * 1e-6)
    return {
        "available": True,
        "simulated_s_per_repeat": sim_s,
        "rtf_ours": rtf_ours,
        "rtf_rotorpy": rtf_rp,
        "ratio ours / rotorpy": rtf_ours / rtf_rp,
    }


def bench_lateness(q: bool) -> dict:
    """Wake-up lateness of the offboard scheduler (TickScheduler + WallClock,
    timer slack 1 ns) at 250, 500, 1000 Hz, against a bare time.sleep loop on
    the same absolute deadlines with the kernel's default 50 us slack,
    alternating per rate."""
    from offboard.timing.clock import WallClock
    from offboard.timing.scheduler import TickScheduler
    from quadcore.io.realtime import set_timer_slack

    seconds = 1.0 if q else 5.0
    out = {}

    def project(rate):
        set_timer_slack(1)
        clock, lat = WallClock(), []
        sched = TickScheduler(1.0 / rate, clock.now_s() + 0.01)
        end = sched.t0_s + seconds
        while True:
            _k, deadline = sched.next_tick(clock.now_s())
            if deadline > end:
                break
            clock.sleep_until(deadline)
            lat.append(clock.now_s() - deadline)
        return lat, sched.overruns

    def bare(rate):
        set_timer_slack(50_000)
        lat, t0, k = [], time.monotonic() + 0.01, 0
        while k < seconds * rate:
            d = t0 + k / rate
            dt = d - time.monotonic()
            if dt > 0:
                time.sleep(dt)
            lat.append(time.monotonic() - d)
            k += 1
        return lat, 0

    for rate in (250, 500, 1000):
        ours, over = project(rate)
        base, _ = bare(rate)
        pct = lambda v, x: float(np.percentile(v, x)) * 1e6  # noqa: E731
        out[f"{rate}Hz"] = {
            "scheduler_lateness_us": {
                "p50": pct(ours, 50),
                "p99": pct(ours, 99),
                "max": max(ours) * 1e6,
            },
            "bare_sleep_lateness_us": {
                "p50": pct(base, 50),
                "p99": pct(base, 99),
                "max": max(base) * 1e6,
            },
            "overruns": over,
            "ratio p99 scheduler / bare": pct(ours, 99) / pct(base, 99),
        }
    set_timer_slack(50_000)
    out["target"] = "tick lateness p99 <= 1 ms"
    return out


def bench_vehicle(q: bool) -> dict:
    """The sim_bridge process: CPU share and physics lateness in real time (1 kHz
    physics, ODOMETRY at 250 Hz, default streams), and the lockstep real-time
    factor driven by a minimal 250 Hz client (tools/lockstep_client.py)."""
    from tools.bench_sim_bridge import bench_lockstep, bench_realtime

    steps = 1250 if q else 5000
    out = {"realtime": bench_realtime(5.0 if q else 20.0)}
    out["lockstep_default_streams"] = bench_lockstep(steps, False)
    out["lockstep_odometry_only"] = bench_lockstep(steps, True)
    out["targets"] = (
        "CPU <= 40 % of a core, physics lateness p99 <= 1 ms, lockstep >= 10x real time"
    )
    return out


def bench_offboard(q: bool) -> dict:
    """Whole ``offboard`` runs against the bundled vehicle (IBS-CF, motors level):
    real time at 250 and 500 Hz and lockstep at 250 Hz, flight phase only. Quick
    mode flies 5 s of the paper scenario instead of 20 s."""
    import dataclasses
    import tempfile

    import yaml

    from quadcore.config import to_dict
    from tools.bench_offboard import CASES, run_case

    sc = load_scenario(SCENARIO_FILE)
    dur = 5.0 if q else sc.duration_s
    out: dict = {"flight_s": dur}
    with tempfile.TemporaryDirectory() as d:
        scen = Path(d) / "scenario.yaml"
        scen.write_text(yaml.safe_dump(to_dict(dataclasses.replace(sc, duration_s=dur))))
        for name, extra in CASES.items():
            s = run_case([*extra, "--scenario", str(scen)], "ibs_cf", "motors")
            t = s["timing_flight"]
            out[name] = {
                "achieved_rate_hz": t["achieved_rate_hz"],
                "rate_error_pct": 100 * (t["achieved_rate_hz"] / t["target_rate_hz"] - 1),
                "lateness_ms": {
                    "p50": t["lateness_p50_ms"],
                    "p99": t["lateness_p99_ms"],
                    "max": t["lateness_max_ms"],
                },
                "overruns": t["overruns"],
                "controller_plus_io_us": {"p50": t["compute_p50_us"], "p99": t["compute_p99_us"]},
                "state_age_p50_ms": t["state_age_p50_ms"],
                "e2e_latency_ms": {"p50": t["e2e_latency_p50_ms"], "p99": t["e2e_latency_p99_ms"]},
                "flight_wall_s": s["flight_wall_s"],
                "tracking_rmse_m": s["tracking_rmse_m"],
            }
    lk = out["lockstep_250hz"]
    lk["real_time_factor"] = dur / lk["flight_wall_s"]
    lk["paper_20s_equivalent_wall_s"] = 20.0 / lk["real_time_factor"]
    out["targets"] = (
        "250 Hz: rate within 0.2 %, lateness p99 <= 1 ms, controller+I/O <= 200 us, "
        "e2e p50 <= 0.5 ms; lockstep 20 s scenario <= 2.5 s"
    )
    return out


def comparisons(sections: dict) -> dict:
    """Ratios between sections measured in this same run."""
    out = {}
    udp, cl, off, veh = (sections.get(k, {}) for k in ("udp", "closed_loop", "offboard", "vehicle"))
    if "raw_udp_rtt_us" in udp and "realtime_250hz" in off:
        e2e_us = off["realtime_250hz"]["e2e_latency_ms"]["p50"] * 1e3
        out["offboard e2e p50 / raw UDP RTT p50"] = e2e_us / udp["raw_udp_rtt_us"]["median"]
    if "rtf_physics_1000Hz" in cl and "lockstep_250hz" in off:
        out["MAVLink lockstep RTF / in-process RTF (1 kHz)"] = (
            off["lockstep_250hz"]["real_time_factor"] / cl["rtf_physics_1000Hz"]["median"]
        )
    if "rtf_physics_1000Hz" in cl and "lockstep_default_streams" in veh:
        out["vehicle lockstep RTF (minimal client) / in-process RTF"] = (
            veh["lockstep_default_streams"]["real_time_factor"] / cl["rtf_physics_1000Hz"]["median"]
        )
    return out


SECTIONS: dict[str, Callable[[bool], dict]] = {
    "controller": bench_controller,
    "plant": bench_plant,
    "closed_loop": bench_closed_loop,
    "growth": bench_growth,
    "codec": bench_codec,
    "udp": bench_udp,
    "lateness": bench_lateness,
    "rotorpy": bench_rotorpy,
    "vehicle": bench_vehicle,
    "offboard": bench_offboard,
}


# ------------------------------------------------------------------- report
def render(results: dict) -> str:
    """The results as an indented table; units are in the key names."""
    lines = []
    for name, r in results["sections"].items():
        lines.append(f"== {name}")
        if "error" in r:
            lines.append(f"  not measured: {r['error']}")
        _render(r, lines, "  ")
    return "\n".join(lines)


def _render(r: dict, lines: list[str], ind: str) -> None:
    for k, v in r.items():
        if isinstance(v, dict) and "median" in v:
            extra = f"  p99 {v['p99']:.4g}" if "p99" in v else ""
            lines.append(
                f"{ind}{k:36s} {v['median']:10.4g}  [{v['p25']:.4g}..{v['p75']:.4g}]{extra}"
            )
        elif isinstance(v, dict):
            lines.append(f"{ind}{k}:")
            _render(v, lines, ind + "  ")
        elif isinstance(v, float):
            lines.append(f"{ind}{k:36s} {v:10.4g}")
        elif isinstance(v, list):
            lines.append(f"{ind}{k:36s} " + ", ".join(f"{x:.4g}" for x in v))
        else:
            lines.append(f"{ind}{k:36s} {v}")


def performance_doc(results: dict, table: str) -> str:
    """docs/performance.md from one run: the machine, the command, the table,
    and the targets of the issues with the measured figure beside each."""
    m = results["machine"]
    sec = results["sections"]
    mode = results["mode"]
    cmd = (
        "python -m tools.bench"
        + (" --full" if mode == "full" else "")
        + " --doc docs/performance.md"
    )

    def get(*path):
        d = sec
        for k in path:
            if not isinstance(d, dict) or k not in d:
                return None
            d = d[k]
        return d

    rows = []

    def target(what, goal, value, ok):
        shown = "not measured" if value is None else value
        verdict = "" if value is None else ("met" if ok else "**not met**")
        rows.append(f"| {what} | {goal} | {shown} | {verdict} |")

    v = get("controller", "per_call_us", "ibs_cf_step", "median")
    target("IBS-CF controller step (whole cascade)", "<= 25 us", v and f"{v:.1f} us", v and v <= 25)
    v = get("plant", "per_call_us", "plant_rk4_step", "median")
    target("plant step (rigid body RK4 + 4 rotors)", "<= 70 us", v and f"{v:.1f} us", v and v <= 70)
    v = get("closed_loop", "paper_scenario_20s_wall_s", "median")
    target("20 s paper scenario in process", "<= 1.5 s", v and f"{v:.2f} s", v and v <= 1.5)
    v = get("vehicle", "realtime", "cpu_share_of_one_core")
    target(
        "vehicle real time: CPU share",
        "<= 40 % of a core",
        v and f"{100 * v:.0f} %",
        v and v <= 0.4,
    )
    v = get("vehicle", "realtime", "physics_lateness_p99_ms")
    target("vehicle real time: physics lateness p99", "<= 1 ms", v and f"{v:.2f} ms", v and v <= 1)
    v = get("vehicle", "lockstep_default_streams", "real_time_factor")
    target(
        "vehicle lockstep, minimal 250 Hz client",
        ">= 10x real time",
        v and f"{v:.1f}x",
        v and v >= 10,
    )
    o = get("offboard", "realtime_250hz")
    if o:
        target(
            "offboard 250 Hz: achieved rate",
            "within 0.2 %",
            f"{o['rate_error_pct']:+.3f} %",
            abs(o["rate_error_pct"]) <= 0.2,
        )
        target(
            "offboard 250 Hz: tick lateness p99",
            "<= 1 ms",
            f"{o['lateness_ms']['p99']:.2f} ms",
            o["lateness_ms"]["p99"] <= 1,
        )
        target(
            "offboard 250 Hz: controller + I/O per tick (p50)",
            "<= 200 us",
            f"{o['controller_plus_io_us']['p50']:.0f} us",
            o["controller_plus_io_us"]["p50"] <= 200,
        )
        target(
            "offboard 250 Hz: end-to-end latency p50",
            "<= 0.5 ms",
            f"{o['e2e_latency_ms']['p50']:.2f} ms",
            o["e2e_latency_ms"]["p50"] <= 0.5,
        )
    v = get("offboard", "lockstep_250hz", "paper_20s_equivalent_wall_s")
    target(
        "offboard lockstep: 20 s paper scenario at 250 Hz",
        "<= 2.5 s",
        v and f"{v:.2f} s",
        v and v <= 2.5,
    )
    return "\n".join(
        [
            "# Performance",
            "",
            f"Latest {mode}-mode run of the project's one benchmark command, on "
            f"{m['cpus']} CPUs, {m['platform']}, Python {m['python']}, numpy {m['numpy']}, "
            f"{m['date_utc']} UTC. Reproduce with:",
            "",
            "```sh",
            cmd,
            "```",
            "",
            "Every figure is a median over repeats with p25..p75 in brackets; every",
            "comparison is a ratio of two things measured in the same run, alternating.",
            "Absolute figures move with the machine's load (this is a shared 2-core VM);",
            "the ratios hold. Not part of the tests' pass/fail.",
            "",
            "## Targets of the issues",
            "",
            "| what | target | measured | |",
            "|---|---|---|---|",
            *rows,
            "",
            "## How cost grows",
            "",
            "Wall time grows linearly with the simulated duration (section `growth`:",
            "wall time per simulated second stays within "
            f"{100 * ((get('growth', 'linearity_duration_max_over_min') or 1) - 1):.0f} % from the",
            "shortest to the longest run). Against the physics rate it grows less than",
            "linearly: the wall time per physics step falls as the rate rises, because",
            "the controller runs at a fixed 250 Hz and its cost per simulated second is",
            "shared by more physics steps; at high rates the per-step cost tends to",
            "that of the plant step alone.",
            "",
            "## Where the time goes",
            "",
            "- Lockstep (vehicle with a minimal client, and offboard): the two processes",
            "  alternate, so one control period costs the vehicle's work (4 physics",
            "  steps with the flight-controller loops, about 30 us each; pymavlink",
            "  encoding of ACTUATOR_OUTPUT_STATUS and ODOMETRY; decoding the setpoint)",
            "  plus the client's (decoding both, the controller, encoding, the send)",
            "  plus two loopback hops. Logs are written while waiting for the other",
            "  side. With each process pinned to a CPU of its own (offboard's",
            "  `bundled.separate_cpus`, the bench's minimal client likewise) both poll",
            "  0.5 ms for the other's message instead of sleeping: a sleeping process",
            "  takes about 20 us to wake on this VM. Without separate CPUs both lockstep",
            "  figures are about 10 % slower.",
            "- End-to-end latency is estimated by offboard as state age + send time +",
            "  half the best TIMESYNC round trip, i.e. up to the vehicle's link input.",
            "  The vehicle serves its socket as datagrams arrive (TIMESYNC answers do",
            "  not wait for a physics step), and separate CPUs keep the woken vehicle off",
            "  offboard's CPU (otherwise offboard's send returns only after the vehicle",
            "  has handled the setpoint, and the estimate grows to about 0.6 ms). A",
            "  motors (or thrust_torque) setpoint is in effect from its arrival: the",
            "  vehicle splits the physics step under way there (sim_bridge's",
            "  `setpoint_apply_delay_*` is 0), so the estimate is the whole way from",
            "  state sample to application; rates and attitude setpoints wait for the",
            "  next 1 kHz step (about 0.6 ms more), as for PX4's control loop.",
            "",
            "## The whole table",
            "",
            "```",
            table,
            "```",
            "",
        ]
    )


def machine() -> dict:
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--full", action="store_true", help="full mode (more repeats, longer runs)")
    ap.add_argument(
        "--only", default="", help=f"comma-separated sections of: {', '.join(SECTIONS)}"
    )
    ap.add_argument("--out", default="runs/bench", help="folder for bench.json")
    ap.add_argument(
        "--doc", metavar="FILE", help="also write the Markdown report (docs/performance.md)"
    )
    args = ap.parse_args(argv)
    names = [s for s in args.only.split(",") if s] or list(SECTIONS)
    unknown = [s for s in names if s not in SECTIONS]
    if unknown:
        print(
            f"bench: unknown section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}",
            file=sys.stderr,
        )
        return 2
    quick = not args.full
    results = {"mode": "quick" if quick else "full", "machine": machine(), "sections": {}}
    for name in names:
        t0 = time.perf_counter()
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        try:
            results["sections"][name] = SECTIONS[name](quick)
        except Exception as exc:  # a section that cannot run says so in the table
            results["sections"][name] = {"error": f"{type(exc).__name__}: {exc}"}
        results["sections"][name]["section_wall_s"] = time.perf_counter() - t0
    results["comparisons"] = comparisons(results["sections"])
    table = render(results)
    if results["comparisons"]:
        lines = ["== comparisons (same run)"]
        _render(results["comparisons"], lines, "  ")
        table += "\n" + "\n".join(lines)
    print(table)
    if args.doc:
        Path(args.doc).write_text(performance_doc(results, table))
        print(f"written {args.doc}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(results, indent=2, default=str))
    print(f"\nwritten {out / 'bench.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
