"""Seeded fuzzing of offboard's receive path, in process (sans-I/O).

``run_inprocess_fuzz(seed, n_frames)`` runs the real :class:`offboard.app.OffboardApp`
(codec, telemetry decoding, session state machine, scheduler tick, controller,
setpoint encoder) on a fake clock and an in-memory transport against a scripted
vehicle that flies perfectly (its state is the reference) and answers commands,
parameters and TIMESYNC like PX4. Between the vehicle's datagrams it injects
``n_frames`` hostile datagrams:

- the shared generator (``tools.fuzz_mavlink.generate_labelled``): garbage,
  truncated, oversized, bit-flipped, mutated-valid, random-payload, MAVLink 1,
  junk-signed and multi-frame datagrams, both from a stranger (sysid 66) and
  impersonating the vehicle (sysid 1 / compid 1, its telemetry types);
- :func:`mutated_telemetry`: valid frames from 1/1 of exactly the messages
  offboard parses (ODOMETRY, ACTUATOR_OUTPUT_STATUS, ESC_TELEMETRY_1_TO_4,
  HEARTBEAT, COMMAND_ACK, TIMESYNC, PARAM_VALUE, EXTENDED_SYS_STATE,
  STATUSTEXT), near-nominal values with one to three fields made extreme
  (NaN, +-inf, +-FLT_MAX, beyond the plausibility bounds, non-unit
  quaternions, unknown frames, times far behind / ahead / at the limits).

Checked after every step (a failure is recorded with the frame that caused it):
no exception escapes; the state estimate (``app.session.latest``) and the controller
output are finite; every setpoint that reaches the vehicle is finite and in
range; session phases only move along the declared table
(:data:`offboard.link.phases.TRANSITIONS`, from the recorded transitions); before the safe
phases there is no exit code, after DONE there is a documented one and a reason;
an episode ends within a bounded fake time. A session that a hostile frame
ended (e.g. a forged HEARTBEAT showing Hold: exit 5) starts a new episode; exit
codes are tallied. With ``signing=True`` the app and the vehicle sign, and no
injected frame may be accepted: every episode must complete the flight (exit 0).

``python -m tools.fuzz_offboard --frames 100000 [--seed 1] [--signing]`` prints
the JSON summary (the long run; the test suite runs a short one).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import random
import sys
import time
import traceback
from collections import Counter

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from offboard.app import OffboardApp
from offboard.config import load_offboard_config, replace_nested
from offboard.link.codec import MavCodec
from offboard.link.phases import ENDING_PHASES, TRANSITIONS, ExitCode, Phase
from offboard.link.transport import memory_pair
from offboard.timing.clock import FakeClock
from quadcore.rotations import enu_to_ned
from tools.fuzz_mavlink import F32_MAX, VEHICLE_TELEMETRY, generate_labelled

M = mavlink2
UNIX_T0 = 1.8e9
KEY = bytes(range(7, 39))

# the phases before the safe ones: no exit code may be set in them
BEFORE_END = frozenset(Phase) - ENDING_PHASES - {Phase.DONE}
PX4_OFFBOARD_MODE = 6 << 16

EXTREMES = (math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, 1e7, -1e7, 1e-45, -0.0)


# ---------------------------------------------------------------- mutations
def mutated_telemetry(rng: random.Random, mav: M.MAVLink, now_usec: int) -> bytes:
    """One valid (CRC-correct) frame from ``mav`` (1/1) of a message offboard
    parses, with some fields extreme; times relative to the vehicle's ``now_usec``."""

    def f(nominal: float) -> float:
        return rng.choice(EXTREMES) if rng.random() < 0.35 else nominal

    def t_us() -> int:
        return rng.choice((
            now_usec, now_usec + 1, max(0, now_usec - 1), max(0, now_usec - 2_000_000),
            now_usec + 10**9, 0, 2**64 - 1, rng.randrange(2**64),
        ))  # fmt: skip

    kind = rng.choices(
        ("odometry", "actuator", "esc", "heartbeat", "ack", "timesync", "param", "ext", "text"),
        (30, 12, 5, 4, 10, 10, 10, 5, 8),
    )[0]
    if kind == "odometry":
        # 0..3 of the 13 numbers extreme (the others nominal), so that frames
        # pass the early checks and reach the later ones
        v = [0.0, 0.0, -2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        for i in rng.sample(range(13), rng.choice((0, 1, 1, 2, 3))):
            v[i] = rng.choice((*EXTREMES, 1e5, -1e5, 999.0, 0.5, 2.0))
        if rng.random() < 0.05:
            v[3:7] = [0.0, 0.0, 0.0, 0.0]
        msg = M.MAVLink_odometry_message(
            t_us(), rng.choice((1, 1, 1, 1, 0, 12, 255)), rng.choice((12, 12, 1, 1, 0, 255)),
            *v[:3], v[3:7], *v[7:], [math.nan] * 21, [math.nan] * 21, 0, 0, 0,
        )  # fmt: skip
    elif kind == "actuator":
        msg = M.MAVLink_actuator_output_status_message(
            t_us(), 0b1111, [f(5000.0) for _ in range(4)] + [0.0] * 28
        )
    elif kind == "esc":
        msg = M.MAVLink_esc_telemetry_1_to_4_message(
            [0] * 4, [0] * 4, [0] * 4, [rng.randrange(65536) for _ in range(4)], [0] * 4,
            [0] * 4,
        )  # fmt: skip
    elif kind == "heartbeat":
        msg = M.MAVLink_heartbeat_message(
            rng.choice((2, 6, rng.randrange(256))), rng.choice((12, 3, 8, rng.randrange(256))),
            rng.randrange(256), rng.choice((PX4_OFFBOARD_MODE, 0x03040000, rng.randrange(2**32))),
            rng.randrange(256), 3,
        )  # fmt: skip
    elif kind == "ack":
        msg = M.MAVLink_command_ack_message(
            rng.choice((176, 400, 511, 512, rng.randrange(65536))), rng.randrange(256),
            rng.randrange(256), rng.randrange(-(2**31), 2**31), 245, 191,
        )  # fmt: skip
    elif kind == "timesync":
        big = rng.choice((0, 1, -1, 2**63 - 1, -(2**63), rng.randrange(-(2**63), 2**63)))
        msg = M.MAVLink_timesync_message(rng.choice((0, big)), big)
    elif kind == "param":
        pid = rng.choice((b"MPC_THR_HOVER", b"MOT_THST_HOVER", b"\xff\xfeX", b""))
        msg = M.MAVLink_param_value_message(
            pid, rng.choice((*EXTREMES, 0.0, 1.0, 0.34, -0.34)), rng.randrange(256),
            rng.randrange(65536), rng.randrange(65536),
        )  # fmt: skip
    elif kind == "ext":
        msg = M.MAVLink_extended_sys_state_message(rng.randrange(256), rng.randrange(256))
    else:
        text = bytes(rng.randrange(256) for _ in range(rng.randrange(51)))
        msg = M.MAVLink_statustext_message(rng.randrange(256), text, 0, 0)
    return bytes(msg.pack(mav))


# ---------------------------------------------------------------- scripted vehicle
class PerfectVehicle:
    """PX4-like, armed in OFFBOARD at the reference start; its state is the
    reference of the app's current flight time (perfect tracking)."""

    def __init__(self, app: OffboardApp, key: bytes | None, unix_time_s: float) -> None:
        self.app = app
        self.codec = MavCodec(1, 1, key, unix_time_s)
        self.armed, self.mode = True, PX4_OFFBOARD_MODE
        self.landed = 2
        self.setpoints = 0
        self.bad_setpoints: list[str] = []
        self.t_land: float | None = None

    def frame(self, msg) -> bytes:
        return self.codec.encode(msg)

    def heartbeat(self) -> bytes:
        base = 1 | (128 if self.armed else 0)
        return self.frame(self.codec.mav.heartbeat_encode(2, 12, base, self.mode, 4))

    def telemetry(self, t: float, k: int) -> list[bytes]:
        sess = self.app.session
        k0 = sess.fly_start_tick
        t_s = 0.0 if k0 is None else max(0.0, (k - k0) * sess.period_s)
        ref = sess.trajectory.sample(min(t_s, sess.duration_s))
        ned = enu_to_ned(ref.pos_enu)
        vel = enu_to_ned(ref.vel_enu) if k0 is not None else (0.0, 0.0, 0.0)
        c, s_ = math.cos(-ref.yaw_rad / 2 + math.pi / 4), math.sin(-ref.yaw_rad / 2 + math.pi / 4)
        us = int(round(t * 1e6))
        mav = self.codec.mav
        out = [
            mav.odometry_encode(
                us,
                1,
                1,
                *ned,
                [c, 0.0, 0.0, s_],
                *vel,
                0.0,
                0.0,
                0.0,
                [math.nan] * 21,
                [math.nan] * 21,
                0,
                0,
                0,
            ),  # fmt: skip
            mav.actuator_output_status_encode(us, 0b1111, [5000.0] * 4 + [0.0] * 28),
        ]
        frames = [self.frame(m) for m in out]
        if k % 250 == 0:
            frames.append(self.heartbeat())
        if k % 50 == 0:
            landed = 1 if self.t_land is not None and t - self.t_land > 0.3 else 2
            frames.append(self.frame(mav.extended_sys_state_encode(0, landed)))
        return frames

    def handle(self, data: bytes, t: float) -> list[bytes]:
        out = []
        for m in self.codec.decode(data):
            kind = m.get_type()
            mav = self.codec.mav
            if kind == "COMMAND_LONG":
                if m.command == 400:
                    self.armed = m.param1 == 1.0
                elif m.command == 176:
                    main, sub = (int(x) if math.isfinite(x) else 0 for x in (m.param2, m.param3))
                    self.mode = (main << 16) | (sub << 24)
                    if self.mode == 0x06040000:
                        self.t_land = t
                out.append(self.frame(mav.command_ack_encode(m.command, 0, 0, 0, 245, 191)))
                out.append(self.heartbeat())
            elif kind == "PARAM_REQUEST_READ":
                out.append(self.frame(mav.param_value_encode(b"MPC_THR_HOVER", 0.34, 9, 1, 0)))
            elif kind == "TIMESYNC" and m.tc1 == 0:
                out.append(self.frame(mav.timesync_encode(int(t * 1e9), m.ts1)))
            elif kind == "HIL_ACTUATOR_CONTROLS":
                self.setpoints += 1
                u = list(m.controls[:4])
                if not all(math.isfinite(x) and 0.0 <= x <= 1.0 for x in u):
                    self.bad_setpoints.append(f"HIL_ACTUATOR_CONTROLS {u}")
        return out


# ---------------------------------------------------------------- harness
def _finite(xs) -> bool:
    return all(math.isfinite(v) for v in xs)


def _check(app: OffboardApp, seen: int) -> tuple[str | None, int]:
    """The invariants after one step; ``seen``: transitions already checked."""
    s = app.session
    trs = s.transitions
    for i in range(seen, len(trs)):
        old, new = trs[i].old, trs[i].new
        if new not in TRANSITIONS[old] or (i and trs[i - 1].new is not old):
            return f"illegal phase edge {old.value} -> {new.value}", len(trs)
    latest = s.latest
    if latest is not None:
        st = latest.state
        vals = (*st.pos_enu, *st.vel_enu, *st.euler_rad, *st.omega_flu, st.rotor_speed_sum_rad_s)
        if not _finite(vals):
            return f"non-finite state estimate {latest}", len(trs)
    out = app.ticks.last_out
    if out is not None and not (_finite(out.U) and _finite(out.rotor_speeds_rad_s)):
        return f"non-finite controller output {out.U}", len(trs)
    if s.phase in BEFORE_END and s.exit_code is not None:
        return f"exit code {s.exit_code} set in phase {s.phase.value}", len(trs)
    if s.done and (not isinstance(s.exit_code, ExitCode) or not s.exit_reason):
        return f"DONE without a documented exit code / reason ({s.exit_code!r})", len(trs)
    return None, len(trs)


def _new_app(cfg, clock, signing: bool):
    app_end, veh_end = memory_pair()
    key = KEY if signing else None
    app = OffboardApp(cfg, clock, app_end, None, lambda: UNIX_T0 + clock.now_s(),
                      lambda *a, **k: None, key)  # fmt: skip
    vehicle = PerfectVehicle(app, key, UNIX_T0 + clock.now_s())
    return app, app_end, veh_end, vehicle


def _sources(seed: int, n: int, rng: random.Random):
    """The hostile datagrams: (label, bytes or a callable of the vehicle time)."""
    stranger = generate_labelled(seed, n)
    impostor = generate_labelled(seed + 1, n, 245, 191, message_types=VEHICLE_TELEMETRY,
                                 src_system=1, src_component=1)  # fmt: skip
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    for _ in range(n):
        r = rng.random()
        if r < 0.3:
            kind, data = next(stranger)
            yield f"gen66:{kind}", data
        elif r < 0.65:
            kind, data = next(impostor)
            yield f"gen1:{kind}", data
        else:
            yield "mutated", (lambda now_us, mav=mav: mutated_telemetry(rng, mav, now_us))


def run_inprocess_fuzz(
    seed: int = 1,
    n_frames: int = 20_000,
    frames_per_tick: int = 4,
    signing: bool = False,
    max_episode_s: float = 60.0,
) -> dict:
    cfg = load_offboard_config()
    cfg = replace_nested(cfg, "vehicle", "external")
    cfg = dataclasses.replace(cfg, log=dataclasses.replace(cfg.log, tlog=False, figures=False))
    rng = random.Random(seed)
    clock = FakeClock(0.0)
    app, app_end, veh_end, vehicle = _new_app(cfg, clock, signing)
    period = app.period_s
    t_episode0 = 0.0
    k = 0
    seen = 0
    episodes: Counter = Counter()
    kinds: Counter = Counter()
    failures: list[dict] = []
    flight_ticks = 0
    setpoints = 0
    signing_rejected = 0
    genuine = 0  # frames of the scripted vehicle in this episode
    wall0 = time.perf_counter()
    src = _sources(seed, n_frames, rng)
    injected = 0
    last_label = ""
    exhausted = False
    while not exhausted or not app.session.done:
        t = clock.now_s()
        # the vehicle's telemetry and answers, with hostile datagrams mixed in
        batch = vehicle.telemetry(t, k) if app.session.streaming or k % 25 == 0 else []
        for data in veh_end.recv_all():
            batch += vehicle.handle(data[0], t)
        genuine += len(batch)
        for _ in range(frames_per_tick if not exhausted else 0):
            try:
                label, item = next(src)
            except StopIteration:
                exhausted = True
                break
            data = item(int(round(t * 1e6))) if callable(item) else item
            batch.insert(rng.randrange(len(batch) + 1), data)
            kinds[label] += 1
            injected += 1
            last_label = label
        for data in batch:
            veh_end.send(data)
        try:
            app.pump.receive()  # the real-time loop's steps, on a fake clock
            app.pump.poll_session()
            if app.session.streaming:
                app.tick(k, t, t)
                if app.session.phase is Phase.FLY:
                    flight_ticks += 1
        except Exception:  # noqa: BLE001 - the finding
            failures.append({"t": t, "last": last_label, "error": traceback.format_exc()})
            break
        problem, seen = _check(app, seen)
        if problem is None and signing and app.codec.decoded > genuine:
            problem = f"{app.codec.decoded - genuine} injected frames accepted with signing on"
        if problem is None and vehicle.bad_setpoints:
            problem = vehicle.bad_setpoints[0]
        if problem is None and t - t_episode0 > max_episode_s:
            problem = f"episode not finished after {max_episode_s} s (phase {app.session.phase})"
        if problem is not None:
            failures.append({"t": t, "last": last_label, "error": problem})
            break
        k += 1
        clock.advance(period)
        if app.session.done:
            episodes[app.session.exit_code.name] += 1
            setpoints += vehicle.setpoints
            st = app.codec.statistics().get("signing")
            if st:
                signing_rejected += st["rejected"]
            if signing and app.session.exit_code is not ExitCode.OK:
                why = f"signed episode ended: {app.session.exit_reason}"
                failures.append({"t": t, "last": last_label, "error": why})
                break
            if exhausted:
                break
            app, app_end, veh_end, vehicle = _new_app(cfg, clock, signing)
            t_episode0, k, seen, genuine = clock.now_s(), 0, 0, 0
    if not app.session.done:
        episodes["unfinished_at_end"] += 1
    return {
        "ok": not failures,
        "seed": seed,
        "signing": signing,
        "frames": injected,
        "kinds": dict(kinds),
        "episodes": dict(episodes),
        "flight_ticks": flight_ticks,
        "setpoints_at_vehicle": setpoints + vehicle.setpoints,
        "signing_rejected": signing_rejected,
        "fake_time_s": clock.now_s(),
        "wall_s": time.perf_counter() - wall0,
        "failures": failures[:5],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fuzz_offboard", description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--per-tick", type=int, default=4)
    ap.add_argument("--signing", action="store_true")
    a = ap.parse_args(argv)
    r = run_inprocess_fuzz(a.seed, a.frames, a.per_tick, a.signing)
    print(json.dumps(r, indent=2))
    return 0 if r["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
