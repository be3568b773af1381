"""The in-process sections of ``python -m tools.bench`` (one run of each; the
command repeats the whole run in fresh processes): controller and plant steps
three ways (the project's fast path, plain Python, the numpy twin), the
in-process closed loop and how its cost grows, pymavlink's codec, UDP round
trips, wake-up lateness, and RotorPy as a peer.

Every comparison inside a section is of things measured in the same process,
alternating repeat by repeat, so it holds on a noisy shared machine.
"""

from __future__ import annotations

import math
import os
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Callable

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402

from offboard.controllers import VehicleState, load_controller_params, make_controller  # noqa: E402
from offboard.reference import make_trajectory  # noqa: E402
from quadcore.airframe import VehicleParams  # noqa: E402
from quadcore.config import load_config  # noqa: E402
from quadcore.scenario import load_scenario  # noqa: E402
from sim_bridge.dynamics.plant import QuadrotorPlant  # noqa: E402
from tools.bench_baselines import NumpyIBSCF, NumpyPlant  # noqa: E402
from tools.bench_plain import PlainIBSCF, PlainPlant  # noqa: E402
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
    """Per-step cost of replaying the paper flight (5000 steps; 1250 in quick mode)
    through IBS and IBS-CF (the project's fast path), the plain-Python IBS-CF
    (tools/bench_plain.py) and the numpy twin (tools/bench_baselines.py)."""
    vehicle = load_config(VEHICLE_FILE, VehicleParams)
    states, refs = flight_trace(5.0 if q else 20.0)
    pairs = list(zip(states, refs, strict=True))
    dt = 1 / 250
    params = {k: load_controller_params(f"configs/controller/{k}.yaml") for k in ("ibs", "ibs_cf")}

    def replay(kind):
        def run():
            c = make_controller(vehicle, params[kind])
            c.prepare(dt)
            for x, r in pairs:
                c.step(x, r, dt)

        return run

    def replay_twin(cls):
        def run():
            c = cls(vehicle, params["ibs_cf"], dt)
            for x, r in pairs:
                c.step(x.pos_enu, x.vel_enu, x.euler_rad, x.omega_flu, 0.0, r, dt)

        return run

    r = alternate(
        {
            "ibs_step": replay("ibs"),
            "ibs_cf_step": replay("ibs_cf"),
            "plain_ibs_cf_step": replay_twin(PlainIBSCF),
            "numpy_ibs_cf_step": replay_twin(NumpyIBSCF),
        },
        repeats=5 if q else 11,
        inner=1,
    )
    n = len(pairs)
    r = {k: {**v, **{s: v[s] / n for s in ("median", "p25", "p75")}} for k, v in r.items()}
    return {
        "per_call_us": r,
        "ibs_cf_step_after_sleep_us": _step_after_sleep(vehicle, params["ibs_cf"], pairs, q),
        "steps_per_replay": n,
        "ratios": {
            "plain_ibs_cf / ibs_cf": ratio(r["plain_ibs_cf_step"], r["ibs_cf_step"]),
            "numpy_ibs_cf / ibs_cf": ratio(r["numpy_ibs_cf_step"], r["ibs_cf_step"]),
            "numpy_ibs_cf / plain_ibs_cf": ratio(r["numpy_ibs_cf_step"], r["plain_ibs_cf_step"]),
        },
    }


def _step_after_sleep(vehicle, params, pairs, q: bool) -> dict:  # noqa: ANN001
    """The IBS-CF step as a real-time tick runs it: each call right after a sleep of
    most of a 250 Hz period (3.5 ms), so the CPU has idled and its caches have cooled
    meanwhile; per call, us (the replay above runs the calls back to back)."""
    c = make_controller(vehicle, params)
    c.prepare(1 / 250)
    samples, sleep_s = [], 0.0035
    for x, r in pairs[: 250 if q else 1000]:
        time.sleep(sleep_s)
        t0 = time.perf_counter()
        c.step(x, r, 1 / 250)
        samples.append(time.perf_counter() - t0)
    return {**summary(samples, 1e6), "sleep_ms": sleep_s * 1e3}


def bench_plant(q: bool) -> dict:
    """One 1 kHz RK4 plant step: the project's fast path, plain Python, numpy twin."""
    vehicle = load_config(VEHICLE_FILE, VehicleParams)
    plant, plain, twin = QuadrotorPlant(vehicle), PlainPlant(vehicle), NumpyPlant(vehicle)
    x = plant.hover_state((0.0, 0.0, 2.0))
    x[10:13] = [0.1, -0.2, 0.05]
    w, d = [520.0, 530.0, 525.0, 515.0], [0.0] * 6
    xn, wn, dn = np.array(x), np.array(w), np.zeros(6)
    fns = {
        "plant_rk4_step": lambda: plant.step(x, w, 1e-3),
        "plain_plant_rk4_step": lambda: plain.step(x, w, 1e-3, d),
        "numpy_plant_rk4_step": lambda: twin.step(xn, wn, 1e-3, dn),
    }
    r = alternate(fns, repeats=7 if q else 15, inner=300 if q else 2000)
    return {
        "per_call_us": r,
        "ratios": {
            "plain_plant / plant": ratio(r["plain_plant_rk4_step"], r["plant_rk4_step"]),
            "numpy_plant / plant": ratio(r["numpy_plant_rk4_step"], r["plant_rk4_step"]),
            "numpy_plant / plain_plant": ratio(
                r["numpy_plant_rk4_step"], r["plain_plant_rk4_step"]
            ),
        },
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
    return out


def bench_growth(q: bool) -> dict:
    """Wall time against simulated duration and physics rate (should be linear in
    the duration; per physics step it falls as the rate rises, the 250 Hz
    controller's cost being shared by more steps)."""
    durs = (2.5, 5.0, 10.0, 20.0) if q else (10.0, 20.0, 40.0, 80.0)
    by_dur = {f"{d:g}s": _closed_loop_wall_s(d, 1000.0) for d in durs}
    rates = (500.0, 1000.0, 2000.0, 4000.0)
    d = 2.5 if q else 10.0
    by_rate = {f"{r:g}Hz": _closed_loop_wall_s(d, r) for r in rates}
    per_s = {f"{x:g}s": by_dur[f"{x:g}s"] / x for x in durs}
    per_step = {f"{r:g}Hz": 1e6 * by_rate[f"{r:g}Hz"] / (d * r) for r in rates}
    return {
        "wall_s_by_duration": by_dur,
        "wall_per_sim_second_s": per_s,
        "duration_spread_pct": 100 * (max(per_s.values()) / min(per_s.values()) - 1),
        "physics_rate_run_s": d,
        "wall_s_by_physics_rate": by_rate,
        "wall_per_physics_step_us": per_step,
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
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        sock.close()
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
    """Plant-only cost per 1 kHz step, alternating: ours (RK4 with the exact ESC),
    RotorPy's Multirotor as shipped (``step``: scipy's adaptive solve_ivp, RK45 by
    default, on its own dynamics) and RotorPy's own dynamics
    (``Multirotor._s_dot_fn``, the function it hands solve_ivp) under fixed-step RK4
    at our step, i.e. equal integration work: 4 evaluations per step. The rotor
    commands wobble 1 % around hover (5 Hz, a phase per rotor), as in flight: at an
    exact hover, with nothing changing, solve_ivp's first-step guess is tiny and it
    takes several steps per period. The evaluations per shipped step are counted on
    a separate instance."""
    try:
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return {"available": False, "note": "rotorpy not installed (pip install -e '.[bench]')"}
    from importlib.metadata import version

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
    wobble = [
        [1 + 0.01 * math.sin(2 * math.pi * 5 * k * dt + i) for i in range(4)] for k in range(n)
    ]
    ctrls = [{"cmd_motor_speeds": w_h * np.array(f)} for f in wobble]
    vehicle = load_config(VEHICLE_FILE, VehicleParams)
    plant = QuadrotorPlant(vehicle)
    w_ours = [[vehicle.hover_rotor_speed_rad_s * c for c in f] for f in wobble]

    def ours():
        x = plant.hover_state()
        for w in w_ours:
            x = plant.step(x, w, dt)

    def shipped():
        s = dict(rp_state)
        for c in ctrls:
            s = rp.step(s, c, dt)

    def rk4_step(state: dict, ctrl: dict) -> dict:
        """One fixed RK4 step of RotorPy's dynamics, as its ``step`` does around
        solve_ivp (command clip, pack, integrate, unpack, renormalise)."""
        cmd = np.clip(rp.get_cmd_motor_speeds(state, ctrl), rp.rotor_speed_min, rp.rotor_speed_max)
        y = Multirotor._pack_state(state)
        f = rp._s_dot_fn
        k1 = f(0.0, y, cmd)
        k2 = f(dt / 2, y + dt / 2 * k1, cmd)
        k3 = f(dt / 2, y + dt / 2 * k2, cmd)
        k4 = f(dt, y + dt * k3, cmd)
        out = Multirotor._unpack_state(y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        out["q"] = out["q"] / np.linalg.norm(out["q"])
        return out

    def rk4():
        s = dict(rp_state)
        for c in ctrls:
            s = rk4_step(s, c)

    counter = Multirotor(quad_params, aero=False)
    evals = [0]
    rhs = counter._s_dot_fn

    def counting(t, s, c):
        evals[0] += 1
        return rhs(t, s, c)

    counter._s_dot_fn = counting
    s = dict(rp_state)
    for c in ctrls:
        s = counter.step(s, c, dt)
    r = alternate(
        {"ours": ours, "rotorpy_shipped": shipped, "rotorpy_rk4": rk4},
        repeats=3 if q else 5,
        inner=1,
    )
    # alternate() reports microseconds per call; one call simulates n steps
    per_step = {k: {**v, **{s: v[s] / n for s in ("median", "p25", "p75")}} for k, v in r.items()}
    return {
        "available": True,
        "rotorpy_version": version("rotorpy"),
        "steps_per_repeat": n,
        "per_step_us": per_step,
        "rhs_evaluations_per_step": {"ours": 4, "rotorpy_shipped": evals[0] / n, "rotorpy_rk4": 4},
        "real_time_factor": {k: dt / (1e-6 * v["median"]) for k, v in per_step.items()},
        "ratios": {
            "rotorpy_shipped / ours": ratio(per_step["rotorpy_shipped"], per_step["ours"]),
            "rotorpy_rk4 / ours (equal work)": ratio(per_step["rotorpy_rk4"], per_step["ours"]),
            "rotorpy_shipped / rotorpy_rk4": ratio(
                per_step["rotorpy_shipped"], per_step["rotorpy_rk4"]
            ),
        },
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
    out["beside_busy_processes"] = _lateness_beside_load(2.0 if q else 5.0)
    return out


BUSY = "while True: pass"


def _lateness_beside_load(seconds: float) -> dict:
    """offboard's wait (sleep to 0.2 ms before each 250 Hz deadline, then poll) with one
    busy process per CPU beside it, under the normal scheduler and under SCHED_FIFO at
    offboard's default priority (scheduler.fifo_priority), alternated twice; lateness
    in us. SCHED_FIFO needs root
    or CAP_SYS_NICE: where it is refused its row says so."""
    from offboard.timing.clock import WallClock
    from offboard.timing.scheduler import TickScheduler
    from quadcore.io.realtime import set_fifo_priority, set_normal_scheduling, set_timer_slack

    rate_hz, spin, priority = 250.0, 0.0002, 20

    def loop() -> list[float]:
        clock, lat = WallClock(), []
        sched = TickScheduler(1 / rate_hz, clock.now_s() + 0.01)
        end = sched.t0_s + seconds / 2
        while True:
            _k, deadline = sched.next_tick(clock.now_s())
            if deadline > end:
                return lat
            clock.sleep_until(deadline - spin)
            while clock.now_s() < deadline:
                pass
            lat.append(clock.now_s() - deadline)

    set_timer_slack(1)
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(os.cpu_count() or 2)]
    samples: dict[str, list[float]] = {"normal_scheduler": [], "sched_fifo": []}
    got = ""
    try:
        time.sleep(0.2)
        for _ in range(2):
            samples["normal_scheduler"] += loop()
            got = set_fifo_priority(priority)
            try:
                samples["sched_fifo"] += loop()
            finally:
                set_normal_scheduling()
    finally:
        for p in busy:
            p.kill()
            p.wait()
        set_timer_slack(50_000)
    out: dict = {"busy_processes": len(busy), "rate_hz": rate_hz, "spin_us": spin * 1e6,
                 "fifo_priority": priority, "sched_fifo_got": got}  # fmt: skip
    for name, lat in samples.items():
        out[name] = {
            "p50_us": float(np.percentile(lat, 50)) * 1e6,
            "p99_us": float(np.percentile(lat, 99)) * 1e6,
            "max_us": max(lat) * 1e6,
        }
    return out
