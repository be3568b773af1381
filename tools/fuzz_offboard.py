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
class _Draw:
    """The random field values of one mutated frame (times relative to ``now_usec``)."""

    def __init__(self, rng: random.Random, now_usec: int) -> None:
        self.rng, self.now = rng, now_usec

    def f(self, nominal: float) -> float:
        rng = self.rng
        return rng.choice(EXTREMES) if rng.random() < 0.35 else nominal

    def t_us(self) -> int:
        rng, now_usec = self.rng, self.now
        return rng.choice((
            now_usec, now_usec + 1, max(0, now_usec - 1), max(0, now_usec - 2_000_000),
            now_usec + 10**9, 0, 2**64 - 1, rng.randrange(2**64),
        ))  # fmt: skip


def _odometry(d: _Draw):  # noqa: ANN202 (pymavlink messages, one builder per kind)
    rng = d.rng
    # 0..3 of the 13 numbers extreme (the others nominal), so that frames pass the
    # early checks and reach the later ones
    v = [0.0, 0.0, -2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    for i in rng.sample(range(13), rng.choice((0, 1, 1, 2, 3))):
        v[i] = rng.choice((*EXTREMES, 1e5, -1e5, 999.0, 0.5, 2.0))
    if rng.random() < 0.05:
        v[3:7] = [0.0, 0.0, 0.0, 0.0]
    return M.MAVLink_odometry_message(
        d.t_us(), rng.choice((1, 1, 1, 1, 0, 12, 255)), rng.choice((12, 12, 1, 1, 0, 255)),
        *v[:3], v[3:7], *v[7:], [math.nan] * 21, [math.nan] * 21, 0, 0, 0,
    )  # fmt: skip


def _actuator(d: _Draw):  # noqa: ANN202
    return M.MAVLink_actuator_output_status_message(
        d.t_us(), 0b1111, [d.f(5000.0) for _ in range(4)] + [0.0] * 28
    )


def _esc(d: _Draw):  # noqa: ANN202
    return M.MAVLink_esc_telemetry_1_to_4_message(
        [0] * 4, [0] * 4, [0] * 4, [d.rng.randrange(65536) for _ in range(4)], [0] * 4, [0] * 4,
    )  # fmt: skip


def _heartbeat(d: _Draw):  # noqa: ANN202
    rng = d.rng
    return M.MAVLink_heartbeat_message(
        rng.choice((2, 6, rng.randrange(256))), rng.choice((12, 3, 8, rng.randrange(256))),
        rng.randrange(256), rng.choice((PX4_OFFBOARD_MODE, 0x03040000, rng.randrange(2**32))),
        rng.randrange(256), 3,
    )  # fmt: skip


def _ack(d: _Draw):  # noqa: ANN202
    rng = d.rng
    return M.MAVLink_command_ack_message(
        rng.choice((176, 400, 511, 512, rng.randrange(65536))), rng.randrange(256),
        rng.randrange(256), rng.randrange(-(2**31), 2**31), 245, 191,
    )  # fmt: skip


def _timesync(d: _Draw):  # noqa: ANN202
    rng = d.rng
    big = rng.choice((0, 1, -1, 2**63 - 1, -(2**63), rng.randrange(-(2**63), 2**63)))
    return M.MAVLink_timesync_message(rng.choice((0, big)), big)


def _param(d: _Draw):  # noqa: ANN202
    rng = d.rng
    pid = rng.choice((b"MPC_THR_HOVER", b"MOT_THST_HOVER", b"\xff\xfeX", b""))
    return M.MAVLink_param_value_message(
        pid, rng.choice((*EXTREMES, 0.0, 1.0, 0.34, -0.34)), rng.randrange(256),
        rng.randrange(65536), rng.randrange(65536),
    )  # fmt: skip


def _ext(d: _Draw):  # noqa: ANN202
    return M.MAVLink_extended_sys_state_message(d.rng.randrange(256), d.rng.randrange(256))


def _text(d: _Draw):  # noqa: ANN202
    rng = d.rng
    text = bytes(rng.randrange(256) for _ in range(rng.randrange(51)))
    return M.MAVLink_statustext_message(rng.randrange(256), text, 0, 0)


# kind: (builder, weight)
MUTATIONS = {
    "odometry": (_odometry, 30), "actuator": (_actuator, 12), "esc": (_esc, 5),
    "heartbeat": (_heartbeat, 4), "ack": (_ack, 10), "timesync": (_timesync, 10),
    "param": (_param, 10), "ext": (_ext, 5), "text": (_text, 8),
}  # fmt: skip


def mutated_telemetry(rng: random.Random, mav: M.MAVLink, now_usec: int) -> bytes:
    """One valid (CRC-correct) frame from ``mav`` (1/1) of a message offboard
    parses, with some fields extreme; times relative to the vehicle's ``now_usec``."""
    kind = rng.choices(tuple(MUTATIONS), tuple(w for _b, w in MUTATIONS.values()))[0]
    return bytes(MUTATIONS[kind][0](_Draw(rng, now_usec)).pack(mav))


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


class _FuzzRun:
    """One run: episodes of the app against the scripted vehicle, hostile datagrams
    mixed into the vehicle's own, the invariants checked after every step."""

    def __init__(self, seed: int, n_frames: int, frames_per_tick: int, signing: bool,
                 max_episode_s: float) -> None:  # fmt: skip
        cfg = load_offboard_config()
        cfg = replace_nested(cfg, "vehicle", "external")
        self.cfg = dataclasses.replace(
            cfg, log=dataclasses.replace(cfg.log, tlog=False, figures=False)
        )
        self.seed, self.signing, self.per_tick = seed, signing, frames_per_tick
        self.max_episode_s = max_episode_s
        self.rng = random.Random(seed)
        self.clock = FakeClock(0.0)
        self.src = _sources(seed, n_frames, self.rng)
        self.episodes: Counter = Counter()
        self.kinds: Counter = Counter()
        self.failures: list[dict] = []
        self.flight_ticks = self.setpoints = self.signing_rejected = self.injected = 0
        self.last_label = ""
        self.exhausted = False
        self._new_episode()

    def _new_episode(self) -> None:
        self.app, _app_end, self.veh_end, self.vehicle = _new_app(self.cfg, self.clock,
                                                                  self.signing)  # fmt: skip
        self.t_episode0, self.k, self.seen = self.clock.now_s(), 0, 0
        self.genuine = 0  # frames of the scripted vehicle in this episode

    def run(self) -> dict:
        wall0 = time.perf_counter()
        while not self.exhausted or not self.app.session.done:
            if not self._step():
                break
        if not self.app.session.done:
            self.episodes["unfinished_at_end"] += 1
        return self._result(time.perf_counter() - wall0)

    def _step(self) -> bool:
        """One tick; False when the run ends (a finding, or the frames are used up)."""
        app, t = self.app, self.clock.now_s()
        batch = self._vehicle_batch(t)
        self.genuine += len(batch)
        self._inject(batch, t)
        for data in batch:
            self.veh_end.send(data)
        try:
            app.pump.receive()  # the real-time loop's steps, on a fake clock
            app.pump.poll_session()
            if app.session.streaming:
                app.tick(self.k, t, t)
                self.flight_ticks += app.session.phase is Phase.FLY
        except Exception:  # noqa: BLE001 - the finding
            return self._fail(t, traceback.format_exc())
        problem = self._problem(t)
        if problem is not None:
            return self._fail(t, problem)
        self.k += 1
        self.clock.advance(app.period_s)
        return self._episode_end(t) if app.session.done else True

    def _vehicle_batch(self, t: float) -> list[bytes]:
        """The vehicle's telemetry and its answers to what the app sent."""
        v, k = self.vehicle, self.k
        batch = v.telemetry(t, k) if self.app.session.streaming or k % 25 == 0 else []
        for data in self.veh_end.recv_all():
            batch += v.handle(data[0], t)
        return batch

    def _inject(self, batch: list[bytes], t: float) -> None:
        """Hostile datagrams at random places among the vehicle's."""
        for _ in range(self.per_tick if not self.exhausted else 0):
            try:
                label, item = next(self.src)
            except StopIteration:
                self.exhausted = True
                return
            data = item(int(round(t * 1e6))) if callable(item) else item
            batch.insert(self.rng.randrange(len(batch) + 1), data)
            self.kinds[label] += 1
            self.injected += 1
            self.last_label = label

    def _problem(self, t: float) -> str | None:
        app = self.app
        problem, self.seen = _check(app, self.seen)
        if problem is None and self.signing and app.codec.decoded > self.genuine:
            problem = f"{app.codec.decoded - self.genuine} injected frames accepted with signing on"
        if problem is None and self.vehicle.bad_setpoints:
            problem = self.vehicle.bad_setpoints[0]
        if problem is None and t - self.t_episode0 > self.max_episode_s:
            phase = app.session.phase
            problem = f"episode not finished after {self.max_episode_s} s (phase {phase})"
        return problem

    def _fail(self, t: float, error: str) -> bool:
        self.failures.append({"t": t, "last": self.last_label, "error": error})
        return False

    def _episode_end(self, t: float) -> bool:
        """Tally the ended episode; a new one unless the run is over."""
        s = self.app.session
        self.episodes[s.exit_code.name] += 1
        self.setpoints += self.vehicle.setpoints
        st = self.app.codec.statistics().get("signing")
        if st:
            self.signing_rejected += st["rejected"]
        if self.signing and s.exit_code is not ExitCode.OK:
            return self._fail(t, f"signed episode ended: {s.exit_reason}")
        if self.exhausted:
            return False
        self._new_episode()
        return True

    def _result(self, wall_s: float) -> dict:
        return {
            "ok": not self.failures,
            "seed": self.seed,
            "signing": self.signing,
            "frames": self.injected,
            "kinds": dict(self.kinds),
            "episodes": dict(self.episodes),
            "flight_ticks": self.flight_ticks,
            "setpoints_at_vehicle": self.setpoints + self.vehicle.setpoints,
            "signing_rejected": self.signing_rejected,
            "fake_time_s": self.clock.now_s(),
            "wall_s": wall_s,
            "failures": self.failures[:5],
        }


def run_inprocess_fuzz(
    seed: int = 1,
    n_frames: int = 20_000,
    frames_per_tick: int = 4,
    signing: bool = False,
    max_episode_s: float = 60.0,
) -> dict:
    """The run of the module docstring; its summary (``ok``, episodes by exit code,
    frames by kind, failures with the frame that caused them)."""
    return _FuzzRun(seed, n_frames, frames_per_tick, signing, max_episode_s).run()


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
