"""Setpoint ownership over UDP, pymavlink owner (255/190) and intruder (66/1): the
owner flies; the intruder's setpoints do not move the vehicle (counted), its OFFBOARD
switch is denied with a STATUSTEXT, and they do not hold off the loss failsafe once
the owner goes silent; then the intruder may claim OFFBOARD, and the former owner,
now acting as a GCS, may still command Land.

Real time: positions are compared with a 0.3 m bound (a 5 m intruder target would
move the vehicle by metres in 2 s); the failsafe must come 0.9-1.6 s after the
owner's last setpoint (COM_OF_LOSS_T = 1 s plus scheduling slack)."""

from __future__ import annotations

import json
import math
import time

import pytest

from tests.helpers import Client, SimBridge, mavutil

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

M = mavutil.mavlink
HOLD, LAND, OFFBOARD = 0x03040000, 0x06040000, 0x00060000
MASK_POS = 0x0FF8  # position only, yaw ignored -> keep yaw


def _pos_sp(mav: M.MAVLink, p: tuple[float, float, float]) -> None:
    mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, MASK_POS, *p, 0, 0, 0, 0, 0, 0, 0, 0
    )


def _fly(owner: Client, p_owner, seconds: float, intruder=None, p_intr=None) -> tuple:  # noqa: ANN001
    """Stream at 50 Hz (owner unless p_owner is None; intruder if given); returns the
    max distance of LOCAL_POSITION_NED from p_owner and the intruder setpoints sent."""
    n_intr, dev = 0, 0.0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if p_owner is not None:
            _pos_sp(owner.mav, p_owner)
        if intruder is not None:
            _pos_sp(intruder.mav, p_intr)
            n_intr += 1
        for m in owner.collect(0.02, "LOCAL_POSITION_NED"):
            if p_owner is not None:
                dev = max(dev, math.dist((m.x, m.y, m.z), p_owner))
    return dev, n_intr


def test_owner_flies_intruder_ignored_and_counted_gcs_land_accepted():
    sim = SimBridge("--start", "hover")
    owner = Client(sim.api_port)
    intr = Client.__new__(Client)
    intr.conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{sim.bind_port}", source_system=66, source_component=1
    )
    intr.mav, intr.history = intr.conn.mav, []
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    try:
        assert owner.wait_heartbeat(5.0) is not None
        lp = owner.recv("LOCAL_POSITION_NED", 2.0)
        p0 = (lp.x, lp.y, lp.z)
        far = (p0[0] + 5.0, p0[1] - 5.0, p0[2] - 2.0)
        _fly(owner, p0, 0.3)
        assert owner.command_long(M.MAV_CMD_DO_SET_MODE, base, 6, 0).result == 0
        # 1. intruder's setpoints while the owner flies: no effect
        dev, n1 = _fly(owner, p0, 2.0, intr, far)
        assert dev < 0.3, dev
        # 2. intruder's OFFBOARD switch (and a takeoff) denied, with a STATUSTEXT
        owner.drain()
        intr.drain()  # its socket overflowed with telemetry while nobody read it
        intr.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, base, 6, 0, 0, 0, 0, 0)
        ack = intr.recv("COMMAND_ACK", 2.0)  # replies go to the requester only
        assert ack is not None and ack.result == M.MAV_RESULT_DENIED
        assert ack.target_system == 66
        txt = owner.wait_for("STATUSTEXT", 1.0, lambda m: "owned by 255/190" in m.text)
        assert txt is not None
        # 3. owner silent, intruder streaming: the failsafe still fires (not held off)
        owner.drain()
        _pos_sp(owner.mav, p0)  # the owner's last setpoint
        t_last = time.monotonic()
        hb, n3 = None, 0
        end = t_last + 3.0
        while hb is None and time.monotonic() < end:
            _pos_sp(intr.mav, far)
            n3 += 1
            hb = owner.recv(
                "HEARTBEAT", 0.02, lambda m: m.get_srcSystem() == 1 and m.custom_mode != OFFBOARD
            )
        assert hb is not None and hb.custom_mode == HOLD
        assert 0.9 <= time.monotonic() - t_last <= 1.6
        # 4. released: the intruder may now take OFFBOARD (its setpoints are fresh)
        _pos_sp(intr.mav, p0)
        intr.drain()
        intr.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, base, 6, 0, 0, 0, 0, 0)
        ack = intr.recv("COMMAND_ACK", 2.0)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        _, n = _fly(owner, None, 0.2, intr, p0)  # the new owner streams
        # 5. the old owner, now a GCS: its setpoints ignored, its Land accepted
        _pos_sp(owner.mav, far)
        ack = owner.command_long(M.MAV_CMD_DO_SET_MODE, base, 4, 6)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert owner.recv("HEARTBEAT", 1.0, lambda m: m.custom_mode == LAND) is not None
        assert sim.stop() == 0
    finally:
        owner.close()
        intr.conn.close()
        sim.stop()
    st = json.loads(sim.stats_line.split("sim_bridge: stats ", 1)[1])["ownership"]
    # step 1 exactly, step 3 until the failsafe (the last few came after it), step 5's one
    assert n1 + n3 - 5 <= st["setpoints_refused"] <= n1 + n3 + 1, (st, n1, n3)
    assert st["commands_refused"] == 1
    assert st["claims"] == 2 and st["releases"] == 2 and st["owner"] is None
