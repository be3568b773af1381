"""Frame, quaternion and setpoint-normalisation conversions at the link edge."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.controllers import ControlOutput
from offboard.link.codec import MavCodec
from offboard.link.setpoints import (
    ATT_MASK_ATTITUDE,
    ATT_MASK_RATES,
    SetpointEncoder,
    attitude_q_ned_frd,
    thrust_torque_norm,
)
from offboard.link.telemetry import (
    decode_heartbeat,
    decode_odometry,
    decode_rotor_speeds,
    mode_name,
)
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import load_config
from quadcore.rotations import (
    enu_to_ned,
    euler_from_quat,
    flu_to_frd,
    q_enu_flu_to_ned_frd,
    q_ned_frd_to_enu_flu,
    quat_conj,
    quat_from_euler,
    quat_rotate,
)
from quadcore.wire.scales import WireScales, collective_thrust_norm, motor_u_from_speed
from tests.helpers import REPO

VEHICLE = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)
NORM = WireScales.from_vehicle(VEHICLE)
angle = st.floats(-1.2, 1.2)
yaw = st.floats(-3.1, 3.1)
small = st.floats(-20.0, 20.0)


def _through_wire(vehicle_codec: MavCodec, client: MavCodec, msg):
    (out,) = client.decode(vehicle_codec.encode(msg))
    return out


def out_with(U=(22.0, 0.0, 0.0, 0.0), x1d=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), w=(500.0,) * 4):
    return ControlOutput(tuple(U), tuple(x1d), tuple(rates), tuple(w), False, False, {})


@settings(max_examples=200, deadline=None)
@given(U1=st.floats(0.0, 64.8))
def test_collective_thrust_matches_the_vehicle_normalisation(U1):
    # The vehicle applies U1 = thrust * thrust_max; offboard sends U1/(m g) * MPC_THR_HOVER,
    # with MPC_THR_HOVER = m g / thrust_max on our vehicle: the round trip is exact.
    thrust = collective_thrust_norm(U1, NORM)
    assert thrust * NORM.thrust_max_N == pytest.approx(U1, rel=1e-12, abs=1e-12)


def test_collective_thrust_uses_the_vehicles_hover_thrust():
    # On a real PX4 with hover thrust 0.5, the weight maps to 0.5 whatever the airframe.
    n = WireScales.from_vehicle(VEHICLE, hover_thrust_norm=0.5)
    assert collective_thrust_norm(n.weight_N, n) == pytest.approx(0.5)
    assert collective_thrust_norm(1e6, n) == 1.0
    assert collective_thrust_norm(-3.0, n) == 0.0
    assert collective_thrust_norm(math.nan, n) == 0.0


@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(U1=st.floats(0.0, 64.8), U2=small, U3=small, U4=st.floats(-0.4, 0.4))
def test_thrust_torque_normalisation_inverts_to_the_flu_moments(U1, U2, U3, U4):
    roll, pitch, yaw_, thrust = thrust_torque_norm((U1, U2, U3, U4), NORM)
    # the vehicle: tau_frd = (c0 TQ_RP, c1 TQ_RP, c2 TQ_Y), U1 = c3 thrust_max; FRD -> FLU
    tau_flu = flu_to_frd(
        (
            roll * NORM.torque_rp_max_N_m,
            pitch * NORM.torque_rp_max_N_m,
            yaw_ * NORM.torque_yaw_max_N_m,
        )
    )
    for got, want, lim in zip(
        tau_flu,
        (U2, U3, U4),
        (NORM.torque_rp_max_N_m,) * 2 + (NORM.torque_yaw_max_N_m,),
        strict=True,
    ):
        assert got == pytest.approx(max(-lim, min(lim, want)), abs=1e-9)
    assert thrust * NORM.thrust_max_N == pytest.approx(U1, abs=1e-9)


def test_thrust_torque_signs_are_frd():
    # FLU -> FRD: x stays, y and z flip sign
    r, p, y, _ = thrust_torque_norm((20.0, 1.0, 1.0, 0.1), NORM)
    assert r > 0 and p < 0 and y < 0


@settings(max_examples=200, deadline=None)
@given(w=st.lists(st.floats(0.0, 900.0), min_size=4, max_size=4))
def test_motor_command_is_linear_in_speed(w):
    u = motor_u_from_speed(tuple(w), NORM)
    back = [NORM.w_min_rad_s + ui * (NORM.w_max_rad_s - NORM.w_min_rad_s) for ui in u]
    assert back == pytest.approx(w, abs=1e-9)
    assert all(0.0 <= ui <= 1.0 for ui in u)


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(phi=angle, theta=angle, psi=yaw)
def test_attitude_quaternion_is_frd_relative_to_ned(phi, theta, psi):
    q = attitude_q_ned_frd((phi, theta, psi))
    assert math.isclose(sum(v * v for v in q), 1.0, rel_tol=1e-12)
    # the body x axis (forward) is the same physical vector in both conventions
    q_enu = quat_from_euler(phi, theta, psi)
    fwd_enu = quat_rotate(q_enu, (1.0, 0.0, 0.0))
    fwd_ned = quat_rotate(q, (1.0, 0.0, 0.0))
    assert fwd_ned == pytest.approx(enu_to_ned(fwd_enu), abs=1e-12)
    # body z: FLU up = -FRD down
    up_enu = quat_rotate(q_enu, (0.0, 0.0, 1.0))
    down_ned = quat_rotate(q, (0.0, 0.0, 1.0))
    assert down_ned == pytest.approx(tuple(-v for v in enu_to_ned(up_enu)), abs=1e-12)
    # and back
    assert euler_from_quat(q_ned_frd_to_enu_flu(q)) == pytest.approx((phi, theta, psi), abs=1e-9)


def test_level_north_facing_is_identity_ned():
    # yaw_enu = pi/2 faces north (ENU y): in NED that is yaw 0, q = identity
    q = attitude_q_ned_frd((0.0, 0.0, math.pi / 2))
    assert tuple(abs(v) for v in q) == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-12)


def test_setpoint_messages_have_px4_type_masks_and_fields():
    client, vehicle = MavCodec(245, 191), MavCodec(1, 1)

    def enc(level):
        e = SetpointEncoder(client.mav, level, NORM, (1, 1))
        return _through_wire(client, vehicle, e.encode(
            out_with(U=(NORM.weight_N, 0.1, -0.2, 0.05), x1d=(0.1, -0.05, 0.3),
                     rates=(0.2, 0.3, -0.4)), 123_456_789))  # fmt: skip

    m = enc("attitude")
    assert m.get_type() == "SET_ATTITUDE_TARGET"
    assert m.type_mask == ATT_MASK_ATTITUDE == 0x07
    assert (m.target_system, m.target_component) == (1, 1)
    assert m.time_boot_ms == 123_456
    assert tuple(m.q) == pytest.approx(attitude_q_ned_frd((0.1, -0.05, 0.3)), abs=1e-7)
    assert m.thrust == pytest.approx(NORM.hover_thrust_norm, abs=1e-7)
    m = enc("rates")
    assert m.type_mask == ATT_MASK_RATES == 0x80
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == pytest.approx(
        (0.2, -0.3, 0.4), abs=1e-7
    )
    assert tuple(m.q) == (1.0, 0.0, 0.0, 0.0)  # valid even though ignored
    m = enc("thrust_torque")
    assert m.get_type() == "SET_ACTUATOR_CONTROL_TARGET" and m.group_mlx == 0
    assert m.time_usec == 123_456_789
    assert m.controls[3] == pytest.approx(NORM.weight_N / NORM.thrust_max_N, abs=1e-7)
    m = enc("motors")
    assert m.get_type() == "HIL_ACTUATOR_CONTROLS"
    assert m.mode & 128 and m.time_usec == 123_456_789
    assert list(m.controls[:4]) == pytest.approx([500.0 / 900.0] * 4, abs=1e-7)
    assert list(m.controls[4:]) == [0.0] * 12


@settings(max_examples=100, deadline=None)
@given(
    pos=st.tuples(small, small, small),
    vel=st.tuples(small, small, small),
    phi=angle,
    theta=angle,
    psi=yaw,
    om=st.tuples(small, small, small),
    body_frame=st.booleans(),
)
def test_odometry_decodes_to_enu_flu_in_both_velocity_frames(
    pos, vel, phi, theta, psi, om, body_frame
):
    vehicle, client = MavCodec(1, 1), MavCodec(245, 191)
    q_enu = quat_from_euler(phi, theta, psi)
    q_ned = q_enu_flu_to_ned_frd(q_enu)
    vel_ned = enu_to_ned(vel)
    v = quat_rotate(quat_conj(q_ned), vel_ned) if body_frame else vel_ned
    nan21 = [math.nan] * 21
    msg = vehicle.mav.odometry_encode(
        42_000, 1, 12 if body_frame else 1, *enu_to_ned(pos), list(q_ned), *v,
        *flu_to_frd(om), nan21, nan21,
    )  # fmt: skip
    s = decode_odometry(_through_wire(vehicle, client, msg), 3.0)
    assert s.time_usec == 42_000
    tol = 1e-5 * (1 + max(map(abs, (*pos, *vel, *om))))  # float32 on the wire
    assert s.state.pos_enu == pytest.approx(pos, abs=tol)
    assert s.state.vel_enu == pytest.approx(vel, abs=tol)
    assert s.state.omega_flu == pytest.approx(om, abs=tol)
    assert s.state.euler_rad == pytest.approx((phi, theta, psi), abs=1e-5)
    assert s.state.rotor_speed_sum_rad_s == 3.0


def test_odometry_with_bad_frame_or_quaternion_is_rejected():
    vehicle, client = MavCodec(1, 1), MavCodec(245, 191)
    nan21 = [math.nan] * 21
    for frame, child, q in ((8, 1, [1, 0, 0, 0]), (1, 7, [1, 0, 0, 0]), (1, 1, [0, 0, 0, 0]),
                            (1, 1, [math.nan, 0, 0, 0])):  # fmt: skip
        m = vehicle.mav.odometry_encode(1, frame, child, 0, 0, 0, q, 0, 0, 0, 0, 0, 0, nan21, nan21)
        assert decode_odometry(_through_wire(vehicle, client, m)) is None


@pytest.mark.parametrize("field", range(9))
@pytest.mark.parametrize("value", [math.inf, -math.nan, 3.4e38, 2e6, -2e6])
def test_odometry_with_non_finite_or_implausible_values_is_rejected(field, value):
    # position beyond 1e6 m, speed beyond 1e3 m/s, rate beyond 1e3 rad/s: dropped at
    # the link edge so no controller ever computes with them (also fuzzed:
    # tests/unit/test_offboard_fuzz.py)
    vehicle, client = MavCodec(1, 1), MavCodec(245, 191)
    nan21 = [math.nan] * 21
    v = [0.0] * 9
    v[field] = value
    m = vehicle.mav.odometry_encode(1, 1, 1, *v[:3], [1, 0, 0, 0], *v[3:], nan21, nan21)
    assert decode_odometry(_through_wire(vehicle, client, m)) is None
    v[field] = 999.0  # large but plausible: accepted
    m = vehicle.mav.odometry_encode(1, 1, 1, *v[:3], [1, 0, 0, 0], *v[3:], nan21, nan21)
    assert decode_odometry(_through_wire(vehicle, client, m)) is not None


def test_rotor_speeds_non_finite_or_implausible_are_rejected():
    vehicle, client = MavCodec(1, 1), MavCodec(245, 191)
    for bad in (math.nan, math.inf, 3.4e38, -2e6):
        rpm = [5000.0, bad, 5000.0, 5000.0] + [0.0] * 28
        m = _through_wire(vehicle, client, vehicle.mav.actuator_output_status_encode(7, 15, rpm))
        assert decode_rotor_speeds(m) is None


def test_rotor_speeds_from_actuator_output_status_and_signed_sum():
    vehicle, client = MavCodec(1, 1), MavCodec(245, 191)
    rpm = [5000.0, 5000.0, 4000.0, 4000.0]
    m = _through_wire(
        vehicle, client, vehicle.mav.actuator_output_status_encode(7, 15, rpm + [0.0] * 28)
    )
    t, w = decode_rotor_speeds(m)
    assert t == 7 and w == pytest.approx([r * math.pi / 30 for r in rpm], rel=1e-6)
    # PX4 quad-X: 1, 2 CCW (+), 3, 4 CW (-)
    assert Mixer(VEHICLE).signed_speed_sum(w) == pytest.approx(2000 * math.pi / 30, rel=1e-6)
    assert decode_rotor_speeds(m, actuator_output_is_rpm=False) is None


def test_heartbeat_and_modes():
    vehicle, client = MavCodec(1, 1), MavCodec(245, 191)
    hb = decode_heartbeat(
        _through_wire(vehicle, client, vehicle.mav.heartbeat_encode(2, 12, 129, 6 << 16, 4))
    )
    assert hb.autopilot == "px4" and hb.armed and hb.in_offboard and hb.mode_name == "OFFBOARD"
    hb = decode_heartbeat(
        _through_wire(vehicle, client, vehicle.mav.heartbeat_encode(2, 3, 1, 4, 3))
    )
    assert hb.autopilot == "ardupilot" and not hb.armed and hb.in_offboard  # GUIDED
    assert mode_name("px4", (4 << 16) | (6 << 24)) == "AUTO.LAND"
    assert (
        decode_heartbeat(
            _through_wire(vehicle, client, vehicle.mav.heartbeat_encode(6, 8, 0, 0, 0))
        )
        is None
    )


def test_codec_survives_garbage_and_truncated_frames():
    vehicle, client = MavCodec(1, 1), MavCodec(245, 191)
    hb = vehicle.encode(vehicle.mav.heartbeat_encode(2, 12, 0, 0, 3))
    assert client.decode(b"\x00garbage\xfd\x09") == []
    assert client.decode(hb[:7]) == []  # truncated: dropped with its datagram
    (m,) = client.decode(hb)  # the next datagram is not swallowed
    assert m.get_type() == "HEARTBEAT"
    assert client.statistics()["decoded"] == 1
    # an id the dialect does not know is dropped and counted (pymavlink hands such
    # frames out before checking CRC or signature)
    unknown = bytearray(hb)
    unknown[7:10] = (0x08, 0x00, 0x02)  # msgid 131080
    assert client.decode(bytes(unknown)) == [] and client.statistics()["unknown_ids"] == 1


def test_codec_sequence_numbers_increase():
    vehicle = MavCodec(1, 1)
    seqs = [vehicle.encode(vehicle.mav.heartbeat_encode(2, 12, 0, 0, 3))[4] for _ in range(300)]
    assert seqs[:3] == [0, 1, 2] and seqs[256] == 0
