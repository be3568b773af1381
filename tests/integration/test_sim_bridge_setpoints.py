"""Each offboard setpoint message moves the vehicle as its documented semantics say.

The vehicle starts airborne (armed, Hold at 2 m), the client streams the
setpoint at 50 Hz, switches to OFFBOARD and watches the state. Frames: NED
world, FRD body (climb = z decreasing; positive roll = right side down, and
then the vehicle accelerates to its right). Real time: bounds are on
the state reached, with margins for +-0.2 s of scheduling jitter.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import pytest

from tests.helpers import Client, mavutil

M = mavutil.mavlink
OFFBOARD = 0x00060000
HOVER_THRUST = 2.25 * 9.81 / 64.8  # MPC_THR_HOVER = m g / thrust_max_N
U_HOVER = math.sqrt(2.25 * 9.81 / (4 * 2.0e-5)) / 900.0  # w_h / w_max (w_min = 0)


def _fly(c: Client, send: Callable[[], None], seconds: float) -> tuple[list, list]:
    """Stream ``send`` at 50 Hz, enter OFFBOARD, keep streaming; (positions, attitudes)."""
    for _ in range(15):
        send()
        time.sleep(0.02)
    ack = c.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    c.drain()
    pos, att = [], []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        send()
        for m in c.collect(0.02, ["LOCAL_POSITION_NED", "ATTITUDE"]):
            (pos if m.get_type() == "LOCAL_POSITION_NED" else att).append(m)
    return pos, att


def _quat_roll_yaw(roll: float, yaw: float) -> list[float]:
    """q_ned_frd for Z-Y-X Euler (roll, 0, yaw)."""
    cr, sr, cy, sy = math.cos(roll / 2), math.sin(roll / 2), math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cy, sr * cy, sr * sy, cr * sy]


@pytest.mark.slow
def test_attitude_target_thrust_above_hover_climbs(vehicle_and_client):
    _sim, c = vehicle_and_client("--start", "hover")

    def send() -> None:
        c.mav.set_attitude_target_send(0, 1, 1, 0x07, [1, 0, 0, 0], 0, 0, 0, HOVER_THRUST + 0.1)

    pos, att = _fly(c, send, 1.5)
    assert pos[0].z > -2.1 and pos[-1].z < pos[0].z - 0.4  # climbs: NED z decreases
    assert max(abs(a.roll) + abs(a.pitch) for a in att) < 0.05  # stays level


@pytest.mark.slow
def test_attitude_target_positive_roll_tilts_right_and_moves_right(vehicle_and_client):
    _sim, c = vehicle_and_client("--start", "hover")
    roll = 0.15
    yaw = c.recv("ATTITUDE", 2.0).yaw  # hover.yaml faces ENU x = east: NED yaw pi/2
    q = _quat_roll_yaw(roll, yaw)

    def send() -> None:
        c.mav.set_attitude_target_send(0, 1, 1, 0x07, q, 0, 0, 0, HOVER_THRUST / math.cos(roll))

    pos, att = _fly(c, send, 1.5)
    assert abs(att[-1].roll - roll) < 0.03 and abs(att[-1].pitch) < 0.03
    assert abs(att[-1].yaw - yaw) < 0.05
    right = (-math.sin(yaw), math.cos(yaw))  # body +y (right) in NED
    v_right = pos[-1].vx * right[0] + pos[-1].vy * right[1]
    v_fwd = pos[-1].vx * right[1] - pos[-1].vy * right[0]
    assert v_right > 0.8 and abs(v_fwd) < 0.2  # tilted right: accelerates to its right
    assert abs(pos[-1].z - pos[0].z) < 0.3  # thrust / cos(roll) holds altitude


def test_attitude_target_body_rates_mask_0x80(vehicle_and_client):
    _sim, c = vehicle_and_client("--start", "hover")
    state = {"rate": 0.0}

    def send() -> None:
        c.mav.set_attitude_target_send(0, 1, 1, 0x80, [1, 0, 0, 0], state["rate"], 0, 0,
                                       HOVER_THRUST)  # fmt: skip

    _pos, att = _fly(c, send, 0.3)
    assert abs(att[-1].roll) < 0.05  # zero rates: stays level
    state["rate"] = 0.5
    end = time.monotonic() + 0.4
    rolls = []
    while time.monotonic() < end:
        send()
        rolls += [m.roll for m in c.collect(0.02, "ATTITUDE")]
    assert rolls[-1] > 0.1  # +0.5 rad/s for 0.4 s: rolled right by ~0.2 rad


def test_actuator_control_target_thrust_and_roll_torque(vehicle_and_client):
    _sim, c = vehicle_and_client("--start", "hover")
    ctl = {"roll": 0.0}

    def send() -> None:
        controls = [ctl["roll"], 0.0, 0.0, HOVER_THRUST + 0.1, 0, 0, 0, 0]
        c.mav.set_actuator_control_target_send(0, 0, 1, 1, controls)

    pos, att = _fly(c, send, 0.8)
    assert pos[-1].z < pos[0].z - 0.1  # thrust above hover: climbs
    assert max(abs(a.rollspeed) for a in att) < 0.05  # zero torques: no rotation
    ctl["roll"] = 0.01  # 0.04 N m: small positive roll torque
    end = time.monotonic() + 0.3
    rates = []
    while time.monotonic() < end:
        send()
        rates += [m.rollspeed for m in c.collect(0.02, "ATTITUDE")]
    assert rates[-1] > 0.1


@pytest.mark.slow
def test_hil_actuator_controls_motor_order_and_scale(vehicle_and_client):
    _sim, c = vehicle_and_client("--start", "hover")
    u = {"right": U_HOVER + 0.05, "left": U_HOVER + 0.05}

    def send() -> None:
        r, l = u["right"], u["left"]
        controls = [r, l, l, r] + [0.0] * 12  # motors 1 FR, 2 RL, 3 FL, 4 RR
        c.mav.hil_actuator_controls_send(0, controls, 0, 0)

    pos, att = _fly(c, send, 0.8)
    assert pos[-1].z < pos[0].z - 0.1  # all above hover speed: climbs
    assert max(abs(a.rollspeed) for a in att) < 0.05
    u["right"], u["left"] = U_HOVER - 0.01, U_HOVER + 0.01  # right rotors slower
    end = time.monotonic() + 0.3
    rates = []
    while time.monotonic() < end:
        send()
        rates += [m.rollspeed for m in c.collect(0.02, "ATTITUDE")]
    assert rates[-1] > 0.1  # right side drops: positive roll


@pytest.mark.slow
def test_position_target_local_ned_position(vehicle_and_client):
    _sim, c = vehicle_and_client("--start", "hover")
    mask = 8 | 16 | 32 | 64 | 128 | 256 | 2048  # position + yaw

    def send() -> None:
        c.mav.set_position_target_local_ned_send(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, 1.0, -0.5, -3.0, 0, 0, 0, 0, 0, 0, 0.0, 0
        )

    pos, _att = _fly(c, send, 6.0)
    p = pos[-1]
    assert math.dist((p.x, p.y, p.z), (1.0, -0.5, -3.0)) < 0.25


@pytest.mark.slow
def test_position_target_local_ned_velocity(vehicle_and_client):
    _sim, c = vehicle_and_client("--start", "hover")
    mask = 1 | 2 | 4 | 64 | 128 | 256 | 1024 | 2048  # velocity only

    def send() -> None:
        c.mav.set_position_target_local_ned_send(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, 0.5, 0.0, -1.0, 0, 0, 0, 0, 0
        )

    pos, _att = _fly(c, send, 2.5)
    p = pos[-1]
    assert abs(p.vz + 1.0) < 0.15 and abs(p.vx - 0.5) < 0.15 and abs(p.vy) < 0.1
    assert p.z < pos[0].z - 1.2
