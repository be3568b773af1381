"""Frames and quaternion order on the wire, each end against the MAVLink convention.

MAVLink carries world NED (x north, y east, z down), body FRD (x forward, y
right, z down) and quaternions scalar-first [w, x, y, z] (common.xml,
ODOMETRY.q / SET_ATTITUDE_TARGET.q: "w, x, y, z order, zero-rotation is 1, 0,
0, 0"). Inside, both processes use ENU / FLU. The expected wire values here
are written by hand from those definitions (a level vehicle facing north is
the identity in NED; FLU roll right-side-down is FRD roll right-side-down), not
computed with quadcore.rotations: a conversion misunderstood in quadcore (and
therefore by both processes alike) would pass a test built on it.
"""

from __future__ import annotations

import math

import pytest

from offboard.controllers import ControlOutput
from offboard.link.codec import MavCodec
from offboard.link.setpoints import SetpointEncoder
from offboard.link.telemetry import decode_odometry
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from quadcore.wire.scales import WireScales
from sim_bridge.config import SimBridgeConfig
from sim_bridge.fc import setpoints as sp
from sim_bridge.fc.modes import Mode
from sim_bridge.link.codec import mavlink
from sim_bridge.link.telemetry import TelemetryBuilder
from sim_bridge.vehicle import Vehicle

CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)
PARAMS = load_config("configs/vehicle/px4_quad_x.yaml", VehicleParams)
SCENARIO = load_scenario("configs/scenario/hover.yaml")
C, S = math.cos(0.15), math.sin(0.15)  # half of a 0.3 rad rotation


def vehicle_at(pos_enu, vel_enu, q_enu_flu, omega_flu) -> Vehicle:
    """The vehicle core with its plant state set directly (a unit test of the
    state -> telemetry path; the cached NED view is invalidated)."""
    v = Vehicle(PARAMS, SCENARIO, CFG.fc, "hover")
    v.x = [*pos_enu, *vel_enu, *q_enu_flu, *omega_flu, *v.x[13:17]]
    v._state_k = -1
    return v


def odometry_of(v: Vehicle):
    builder = TelemetryBuilder(mavlink.MAVLink(None, 1, 1), 47.0, 8.0, 400.0, v.home_ned_m)
    return builder.stream(mavlink.MAVLINK_MSG_ID_ODOMETRY, v.snapshot(), None)


# q_enu_flu of: level facing north (yaw_enu = +90 deg), and rolled +0.3 rad
# (right side down) while facing north: rotations written out by hand
R2 = math.sqrt(0.5)
NORTH = (R2, 0.0, 0.0, R2)
NORTH_ROLLED = (R2 * C, R2 * S, R2 * S, R2 * C)  # Rz(90 deg) Rx(0.3)


def test_vehicle_odometry_is_ned_frd_w_first():
    v = vehicle_at((1.0, 2.0, 3.0), (0.0, 1.5, -0.5), NORTH, (0.1, 0.2, 0.3))
    m = odometry_of(v)
    assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.0, -3.0))  # north = ENU y, down = -up
    assert list(m.q) == pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-7)  # identity in NED
    # body FRD velocity: north while facing north is forward; sinking 0.5 m/s is +z (down)
    assert m.child_frame_id == mavlink.MAV_FRAME_BODY_FRD
    assert (m.vx, m.vy, m.vz) == pytest.approx((1.5, 0.0, 0.5), abs=1e-7)
    assert (m.rollspeed, m.pitchspeed, m.yawspeed) == pytest.approx((0.1, -0.2, -0.3))


def test_vehicle_odometry_roll_and_east_facing():
    m = odometry_of(vehicle_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), NORTH_ROLLED, (0.0, 0.0, 0.0)))
    # FRD roll +0.3 (right side down) about north: q = (cos 0.15, sin 0.15, 0, 0)
    assert list(m.q) == pytest.approx([C, S, 0.0, 0.0], abs=1e-7)
    east = (1.0, 0.0, 0.0, 0.0)  # q_enu_flu identity: facing east, level
    m = odometry_of(vehicle_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), east, (0.0, 0.0, 0.0)))
    # facing east is NED yaw +90 deg (clockwise from north seen from above)
    assert list(m.q) == pytest.approx([R2, 0.0, 0.0, R2], abs=1e-7)


def test_offboard_decodes_ned_frd_w_first():
    vehicle, client = MavCodec(1, 1), MavCodec(245, 191)
    nan21 = [math.nan] * 21
    msg = vehicle.mav.odometry_encode(
        5_000, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, 2.0, 1.0, -3.0,
        [C, S, 0.0, 0.0], 1.5, 0.0, 0.5, 0.1, -0.2, -0.3, nan21, nan21,
    )  # fmt: skip
    (m,) = client.decode(vehicle.encode(msg))
    s = decode_odometry(m).state
    assert s.pos_enu == pytest.approx((1.0, 2.0, 3.0), abs=1e-6)
    assert s.vel_enu == pytest.approx((0.0, 1.5, -0.5), abs=1e-6)
    # roll +0.3 right side down facing north: FLU roll +0.3, yaw_enu +90 deg
    assert s.euler_rad == pytest.approx((0.3, 0.0, math.pi / 2), abs=1e-6)
    assert s.omega_flu == pytest.approx((0.1, 0.2, 0.3), abs=1e-6)


def _out(x1d=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)) -> ControlOutput:
    return ControlOutput((20.0, 0.0, 0.0, 0.0), x1d, rates, (500.0,) * 4, False, False, {})


def test_offboard_attitude_and_rates_setpoints_are_ned_frd_w_first():
    client, vehicle = MavCodec(245, 191), MavCodec(1, 1)
    norm = WireScales.from_vehicle(PARAMS)

    def sent(level, out):
        msg = SetpointEncoder(client.mav, level, norm, (1, 1)).encode(out, 1_000_000)
        (m,) = vehicle.decode(client.encode(msg))
        return m

    m = sent("attitude", _out(x1d=(0.3, 0.0, math.pi / 2)))
    q = list(m.q) if m.q[0] >= 0.0 else [-v for v in m.q]  # q and -q: the same rotation
    assert q == pytest.approx([C, S, 0.0, 0.0], abs=1e-7)
    m = sent("rates", _out(rates=(0.1, 0.2, 0.3)))
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == pytest.approx(
        (0.1, -0.2, -0.3), abs=1e-7
    )


def test_vehicle_reads_the_attitude_setpoint_w_first():
    stats = sp.SetpointStats()
    att = sp.from_attitude_target(0x07, [C, S, 0.0, 0.0], (0.0, 0.0, 0.0), 0.4, (3.0,) * 3, stats)
    assert att.q_ned_frd == pytest.approx((C, S, 0.0, 0.0), abs=1e-12)


def _offboard_vehicle() -> Vehicle:
    v = Vehicle(PARAMS, SCENARIO, CFG.fc, "hover")
    v.submit_setpoint(sp.RatesSetpoint((0.0, 0.0, 0.0), v.onboard.hover_thrust_norm))
    assert v.commander.set_mode(0.0, Mode.OFFBOARD, v.state_ned().pos_ned_m, 0.0).accepted
    return v


def test_vehicle_torque_setpoint_is_frd():
    """SET_ACTUATOR_CONTROL_TARGET torques are FRD: +pitch is nose up, +yaw is
    clockwise seen from above. In the plant (FLU) those are -q-dot and -r-dot;
    +roll (right side down) is +p-dot in both."""
    v = _offboard_vehicle()
    hover = v.onboard.hover_thrust_norm
    signs = []
    for torque in ((0.1, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.1)):
        w = v.onboard.direct_rotor_speeds(sp.ThrustTorqueSetpoint(torque, hover))
        x = [*v.x[:13], *w]
        dx = v.plant.derivative(x, w)
        signs.append(tuple(round(math.copysign(1.0, d)) if abs(d) > 1e-9 else 0 for d in dx[10:13]))
    assert signs == [(1, 0, 0), (0, -1, 0), (0, 0, -1)]
