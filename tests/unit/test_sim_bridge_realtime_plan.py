"""Real time: which physics steps run at their deadlines (Runner._on_time_step) and
which may run late, back to back (sim_bridge/runner.py run_realtime)."""

from __future__ import annotations

import dataclasses

from sim_bridge.cli import build_parser, load
from sim_bridge.fc.setpoints import MotorsSetpoint
from sim_bridge.link.codec import mavlink
from sim_bridge.runner import LAZY_MAX_STEPS, Runner
from sim_bridge.setpoint_latency import Arrival
from tests.helpers import free_udp_port

M = mavlink
ODOMETRY = M.MAVLINK_MSG_ID_ODOMETRY


def _runner(*extra: str) -> Runner:
    argv = ["--udp", str(free_udp_port()), "--gcs-port", "0", "--bind-port", "0"]
    cfg = load(build_parser().parse_args([*argv, "--start", "hover", *extra]))
    cfg = dataclasses.replace(cfg, fc=dataclasses.replace(cfg.fc, start_mode="offboard"))
    return Runner(cfg)


def _only_odometry(r: Runner, interval_us: int) -> None:
    """The API link streams ODOMETRY only, every ``interval_us``."""
    sched = r.server.link(r.transport.peers[0])
    for msg_id in list(sched.interval_s):
        sched.set_interval_s(msg_id, None, 0.0)
    assert sched.set_interval_us(ODOMETRY, interval_us, 0.0)


def _fly_the_plan(r: Runner, steps: int) -> list[float]:
    """Step the vehicle as run_realtime plans it (the late steps back to back, the
    telemetry only at the steps that run on time); the times ODOMETRY was sent at."""
    v, sent = r.vehicle, []
    try:
        while v.k < steps:
            k_on = r._on_time_step()
            assert v.k <= k_on <= v.k + LAZY_MAX_STEPS
            while v.k < k_on:
                v.step()  # late: nothing may be due at its start
            r.server.telemetry(v.t_s, r.transport.peers)
            sent += [v.t_s for m, _ in r.server.take_streams() if m.get_msgId() == ODOMETRY]
            v.step()
    finally:
        r.transport.close()
    return sent


def test_every_published_state_is_on_its_grid_and_only_those_steps_run_on_time():
    r = _runner()
    _only_odometry(r, 4000)  # 250 Hz over 1 kHz physics: one step in four is published
    sent = _fly_the_plan(r, 400)
    # a step planned late would make a gap of 5 ms (and its state would go out late)
    assert len(sent) == 101  # t = 0 to the end, both included
    assert all(abs((b - a) - 0.004) < 1e-9 for a, b in zip(sent, sent[1:], strict=False))


def test_a_stream_off_grid_and_the_step_cap():
    r = _runner()
    _only_odometry(r, 7000)  # not a multiple of the physics step: the first step after it
    sent = _fly_the_plan(r, 700)
    assert len(sent) == 101  # t = 0 to the end, both included
    assert all(abs((b - a) - 0.007) < 1e-9 for a, b in zip(sent, sent[1:], strict=False))
    r = _runner()
    _only_odometry(r, 1_000_000)
    r.server.telemetry(0.0, r.transport.peers)  # the 0 s one; the next is 1 s away
    assert r._on_time_step() == r.vehicle.k + LAZY_MAX_STEPS  # at most this many late
    r.transport.close()


def test_a_waiting_setpoint_or_an_impaired_link_keeps_every_step_on_time():
    r = _runner()
    _only_odometry(r, 4000)
    r.server.telemetry(0.0, r.transport.peers)
    r.vehicle.step()
    assert r._on_time_step() == 4  # the next published state
    r._pending = Arrival(0.0, None, "motors", 0.0, 0.0)  # drives the next step
    r.vehicle.submit_setpoint(MotorsSetpoint((0.3, 0.3, 0.3, 0.3)))
    assert r._on_time_step() == r.vehicle.k
    r.transport.close()
    r = _runner("--latency-s", "0.002")  # the impairment queues by wall time
    _only_odometry(r, 4000)
    r.server.telemetry(0.0, r.transport.peers)
    r.vehicle.step()
    assert r._on_time_step() == r.vehicle.k
    r.transport.close()
