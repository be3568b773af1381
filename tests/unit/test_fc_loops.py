"""Onboard loops, alone and closed around the plant in the vehicle core (no sockets)."""

from __future__ import annotations

import math

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.rotations import euler_from_quat, quat_from_euler
from quadcore.scenario import load_scenario
from sim_bridge.config import SimBridgeConfig
from sim_bridge.fc import setpoints as sp
from sim_bridge.fc.loops import AttitudeControl, RateControl, body_z_to_attitude, yaw_of
from sim_bridge.fc.modes import Mode
from sim_bridge.vehicle import Vehicle

CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)
PARAMS = load_config("configs/vehicle/px4_quad_x.yaml", VehicleParams)
SCENARIO = load_scenario("configs/scenario/hover.yaml")


def _offboard_vehicle() -> Vehicle:
    v = Vehicle(PARAMS, SCENARIO, CFG.fc, "hover")
    v.submit_setpoint(sp.RatesSetpoint((0.0, 0.0, 0.0), v.onboard.hover_thrust_norm))
    assert v.commander.set_mode(0.0, Mode.OFFBOARD, v.state_ned().pos_ned_m, 0.0).accepted
    return v


def _run(v: Vehicle, s, seconds: float) -> None:  # noqa: ANN001
    for _ in range(round(seconds / v.dt)):
        v.submit_setpoint(s)
        v.step()


def test_attitude_error_signs_frd():
    att = AttitudeControl(CFG.fc.gains)
    level = (1.0, 0.0, 0.0, 0.0)
    rates = att.update(level, quat_from_euler(0.1, 0.0, 0.0))
    assert rates[0] > 0 and abs(rates[1]) < 1e-12 and abs(rates[2]) < 1e-12
    rates = att.update(level, quat_from_euler(0.0, -0.1, 0.3))
    assert rates[1] < 0 and rates[2] > 0
    big = att.update(level, quat_from_euler(3.0, 0.0, 0.0))
    assert big[0] == CFG.fc.gains.max_rate_rad_s.x  # rate limited


def test_body_z_to_attitude_keeps_yaw_and_tilt():
    q = body_z_to_attitude((0.0, 0.0, 1.0), 0.7)
    assert abs(yaw_of(q) - 0.7) < 1e-12
    tilted = (0.0, math.sin(0.2), math.cos(0.2))  # z_body leaning east -> roll left
    roll, _pitch, _yaw = euler_from_quat(body_z_to_attitude(tilted, 0.0))
    assert abs(roll + 0.2) < 1e-9


def test_rate_integral_frozen_when_saturated_and_reset_on_ground():
    rc = RateControl(CFG.fc.gains, PARAMS)
    for _ in range(100):
        rc.update((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.001, saturated=False, landed=False)
    i0 = rc.integral[0]
    assert i0 > 0
    for _ in range(100):
        rc.update((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.001, saturated=True, landed=False)
    assert rc.integral[0] == i0
    for _ in range(10_000):
        rc.update((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.001, saturated=False, landed=False)
    assert rc.integral[0] == CFG.fc.gains.rate_integral_limit_rad_s2  # clamped
    rc.update((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.001, saturated=False, landed=True)
    assert rc.integral[0] == 0.0


def test_closed_loop_attitude_setpoint_tracks_roll_and_keeps_yaw():
    v = _offboard_vehicle()
    yaw0 = yaw_of(v.state_ned().q_ned_frd)
    q_sp = quat_from_euler(0.2, 0.0, yaw0)
    _run(v, sp.AttitudeSetpoint(q_sp, v.onboard.hover_thrust_norm / math.cos(0.2), 0.0), 1.0)
    roll, pitch, yaw = euler_from_quat(v.state_ned().q_ned_frd)
    assert abs(roll - 0.2) < 0.01 and abs(pitch) < 0.01 and abs(yaw - yaw0) < 0.01
    assert abs(v.state_ned().vel_ned_m_s[2]) < 0.1  # thrust / cos(roll) keeps altitude


def test_closed_loop_rates_setpoint():
    v = _offboard_vehicle()
    _run(v, sp.RatesSetpoint((0.0, 0.0, 0.5), v.onboard.hover_thrust_norm), 1.0)
    assert abs(v.state_ned().omega_frd_rad_s[2] - 0.5) < 0.05


def test_closed_loop_position_setpoint_and_hold():
    v = _offboard_vehicle()
    target = (1.0, -1.0, -3.0)
    _run(v, sp.PositionSetpoint(target, (None, None, None), None, None), 8.0)
    assert math.dist(v.state_ned().pos_ned_m, target) < 0.05
    assert v.commander.set_mode(v.t_s, Mode.HOLD, v.state_ned().pos_ned_m, 0.0).accepted
    p0 = v.state_ned().pos_ned_m
    for _ in range(2000):
        v.step()
    assert math.dist(v.state_ned().pos_ned_m, p0) < 0.05


def test_thrust_torque_and_motor_semantics_match_mixer():
    v = _offboard_vehicle()
    v.submit_setpoint(sp.ThrustTorqueSetpoint((0.0, 0.0, 0.0), 0.5))
    v.step()
    U1 = v.plant.mixer.forward(v.w_cmd)[0]
    assert abs(U1 - 0.5 * PARAMS.thrust_max_N) < 1e-9  # U1 = c3 * thrust_max_N
    v.submit_setpoint(sp.MotorsSetpoint((0.0, 0.25, 0.5, 1.0)))
    v.step()
    w_max = PARAMS.rotor_speed_max_rad_s
    assert v.w_cmd == (0.0, 0.25 * w_max, 0.5 * w_max, w_max)  # linear in speed
    v.submit_setpoint(sp.ThrustTorqueSetpoint((0.1, 0.0, 0.0), 0.5))
    v.step()
    _U1, U2, _U3, _U4 = v.plant.mixer.forward(v.w_cmd)
    tq_rp = PARAMS.thrust_coeff_N_s2 * PARAMS.arm_length_m * w_max**2
    assert abs(U2 - 0.1 * tq_rp) < 1e-9  # FRD roll = FLU roll (x unchanged)


def test_vehicle_state_ned_matches_the_rotation_helpers():
    import random

    from quadcore.rotations import enu_to_ned, flu_to_frd, q_enu_flu_to_ned_frd, quat_normalize

    v = Vehicle(PARAMS, SCENARIO, CFG.fc, "hover")
    rng = random.Random(0)
    for _ in range(200):
        q = quat_normalize(tuple(rng.gauss(0, 1) for _ in range(4)))
        v.x = [rng.uniform(-5, 5) for _ in range(6)] + list(q) + [rng.uniform(-1, 1)] * 3 + [0] * 4
        v.k += 1  # invalidates the per-step cache
        s = v.state_ned()
        ref = q_enu_flu_to_ned_frd(q)
        sign = 1.0 if ref[0] * s.q_ned_frd[0] + ref[1] * s.q_ned_frd[1] >= 0 else -1.0
        assert max(abs(a - sign * b) for a, b in zip(s.q_ned_frd, ref, strict=True)) < 1e-12
        assert s.pos_ned_m == enu_to_ned(tuple(v.x[0:3]))
        assert s.vel_ned_m_s == enu_to_ned(tuple(v.x[3:6]))
        assert s.omega_frd_rad_s == flu_to_frd(tuple(v.x[10:13]))


def test_direct_setpoint_takes_effect_within_the_step_at_its_arrival():
    """apply_within_last_step: a motors/thrust_torque setpoint arriving e seconds into
    the step just integrated replaces it by the old command over [0, e) and the new
    one over [e, dt); a loop-level setpoint, or one outside OFFBOARD, waits."""
    v = _offboard_vehicle()
    hover_u = (v.onboard.hover_thrust_norm**0.5,) * 4  # roughly hover (thrust ~ w^2)
    _run(v, sp.MotorsSetpoint(hover_u), 0.05)
    x0, w_old = list(v.x), v.w_cmd
    v.step()
    end_old = list(v.x)
    up = sp.MotorsSetpoint((0.9, 0.9, 0.9, 0.9))
    v.submit_setpoint(up)
    e1 = 0.3 * v.dt
    assert v.apply_within_last_step(up, e1)
    w_up = v.onboard.direct_rotor_speeds(up)
    xa, _ = v.ground.step(x0, w_old, e1, v.dist)
    want, _ = v.ground.step(xa, w_up, v.dt - e1, v.dist)
    assert v.x == want and v.w_cmd == w_up
    assert v.x[13] > end_old[13]  # the rotors spin up before the step's end
    # a second arrival in the same step splits it again, keeping the first
    down = sp.ThrustTorqueSetpoint((0.0, 0.0, 0.0), 0.2)
    e2 = 0.7 * v.dt
    assert v.apply_within_last_step(down, e2)
    w_down = v.onboard.direct_rotor_speeds(down)
    xb, _ = v.ground.step(xa, w_up, e2 - e1, v.dist)
    want, _ = v.ground.step(xb, w_down, v.dt - e2, v.dist)
    assert v.x == want
    # the next regular step commands what update() computes for the same setpoint
    v.submit_setpoint(down)
    v.step()
    assert v.w_cmd == w_down
    # loop levels, arrivals outside the step, and other modes: not applied here
    before = list(v.x)
    rates = sp.RatesSetpoint((0.0, 0.0, 0.0), 0.5)
    assert not v.apply_within_last_step(rates, 0.5 * v.dt)
    assert not v.apply_within_last_step(up, 0.0) and not v.apply_within_last_step(up, v.dt)
    v.commander.set_mode(v.t_s, Mode.HOLD, v.state_ned().pos_ned_m, 0.0)
    assert not v.apply_within_last_step(up, 0.5 * v.dt)
    assert v.x == before
