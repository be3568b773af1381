"""Bad input never crashes the vehicle: garbage, bad CRCs, truncated frames, MAVLink 1
junk, commands for another system and non-finite/out-of-range setpoints. Heartbeats
continue, commands are still answered, bad setpoints are counted and never reach
the physics (the vehicle keeps hovering)."""

from __future__ import annotations

import json
import math
import random

import pytest
from pymavlink.dialects.v10 import common as mavlink1

from tests.helpers import mavutil

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

M = mavutil.mavlink
NAN, INF = math.nan, math.inf
HOVER_THRUST = 2.25 * 9.81 / 64.8


def test_bad_input_is_survived_counted_and_kept_from_physics(vehicle_and_client):
    sim, c = vehicle_and_client("--start", "hover")
    rng = random.Random(3)
    raw = c.conn.write  # sends to the vehicle (the last sender udpin heard)
    good = M.MAVLink_command_long_message(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0).pack(c.mav)
    level = [math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]  # level at the start yaw (NED pi/2)
    # enter offboard with a valid hover stream
    for _ in range(10):
        c.mav.set_attitude_target_send(0, 1, 1, 0x07, level, 0, 0, 0, HOVER_THRUST)
    ack = c.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    v1 = mavlink1.MAVLink(None, srcSystem=77, srcComponent=1)
    n_bad_setpoints = 0
    for i in range(300):
        raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))  # garbage
        bad_crc = bytearray(good)
        bad_crc[-1] ^= 0xFF
        raw(bytes(bad_crc))
        raw(good[: rng.randrange(1, len(good) - 1)])  # truncated
        raw(bytes([0xFE, rng.randrange(256)]) + bytes(rng.randrange(256) for _ in range(20)))
        raw(mavlink1.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(v1))  # MAVLink 1
        # a command for another system: must be ignored (no arming/disarming of us)
        c.mav.command_long_send(9, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
        bad = [
            lambda: c.mav.set_attitude_target_send(0, 1, 1, 0x07, level, 0, 0, 0, NAN),
            lambda: c.mav.set_attitude_target_send(0, 1, 1, 0x07, [NAN, 0, 0, 0], 0, 0, 0, 0.5),
            lambda: c.mav.set_attitude_target_send(0, 1, 1, 0x07, [0, 0, 0, 0], 0, 0, 0, 0.5),
            lambda: c.mav.set_attitude_target_send(0, 1, 1, 0x80, level, INF, 0, 0, 0.5),
            lambda: c.mav.hil_actuator_controls_send(0, [NAN] + [0.5] * 15, 0, 0),
            lambda: c.mav.set_actuator_control_target_send(0, 0, 1, 1, [0, NAN, 0, 0.5] + [0] * 4),
            lambda: c.mav.set_position_target_local_ned_send(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8, NAN, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0
            ),
        ]
        bad[i % len(bad)]()
        n_bad_setpoints += 1
        # clamped, not dropped: thrust out of range
        if i % 50 == 0:
            c.mav.set_attitude_target_send(0, 1, 1, 0x07, level, 0, 0, 0, 7.0)
        c.mav.set_attitude_target_send(0, 1, 1, 0x07, level, 0, 0, 0, HOVER_THRUST)
        if i % 30 == 0:
            c.collect(0.01)
    c.drain()
    # still alive: heartbeats go on, commands are answered, still flying where it was
    hb = c.wait_heartbeat(2.0)
    assert hb is not None and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    ack = c.command_long(M.MAV_CMD_REQUEST_MESSAGE, 148)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    lp = c.recv("LOCAL_POSITION_NED", 1.0)
    assert all(math.isfinite(v) for v in (lp.x, lp.y, lp.z, lp.vx, lp.vy, lp.vz))
    assert -2.5 < lp.z < -1.5  # hovering near 2 m, not fallen nor shot up
    assert sim.alive()
    assert sim.stop() == 0
    stats = json.loads(sim.stats_line.split("sim_bridge: stats ", 1)[1])
    assert sum(stats["setpoints"]["dropped"].values()) == n_bad_setpoints
    assert stats["setpoints"]["clamped"] >= 6
    assert stats["codec"]["rx_bad"] >= 300
    assert stats["codec"]["rx_mavlink1"] >= 300
    assert stats["server"]["ignored_other_target"] >= 300
    assert stats["server"]["handler_errors"] == 0
