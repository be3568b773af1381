"""The session state machine, driven by timestamps and messages (no sockets).

A minimal scripted PX4 answers the session's messages; the real vehicle is
exercised in tests/integration/test_offboard_*.py.
"""

from __future__ import annotations

import math

import pytest

from offboard.config import load_offboard_config
from offboard.controllers import VehicleState
from offboard.link.codec import MavCodec
from offboard.link.commands import MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE
from offboard.link.phases import TRANSITIONS, EndReason, ExitCode, Phase
from offboard.link.session import Session
from offboard.link.telemetry import PX4_HOLD, PX4_LAND, PX4_OFFBOARD, StateSample
from quadcore.scenario import load_scenario
from tests.helpers import REPO

CFG = load_offboard_config()
SCENARIO = load_scenario(str(REPO / "configs/scenario/paper_helix.yaml"))
PERIOD = 0.004


class ScriptedPX4:
    def __init__(self, armed=False, mode=0x03040000, deny=(), param_answers=None):
        self.codec = MavCodec(1, 1)
        self.client = MavCodec(245, 191)
        self.armed, self.mode = armed, mode
        self.deny = set(deny)
        self.silent = False
        # answer the hover thrust reads from this attempt on (1-based); None: always
        self.param_answers = param_answers
        self.param_reads: list[float] = []
        self.commands: list[tuple[int, tuple]] = []
        self.pos = (2.0, 0.0, 0.0)

    def wire(self, msg):
        (m,) = self.client.decode(self.codec.encode(msg))
        return m

    def heartbeat(self):
        return self.wire(
            self.codec.mav.heartbeat_encode(2, 12, 1 | (128 if self.armed else 0), self.mode, 4)
        )

    def answer(self, msgs):
        out = []
        if self.silent:
            return out
        for m in msgs:
            kind = m.get_type()
            if kind == "COMMAND_LONG":
                self.commands.append((m.command, (m.param1, m.param2, m.param3)))
                ok = m.command not in self.deny
                if ok and m.command == MAV_CMD_COMPONENT_ARM_DISARM:
                    self.armed = m.param1 == 1.0
                if ok and m.command == MAV_CMD_DO_SET_MODE:
                    self.mode = (int(m.param2) << 16) | (int(m.param3) << 24)
                out.append(self.wire(self.codec.mav.command_ack_encode(m.command, 0 if ok else 1)))
                out.append(self.heartbeat())
            elif kind == "PARAM_REQUEST_READ":
                self.param_reads.append(self.t_now)
                if self.param_answers is not None and len(self.param_reads) < self.param_answers:
                    continue
                out.append(
                    self.wire(self.codec.mav.param_value_encode(b"MPC_THR_HOVER", 0.34, 9, 1, 0))
                )
            elif kind == "TIMESYNC" and m.tc1 == 0:
                out.append(self.wire(self.codec.mav.timesync_encode(777 * 10**9, m.ts1)))
        return out

    def state(self, t):
        s = VehicleState(self.pos, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
        return StateSample(int(t * 1e6), s)


class Harness:
    def __init__(
        self, vehicle: ScriptedPX4, session_spec=CFG.session, lockstep=False, fallback=True
    ):
        self.v = vehicle
        self.s = Session(
            session_spec, vehicle.client.mav, SCENARIO.reference, 3.0, PERIOD, 250.0, (1, 1),
            lockstep=lockstep, hover_thrust_fallback=fallback,
        )  # fmt: skip
        self.t = 0.0
        self.k = 0
        self.plans = []

    def step(self, n=1, send_heartbeat=False, send_state=True):
        for _ in range(n):
            if self.s.done:
                return
            if send_heartbeat and not self.v.silent:
                self.s.on_message(self.v.heartbeat(), self.t)
            if send_state and not self.v.silent and self.s.phase is not Phase.WAIT_HEARTBEAT:
                self.s.on_state(self.v.state(self.t), self.t)
            self.v.t_now = self.t
            replies = self.v.answer(self.s.poll(self.t))
            for r in replies:
                self.s.on_message(r, self.t)
            if self.s.streaming:
                self.plans.append(self.s.on_tick(self.k, self.t))
                self.k += 1
            self.t += PERIOD

    def run_until(self, phase, max_s=60.0):
        while self.s.phase is not phase and self.t < max_s and not self.s.done:
            self.step(send_heartbeat=int(self.t / PERIOD) % 250 == 0)
        return self.s.phase

    def path(self) -> list[Phase]:
        """The phases so far, each checked against the declared table."""
        out = [Phase.WAIT_HEARTBEAT]
        for tr in self.s.transitions:
            assert tr.old is out[-1] and tr.new in TRANSITIONS[tr.old], tr
            out.append(tr.new)
        return out


def test_no_heartbeat_is_no_vehicle_within_the_timeout():
    h = Harness(ScriptedPX4())
    h.v.silent = True
    h.run_until(Phase.DONE, max_s=20)
    assert h.s.exit_code is ExitCode.NO_VEHICLE
    assert h.t == pytest.approx(CFG.session.heartbeat_timeout_s, abs=0.01)


def test_full_sequence_landed_to_done():
    v = ScriptedPX4()
    h = Harness(v)
    h.step(send_heartbeat=True)
    assert h.run_until(Phase.PRESTREAM) is Phase.PRESTREAM
    assert h.s.hover_thrust_norm == pytest.approx(0.34, abs=1e-7)  # float32
    assert h.s.timesync.samples >= CFG.session.timesync_samples
    assert h.s.autopilot == "px4"
    t_stream = h.t
    h.run_until(Phase.TAKEOFF)
    # streamed > 1 s of setpoints before the switch; arm came before OFFBOARD
    arm_at = [c for c, _ in v.commands].index(MAV_CMD_COMPONENT_ARM_DISARM)
    assert v.commands[arm_at + 1][0] == MAV_CMD_DO_SET_MODE
    assert v.commands[arm_at + 1][1][1] == 6  # main mode OFFBOARD
    first_switch_plan = next(i for i, p in enumerate(h.plans) if p.phase is Phase.SWITCH)
    assert first_switch_plan * PERIOD >= CFG.session.prestream_s
    assert h.t - t_stream > 1.0
    # the transfer starts at the vehicle (on the ground) and ends at the reference start
    v.pos = (2.0, 0.0, 0.0)
    h.run_until(Phase.SETTLE)
    assert h.plans[-1].reference.pos_enu == pytest.approx((2.0, 0.0, 1.0), abs=1e-6)
    v.pos = (2.0, 0.0, 1.0)
    h.run_until(Phase.FLY)
    h.step()
    assert h.plans[-1].t_scenario_s == 0.0 and h.plans[-1].reset_controller
    h.step()
    assert h.plans[-1].t_scenario_s == pytest.approx(PERIOD) and not h.plans[-1].reset_controller
    v.pos = (2.0, 0.0, 1.0)
    h.run_until(Phase.SAFE)
    h.step(2)  # the command goes out, its ACK is read on the next poll
    assert v.mode == PX4_LAND
    assert h.s.phase is Phase.LANDING
    h.s.landed_state = 1
    h.run_until(Phase.DONE)
    assert not v.armed
    assert h.s.exit_code is ExitCode.OK and h.s.outcome.reason is EndReason.SCENARIO_COMPLETE
    P = Phase
    assert h.path() == [P.WAIT_HEARTBEAT, P.CONFIGURE, P.WAIT_STATE, P.PRESTREAM, P.ARM,
                        P.SWITCH, P.TAKEOFF, P.SETTLE, P.FLY, P.SAFE, P.LANDING, P.DISARM,
                        P.DONE]  # fmt: skip


@pytest.mark.parametrize("fallback", [True, False])
def test_hover_thrust_never_answered(fallback):
    """Three reads, each given param_timeout_s (the last one too); then the nominal
    fallback with a warning, or, where the nominal scale is not the vehicle's, exit 4
    before anything is armed or streamed."""
    v = ScriptedPX4(param_answers=99)
    h = Harness(v, fallback=fallback)
    h.step(send_heartbeat=True)
    h.run_until(Phase.PRESTREAM if fallback else Phase.DONE, max_s=10)
    sp = CFG.session
    assert len(v.param_reads) == sp.command_attempts
    gaps = [b - a for a, b in zip(v.param_reads, v.param_reads[1:], strict=False)]
    assert all(g >= sp.param_timeout_s - 1e-9 for g in gaps), gaps
    assert h.s.hover_thrust_norm is None
    text = "\n".join(t for _, t in h.s.events.lines)
    if fallback:
        assert h.s.phase is Phase.PRESTREAM and "WARNING: no MPC_THR_HOVER" in text
    else:
        assert h.s.exit_code is ExitCode.COMMAND_FAILED
        assert "no MPC_THR_HOVER from the vehicle after 3 requests" in h.s.exit_reason
        assert not h.plans and not v.armed  # nothing streamed, never armed
    # the last read had its param_timeout_s too before the session gave up on it
    gave_up = next(t for t, x in h.s.events.lines if "no MPC_THR_HOVER" in x)
    assert gave_up - v.param_reads[-1] >= sp.param_timeout_s - 1e-9


def test_hover_thrust_answered_on_the_last_attempt_is_used():
    v = ScriptedPX4(param_answers=CFG.session.command_attempts)
    h = Harness(v, fallback=False)
    h.step(send_heartbeat=True)
    assert h.run_until(Phase.PRESTREAM) is Phase.PRESTREAM
    assert h.s.hover_thrust_norm == pytest.approx(0.34, abs=1e-7)


def test_already_offboard_goes_straight_to_flight_at_the_first_state():
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v, lockstep=True)
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    h.step()
    assert h.plans[0].phase is Phase.FLY and h.plans[0].t_scenario_s == 0.0
    assert not any(c == MAV_CMD_COMPONENT_ARM_DISARM for c, _ in v.commands)
    assert h.path()[-2:] == [Phase.WAIT_STATE, Phase.FLY]


def test_arm_denied_fails_with_command_failed():
    v = ScriptedPX4(deny={MAV_CMD_COMPONENT_ARM_DISARM})
    h = Harness(v)
    h.step(send_heartbeat=True)
    h.run_until(Phase.DONE)
    assert h.s.exit_code is ExitCode.COMMAND_FAILED
    assert h.s.outcome.reason is EndReason.COMMAND_REJECTED
    assert "arm" in h.s.exit_reason and "TEMPORARILY_REJECTED" in h.s.exit_reason


def test_missing_ack_is_retried_then_fails():
    v = ScriptedPX4()
    h = Harness(v)
    h.step(send_heartbeat=True)
    v.silent = True  # swallows everything, but we keep feeding states
    for _ in range(400):
        h.s.on_state(v.state(h.t), h.t)  # keeps the link alive
        h.s.poll(h.t)
        h.t += PERIOD
        if h.s.done:
            break
    assert h.s.exit_code is ExitCode.COMMAND_FAILED
    assert h.s.outcome.reason is EndReason.COMMAND_UNANSWERED
    assert "no COMMAND_ACK after 3 attempts" in h.s.exit_reason
    assert h.s.stats["commands_retried"] == 2


def test_leaving_offboard_in_flight_is_reported_and_not_fought():
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v)
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    h.step(10)
    n_cmd = len(v.commands)
    v.mode = PX4_HOLD  # failsafe / pilot
    h.step(send_heartbeat=True)
    assert h.s.phase is Phase.DONE and h.s.outcome.reason is EndReason.LEFT_OFFBOARD
    assert h.s.exit_code is ExitCode.LEFT_OFFBOARD and "AUTO.HOLD" in h.s.exit_reason
    assert len(v.commands) == n_cmd  # no attempt to switch back


def test_silence_in_flight_is_link_lost():
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v)
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    v.silent = True
    t0 = h.t
    h.run_until(Phase.DONE, max_s=t0 + 5)
    assert h.s.exit_code is ExitCode.LINK_LOST
    assert h.t - t0 == pytest.approx(CFG.session.link_timeout_s, abs=0.01)


@pytest.mark.parametrize("end", ["land", "hold"])
def test_stop_request_in_flight_goes_to_the_safe_mode(end):
    import dataclasses

    spec = dataclasses.replace(CFG.session, end_action=end)
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v, spec)
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    h.step(5)
    h.s.request_stop(EndReason.SIGTERM, "SIGTERM", h.t)
    h.step(3)
    assert v.mode == (PX4_LAND if end == "land" else PX4_HOLD)
    assert h.s.exit_code is ExitCode.TERMINATED
    if end == "hold":
        assert h.s.done and v.armed  # Hold keeps it flying: never disarm in the air


def test_stop_before_arming_exits_without_commands():
    v = ScriptedPX4()
    h = Harness(v)
    h.step(send_heartbeat=True)
    h.run_until(Phase.PRESTREAM)
    n = len(v.commands)
    h.s.request_stop(EndReason.SIGINT, "Ctrl-C", h.t)
    h.step(2)
    assert h.s.done and h.s.exit_code is ExitCode.INTERRUPTED
    assert len(v.commands) == n


def test_divergence_aborts_to_the_safe_state():
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v)
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    v.pos = (2.0, 0.0, 1.0 + CFG.session.divergence_error_m + 1.0)
    h.step(3)
    assert h.s.exit_code is ExitCode.DIVERGED
    assert v.mode == PX4_LAND


def test_answers_vehicle_timesync_requests():
    v = ScriptedPX4()
    h = Harness(v)
    m = v.wire(v.codec.mav.timesync_encode(0, 123))
    h.s.on_message(m, 5.0)
    (reply,) = h.s.poll(5.0)
    assert reply.get_type() == "TIMESYNC" and reply.ts1 == 123 and reply.tc1 == 5 * 10**9
    assert math.isfinite(reply.tc1)


def test_safe_mode_command_per_autopilot():
    v = ScriptedPX4()
    h = Harness(v)
    m = h.s.safe_mode_command()
    assert (m.command, m.param1, m.param2, m.param3) == (176, 1.0, 4.0, 6.0)  # AUTO.LAND
    assert (m.target_system, m.target_component) == (1, 1) and math.isnan(m.param4)
    h.s.autopilot = "ardupilot"
    m = h.s.safe_mode_command()
    assert (m.param1, m.param2) == (1.0, 9.0) and math.isnan(m.param3)  # LAND


def _feed_state(h, t_usec):
    """A state through the app's path: accept_state_time, then on_state."""
    st = h.v.state(t_usec * 1e-6)
    if h.s.accept_state_time(st.time_usec, h.t):
        h.s.on_state(st, h.t)


def test_vehicle_restart_clock_going_back_stops_safely_with_exit_10():
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v)
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    h.step(250)
    newest = h.s.latest.time_usec
    assert newest > 1_000_000
    # two stray old states, then a genuine newer one: nothing happens (count reset)
    _feed_state(h, 1000)
    _feed_state(h, 5000)
    _feed_state(h, newest + 4000)
    assert h.s.phase is Phase.FLY and h.s.stats["states_behind"] == 2
    # the vehicle restarted: its clock begins again; three in a row confirm it
    for t_us in (4000, 8000, 12000):
        _feed_state(h, t_us)
    assert h.s.outcome.reason is EndReason.VEHICLE_RESTARTED
    assert h.s.exit_code is ExitCode.VEHICLE_RESTARTED and h.s.phase is Phase.SAFE
    assert h.s.latest.time_usec == newest + 4000  # the old vehicle's states are not mixed in
    h.step(3, send_state=False)
    assert v.mode == PX4_LAND  # the restarted vehicle is asked for the safe mode


def test_duplicate_reordered_and_far_ahead_states_are_ignored():
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v)
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    newest = h.s.latest.time_usec
    assert not h.s.accept_state_time(newest, h.t)  # duplicate
    assert not h.s.accept_state_time(newest - 4000, h.t)  # reordered
    assert not h.s.accept_state_time(newest + 10**9, h.t)  # 1000 s ahead: not this clock
    assert not h.s.accept_state_time(2**64 - 1, h.t)
    assert h.s.accept_state_time(newest + 4000, h.t)
    assert h.s.stats["states_old"] == 2 and h.s.stats["states_ahead"] == 2
    assert h.s.phase is Phase.FLY


def test_link_lost_in_flight_asks_for_the_safe_mode_once():
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v)
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    sent = []
    t = h.t
    while not h.s.done and t < h.t + 5:
        sent += h.s.poll(t)  # nothing received any more
        t += PERIOD
    assert h.s.exit_code is ExitCode.LINK_LOST
    modes = [m for m in sent if m.get_type() == "COMMAND_LONG" and m.command == MAV_CMD_DO_SET_MODE]
    assert len(modes) == 1 and (modes[0].param2, modes[0].param3) == (4.0, 6.0)  # AUTO.LAND


def test_every_end_goes_through_the_table_by_its_exit_route():
    # the end of each scenario above, as the table and the exit route say
    cases = []
    v = ScriptedPX4(deny={MAV_CMD_COMPONENT_ARM_DISARM})
    h = Harness(v)  # arm refused while disarmed on the ground: done at once
    h.step(send_heartbeat=True)
    h.run_until(Phase.DONE)
    cases.append((h, [Phase.ARM, Phase.DONE], EndReason.COMMAND_REJECTED))
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v)  # diverged in flight: the safe state, then landing
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    v.pos = (2.0, 0.0, 1.0 + CFG.session.divergence_error_m + 1.0)
    h.step(3)
    cases.append((h, [Phase.FLY, Phase.SAFE, Phase.LANDING], EndReason.DIVERGED))
    v = ScriptedPX4(armed=True, mode=PX4_OFFBOARD)
    h = Harness(v)  # the vehicle took over: done at once, no safe-mode fight
    h.step(send_heartbeat=True)
    h.run_until(Phase.FLY)
    v.mode = PX4_HOLD
    h.step(send_heartbeat=True)
    cases.append((h, [Phase.FLY, Phase.DONE], EndReason.LEFT_OFFBOARD))
    for h, tail, reason in cases:
        assert h.path()[-len(tail) :] == tail and h.s.outcome.reason is reason


def test_a_phase_change_outside_the_table_is_refused():
    from offboard.link.phases import IllegalTransitionError

    h = Harness(ScriptedPX4())
    with pytest.raises(IllegalTransitionError, match="wait_heartbeat -> fly"):
        h.s._go(Phase.FLY, 0.0)  # noqa: SLF001 - the one method that changes phase
    assert h.s.phase is Phase.WAIT_HEARTBEAT and h.s.transitions == []
