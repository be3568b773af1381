"""Telemetry scheduling in vehicle time and SET_MESSAGE_INTERVAL semantics."""

from __future__ import annotations

from quadcore.config import load_config
from sim_bridge.config import SimBridgeConfig
from sim_bridge.link.codec import mavlink
from sim_bridge.link.telemetry import TelemetryScheduler

M = mavlink
CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)


def _count(s: TelemetryScheduler, t0: float, seconds: float, rate_hz: float = 1000.0) -> dict:
    out: dict[int, int] = {}
    for k in range(round(seconds * rate_hz)):
        for m in s.due(t0 + k / rate_hz):
            out[m] = out.get(m, 0) + 1
    return out


def test_default_rates_are_the_profile_rates():
    n = _count(TelemetryScheduler(CFG.telemetry), 0.0, 2.0)
    assert n[M.MAVLINK_MSG_ID_HEARTBEAT] == 2
    assert n[M.MAVLINK_MSG_ID_ATTITUDE] == 200
    assert n[M.MAVLINK_MSG_ID_ODOMETRY] in (60, 61)
    assert n[M.MAVLINK_MSG_ID_SYS_STATUS] == 10
    assert n[M.MAVLINK_MSG_ID_HOME_POSITION] == 1


def test_set_interval_off_default_and_fast():
    s = TelemetryScheduler(CFG.telemetry)
    odo = M.MAVLINK_MSG_ID_ODOMETRY
    assert s.set_interval_us(odo, 4000, 0.0)
    assert _count(s, 0.0, 1.0)[odo] == 250
    assert s.set_interval_us(odo, -1, 1.0) and odo not in _count(s, 1.0, 1.0)
    assert s.interval_us(odo) == -1
    assert s.set_interval_us(odo, 0, 2.0) and _count(s, 2.0, 1.0)[odo] in (30, 31)
    assert not s.set_interval_us(99999, 1000, 3.0)  # not a stream


def test_interval_limits_heartbeat_int32_and_total_budget():
    from sim_bridge.cli import build_parser, load
    from sim_bridge.link.telemetry import MAX_TOTAL_RATE_HZ, TelemetryScheduler

    s = TelemetryScheduler(load(build_parser().parse_args([])).telemetry)
    assert not s.set_interval_us(0, -1, 0.0)  # HEARTBEAT off
    assert not s.set_interval_us(0, 2e6, 0.0)  # HEARTBEAT 0.5 Hz
    assert s.set_interval_us(0, 5e5, 0.0)  # HEARTBEAT 2 Hz is fine
    assert not s.set_interval_us(331, 2**31, 0.0)  # beyond MESSAGE_INTERVAL's int32
    assert s.set_interval_us(331, 1000, 0.0)  # ODOMETRY 1 kHz
    ids = [32, 30, 31, 33, 105, 245, 141, 375, 111, 1, 24]
    accepted = [m for m in ids if s.set_interval_us(m, 1000, 0.0)]
    assert len(accepted) < len(ids)  # the budget stopped it
    assert s.total_rate_hz() <= MAX_TOTAL_RATE_HZ
    assert s.set_interval_us(accepted[0], -1, 0.0)  # lowering is always allowed
