"""A stop ends the lockstep vehicle's waiting, not what already came: a setpoint that
reached its socket before the stop still answers the step, and that period is
integrated. (The client sends its last answer, reads an ACK and stops the vehicle:
the period it answered must be in truth.csv whatever the signal's timing.)"""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim_bridge.cli import build_parser, load
from sim_bridge.runner import Runner


@pytest.fixture
def runner():
    args = ["--lockstep", "--start", "hover", "--bind-port", "0"]
    r = Runner(load(build_parser().parse_args(args)))
    yield r
    r.close()


def _send_attitude_target(r: Runner, times: int) -> None:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    frame = mav.set_attitude_target_encode(
        0, 1, 1, 0b00000111, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5
    ).pack(mav)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for _ in range(times):
            tx.sendto(frame, r.transport.sock.getsockname())
    finally:
        tx.close()


def _stop_while_publishing(r: Runner, answers: int) -> None:
    """The first period's state goes out, the client's ``answers`` setpoints reach the
    socket, and then the stop comes (as the SIGINT handler sets it)."""
    publish = r.server.telemetry

    def telemetry(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        publish(*args, **kwargs)
        if not r.stop:
            _send_attitude_target(r, answers)
            r.stop = True

    r.server.telemetry = telemetry


@pytest.mark.parametrize("answers", [0, 1])
def test_a_stop_still_integrates_the_answer_already_received(runner, answers):
    _stop_while_publishing(runner, answers)
    t0 = runner.vehicle.t_s
    runner.run_lockstep()
    assert runner.lockstep_steps == answers
    period = runner.lockstep_substeps * runner.vehicle.dt
    assert runner.vehicle.t_s == pytest.approx(t0 + answers * period)


def test_a_stop_does_not_run_past_the_answer_it_found(runner):
    """Two answers queued: the stop integrates the period the first answers, then ends
    (the second would answer a state the client never saw)."""
    _stop_while_publishing(runner, 2)
    runner.run_lockstep()
    assert runner.lockstep_steps == 1
