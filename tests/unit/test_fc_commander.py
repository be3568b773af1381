"""Commander rules as a pure state machine driven by timestamps (no sockets)."""

from __future__ import annotations

from sim_bridge.fc.commander import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    Commander,
    FcParams,
)
from sim_bridge.fc.modes import Mode, mode_from_custom_mode

P0 = (0.0, 0.0, 0.0)


def _params(**kw) -> FcParams:  # noqa: ANN003
    base = dict(
        offboard_loss_timeout_s=1.0, offboard_loss_action="hold", disarm_after_land_s=2.0,
        disarm_preflight_s=10.0, takeoff_altitude_m=2.5, takeoff_speed_m_s=1.5,
        land_speed_m_s=0.7,
    )  # fmt: skip
    base.update(kw)
    return FcParams(**base)


def test_custom_modes_match_px4():
    assert Mode.OFFBOARD.custom_mode == 0x00060000
    assert Mode.HOLD.custom_mode == 0x03040000
    assert Mode.LAND.custom_mode == 0x06040000
    assert Mode.TAKEOFF.custom_mode == 0x02040000
    for m in Mode:
        assert mode_from_custom_mode(m.custom_mode) is m


def test_offboard_entry_needs_a_setpoint_younger_than_timeout():
    c = Commander(_params(), P0, 0.0)
    o = c.set_mode(0.0, Mode.OFFBOARD, P0, 0.0)
    assert o.result == MAV_RESULT_TEMPORARILY_REJECTED and "Offboard" in o.text[1]
    c.on_setpoint(10.0)
    assert c.set_mode(10.5, Mode.OFFBOARD, P0, 0.0).accepted  # MAVSDK: after ~0.5 s
    c2 = Commander(_params(), P0, 0.0)
    c2.on_setpoint(10.0)
    assert not c2.set_mode(11.0, Mode.OFFBOARD, P0, 0.0).accepted  # exactly timed out
    assert c2.set_mode(10.999, Mode.OFFBOARD, P0, 0.0).accepted


def test_offboard_loss_failsafe_exactly_at_timeout_hold_and_land():
    for action, expected in (("hold", Mode.HOLD), ("land", Mode.LAND)):
        c = Commander(_params(offboard_loss_action=action), P0, 0.0, armed=True, airborne=True)
        c.on_setpoint(2.0)
        assert c.set_mode(2.0, Mode.OFFBOARD, P0, 0.0).accepted
        c.update(2.999, False, (1.0, 2.0, -3.0), 0.0)
        assert c.mode is Mode.OFFBOARD and not c.drain_events()
        c.update(3.0, False, (1.0, 2.0, -3.0), 0.0)
        assert c.mode is expected and c.failsafe
        assert c.hold_pos_ned_m == (1.0, 2.0, -3.0)  # holds where the loss happened
        (sev, text), *_ = c.drain_events()
        assert "offboard signal lost" in text and sev <= 2
        c.set_mode(3.5, Mode.HOLD, P0, 0.0)
        assert not c.failsafe  # a new mode command clears the failsafe


def test_arming_rules_and_force():
    c = Commander(_params(), P0, 0.0)
    assert c.set_mode(0.0, Mode.LAND, P0, 0.0).accepted
    o = c.arm(0.0, landed=True)
    assert o.result == MAV_RESULT_TEMPORARILY_REJECTED and "Arming denied" in o.text[1]
    assert c.arm(0.0, landed=True, force=True).accepted and c.armed
    c = Commander(_params(), P0, 0.0)
    assert not c.arm(0.0, landed=False).accepted
    assert c.arm(0.0, landed=True).accepted
    assert c.disarm(1.0, landed=False).result == MAV_RESULT_TEMPORARILY_REJECTED
    assert c.disarm(1.0, landed=False, force=True).result == MAV_RESULT_ACCEPTED


def test_takeoff_denied_disarmed_then_completes_into_hold():
    c = Commander(_params(), P0, 0.0)
    assert c.takeoff(0.0, None, P0, 0.0).result == MAV_RESULT_TEMPORARILY_REJECTED
    c.arm(0.0, landed=True)
    assert c.takeoff(0.0, 1.0, P0, 0.0).accepted and c.mode is Mode.TAKEOFF
    assert c.takeoff_z_ned_m == -1.0
    c.update(1.0, False, (0.0, 0.0, -0.5), 0.0)
    assert c.mode is Mode.TAKEOFF
    c.update(2.0, False, (0.0, 0.0, -0.95), 0.0)
    assert c.mode is Mode.HOLD and c.hold_pos_ned_m[2] == -1.0


def test_auto_disarm_preflight_and_after_landing():
    c = Commander(_params(disarm_preflight_s=10.0), P0, 0.0)
    c.arm(5.0, landed=True)
    c.update(14.99, True, P0, 0.0)
    assert c.armed
    c.update(15.0, True, P0, 0.0)
    assert not c.armed and "no takeoff" in c.drain_events()[0][1]
    c = Commander(_params(disarm_after_land_s=2.0), P0, 0.0)
    c.arm(0.0, landed=True)
    c.update(1.0, False, (0, 0, -1.0), 0.0)  # flew
    c.update(20.0, True, P0, 0.0)  # touched down
    c.update(21.99, True, P0, 0.0)
    assert c.armed
    c.update(22.0, True, P0, 0.0)
    assert not c.armed and "landed" in c.drain_events()[0][1]


def test_disabled_auto_disarm():
    c = Commander(_params(disarm_preflight_s=0.0), P0, 0.0)
    c.arm(0.0, landed=True)
    c.update(1000.0, True, P0, 0.0)
    assert c.armed
