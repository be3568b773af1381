"""Setpoint ownership rule (sim_bridge/fc/ownership.py)."""

from __future__ import annotations

from sim_bridge.fc.modes import Mode
from sim_bridge.fc.ownership import SetpointOwnership

OWNER, OTHER = (255, 190), (66, 1)
OFF, HOLD, LAND, TKO = Mode.OFFBOARD, Mode.HOLD, Mode.LAND, Mode.TAKEOFF


def test_unowned_everything_is_allowed():
    o = SetpointOwnership()
    assert o.allows_setpoint(OTHER, HOLD) and o.allows_command(OTHER, HOLD, OFF)
    assert o.owner is None and o.stats.setpoints_refused == 0


def test_owner_steers_others_only_hold_land_disarm():
    o = SetpointOwnership()
    o.claim(OWNER)
    assert o.allows_setpoint(OWNER, OFF)
    assert not o.allows_setpoint(OTHER, OFF)
    assert not o.allows_command(OTHER, OFF, OFF)  # OFFBOARD switch
    assert not o.allows_command(OTHER, OFF, TKO)
    assert not o.allows_command(OTHER, OFF)  # arming / stream rates
    assert o.allows_command(OTHER, OFF, HOLD) and o.allows_command(OTHER, OFF, LAND)
    assert o.allows_command(OWNER, OFF, OFF)
    assert (o.stats.setpoints_refused, o.stats.commands_refused) == (1, 3)


def test_released_when_offboard_is_left_then_claimable_by_anyone():
    o = SetpointOwnership()
    o.claim(OWNER)
    assert not o.allows_setpoint(OTHER, OFF)
    assert o.allows_setpoint(OTHER, HOLD)  # failsafe / GCS took it to Hold: released
    assert o.owner is None and o.stats.releases == 1
    o.claim(OTHER)
    assert not o.allows_setpoint(OWNER, OFF) and o.stats.claims == 2


def test_started_in_offboard_first_setpoint_source_claims():
    o = SetpointOwnership()
    assert o.allows_setpoint(OWNER, OFF) and o.owner == OWNER
    assert not o.allows_setpoint(OTHER, OFF)
