"""The session's parts on their own: the command queue, the parameter read, TIMESYNC,
the state-time filter, the exit route and the outcome rule (offboard/link/*.py).

Messages go through real pymavlink encoders and decoders (offboard's codec and one
playing the vehicle), so field orders and units are the wire's.
"""

from __future__ import annotations

import math

from offboard.link.codec import MavCodec
from offboard.link.commands import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    CommandQueue,
    Pump,
)
from offboard.link.param_read import ParamReader
from offboard.link.phases import (
    TRANSITIONS,
    EndReason,
    Outcome,
    Phase,
    exit_route,
)
from offboard.link.state_time import StateTime, StateTimeFilter
from offboard.link.timesync import TimesyncClient

OURS, VEHICLE = MavCodec(245, 191), MavCodec(1, 1)


def wire(msg, sender: MavCodec = OURS, receiver: MavCodec = VEHICLE):  # noqa: ANN001, ANN201
    (m,) = receiver.decode(sender.encode(msg))
    return m


class Log:
    def __init__(self) -> None:
        self.sent: list = []
        self.events: list[str] = []

    def queue(self, timeout_s: float = 0.5, attempts: int = 3) -> CommandQueue:
        return CommandQueue(OURS.mav, (1, 1), timeout_s, attempts,
                            lambda m: self.sent.append(wire(m)),
                            lambda _t, text: self.events.append(text))  # fmt: skip


def test_commands_go_one_at_a_time_each_retried_until_acknowledged():
    log = Log()
    q = log.queue()
    q.add("arm", MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
    q.add("interval", MAV_CMD_SET_MESSAGE_INTERVAL, (331.0, 4000.0))
    assert q.pump(0.0) is Pump.BUSY and len(log.sent) == 1
    arm = log.sent[0]
    assert (arm.command, arm.param1, arm.param2, arm.confirmation) == (400, 1.0, 0.0, 0)
    assert math.isnan(arm.param3) and (arm.target_system, arm.target_component) == (1, 1)
    assert q.pump(0.49) is Pump.BUSY and len(log.sent) == 1  # not yet due
    assert q.pump(0.5) is Pump.BUSY and log.sent[1].confirmation == 1  # the retry
    q.on_ack(511, 0)  # an ACK of another command changes nothing
    q.on_ack(400, 5)  # IN_PROGRESS: keep waiting
    assert q.pump(0.6) is Pump.BUSY and len(log.sent) == 2
    q.on_ack(400, 0)
    assert q.pump(0.7) is Pump.BUSY and log.sent[2].command == 511  # the next one
    assert log.events == ["arm: ACCEPTED"]
    q.on_ack(511, 0)
    assert q.pump(0.8) is Pump.DONE and q.stats == {"commands_sent": 3, "commands_retried": 1}


def test_a_refused_or_unanswered_required_command_is_a_typed_failure():
    log = Log()
    q = log.queue()
    q.add("arm", MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
    q.pump(0.0)
    q.on_ack(400, 1)
    assert q.pump(0.1) is Pump.FAILED
    assert q.failure.reason is EndReason.COMMAND_REJECTED
    assert q.failure.detail == "arm: vehicle answered TEMPORARILY_REJECTED"
    q = log.queue()
    q.add("arm", MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
    t = 0.0
    while q.pump(t) is Pump.BUSY:
        t += 0.1
    assert q.failure.reason is EndReason.COMMAND_UNANSWERED and len(log.sent) == 1 + 3
    assert q.failure.detail == "arm: no COMMAND_ACK after 3 attempts" and t >= 1.5


def test_an_optional_command_refused_or_unanswered_is_skipped():
    log = Log()
    q = log.queue(attempts=2)
    q.add("stream off", MAV_CMD_SET_MESSAGE_INTERVAL, (30.0, -1.0), required=False)
    q.add("stream off 2", MAV_CMD_SET_MESSAGE_INTERVAL, (31.0, -1.0), required=False)
    q.pump(0.0)
    q.on_ack(511, 3)  # UNSUPPORTED
    q.pump(0.1)
    q.pump(0.7)  # its second attempt; then no answer at all
    assert q.pump(0.8) is Pump.DONE
    assert log.events == ["stream off: not accepted (3); continuing",
                          "stream off 2: not accepted (None); continuing"]  # fmt: skip


def test_a_parameter_read_is_retried_and_only_a_plausible_value_is_kept():
    r = ParamReader(0.5, 3, lambda v: 0.0 < v < 1.0)
    req = r.request(0.0, "MPC_THR_HOVER", OURS.mav, (1, 1))
    m = wire(req)
    assert (m.param_id, m.param_index, m.target_system) == ("MPC_THR_HOVER", -1, 1)
    assert r.request(0.3, "MPC_THR_HOVER", OURS.mav, (1, 1)) is None  # waiting
    for bad in (math.nan, 1.5, 0.0):
        value = VEHICLE.mav.param_value_encode(b"MPC_THR_HOVER", bad, 9, 1, 0)
        m = wire(value, VEHICLE, OURS)
        assert not r.on_param_value("MPC_THR_HOVER", m.param_id, m.param_value)
    other = wire(VEHICLE.mav.param_value_encode(b"MOT_THST_HOVER", 0.3, 9, 1, 0), VEHICLE, OURS)
    assert not r.on_param_value("MPC_THR_HOVER", other.param_id, other.param_value)
    assert r.request(0.5, "MPC_THR_HOVER", OURS.mav, (1, 1)) is not None
    assert r.request(1.0, "MPC_THR_HOVER", OURS.mav, (1, 1)) is not None
    assert not r.exhausted(1.4)  # the last request is given its timeout too
    assert r.request(1.5, "MPC_THR_HOVER", OURS.mav, (1, 1)) is None and r.exhausted(1.5)
    good = wire(VEHICLE.mav.param_value_encode(b"MPC_THR_HOVER", 0.34, 9, 1, 0), VEHICLE, OURS)
    assert r.on_param_value("MPC_THR_HOVER", good.param_id, good.param_value)
    assert abs(r.value - 0.34) < 1e-7 and not r.exhausted(2.0)  # a late answer still counts


def test_timesync_answers_feed_the_estimator_and_vehicle_requests_are_answered():
    ts = TimesyncClient(OURS.mav, pending_max=3)
    req = wire(ts.request(10.0))
    assert (req.tc1, req.ts1) == (0, 10 * 10**9) and not ts.due(10.4, 0.5) and ts.due(10.5, 0.5)
    # the vehicle's answer (its clock 7 s ahead), 2 ms later
    ans = wire(VEHICLE.mav.timesync_encode(17_001 * 10**6, req.ts1), VEHICLE, OURS)
    assert ts.on_timesync(ans.tc1, ans.ts1, 10.002) is None
    est = ts.estimator
    assert est.samples == 1 and abs(est.rtt_s - 0.002) < 1e-9
    assert abs(est.vehicle_to_local_s(17.001) - 10.001) < 1e-9
    assert ts.on_timesync(ans.tc1, ans.ts1, 10.003) is None and est.samples == 1  # once only
    vreq = wire(VEHICLE.mav.timesync_encode(0, 123), VEHICLE, OURS)
    reply = wire(ts.on_timesync(vreq.tc1, vreq.ts1, 5.0))
    assert (reply.tc1, reply.ts1) == (5 * 10**9, 123)
    for i in range(10):  # a vehicle that never answers cannot grow the pending set
        ts.request(20.0 + i)
    assert len(ts._pending) <= 3  # noqa: SLF001


def test_state_times_new_old_ahead_and_a_confirmed_restart():
    f = StateTimeFilter(ahead_limit_s=3.5, backstep_s=0.5, confirm_states=3)
    newest = 10_000_000
    assert f.judge(1, None) is StateTime.NEW
    assert f.judge(newest + 4000, newest) is StateTime.NEW
    assert f.judge(newest, newest) is StateTime.OLD  # a duplicate
    assert f.judge(newest - 400_000, newest) is StateTime.OLD  # reordered
    assert f.judge(newest + 3_500_001, newest) is StateTime.AHEAD
    assert [f.judge(t, newest) for t in (4000, 8000)] == [StateTime.BEHIND] * 2
    assert f.judge(newest + 4000, newest) is StateTime.NEW  # the count starts again
    verdicts = [f.judge(t, newest) for t in (4000, 8000, 12000, 16000)]
    assert verdicts == [StateTime.BEHIND, StateTime.BEHIND, StateTime.RESTARTED, StateTime.BEHIND]
    assert f.stats == {"states_old": 2, "states_behind": 6, "states_ahead": 1}


def test_the_exit_route_and_which_cause_is_kept():
    R = EndReason
    assert exit_route(Phase.CONFIGURE, R.COMMAND_REJECTED, False, False) is Phase.DONE
    assert exit_route(Phase.PRESTREAM, R.SIGINT, False, False) is Phase.DONE  # not armed
    assert exit_route(Phase.ARM, R.SIGINT, True, False) is Phase.DISARM  # armed on the ground
    assert exit_route(Phase.FLY, R.DIVERGED, True, True) is Phase.SAFE
    assert exit_route(Phase.FLY, R.LEFT_OFFBOARD, True, True) is Phase.DONE  # no fight
    assert exit_route(Phase.SAFE, R.COMMAND_UNANSWERED, True, True) is Phase.DONE
    for phase in Phase:  # every route is a transition the table allows
        for reason in R:
            for armed in (False, True):
                if phase is not Phase.DONE:
                    assert exit_route(phase, reason, armed, armed) in TRANSITIONS[phase]
    done = Outcome(R.SCENARIO_COMPLETE, "scenario complete")
    assert Outcome(R.LINK_SILENT, "x").replaces(done)  # a takeover after the flight shows
    assert not Outcome(R.COMMAND_UNANSWERED, "x").replaces(done)  # the land command: kept
    assert Outcome(R.INTERNAL_ERROR, "x").replaces(Outcome(R.DIVERGED, "y"))
    assert not Outcome(R.DIVERGED, "x").replaces(Outcome(R.STATE_STREAM_STOPPED, "y"))
