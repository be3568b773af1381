"""Setpoint scales on both ends of the wire, each against its documented definition.

The contract (docs/offboard.md "Output levels", docs/sim_bridge.md "Setpoints"):

- SET_ACTUATOR_CONTROL_TARGET: controls[0..2] = FRD torques / (TQ_RP, TQ_RP, TQ_Y)
  with TQ_RP = b l_a w_max^2 and TQ_Y = 2 d w_max^2; controls[3] = U1 / thrust_max,
  thrust_max = 4 b w_max^2;
- HIL_ACTUATOR_CONTROLS: u = (w - w_min) / (w_max - w_min), linear in speed;
- SET_ATTITUDE_TARGET thrust: U1 = thrust * thrust_max on the vehicle, which
  advertises MPC_THR_HOVER = m g / thrust_max; offboard sends U1 / (m g) *
  MPC_THR_HOVER, falling back to the nominal m g / thrust_max without it.

Both ends use one definition (quadcore/wire/scales.py), so a misunderstanding of a
scale would still let them fly each other (the round trip would be exact); each end
is therefore checked alone: offboard's numbers against the definitions computed here
from the vehicle parameters, and the vehicle's through its physics (the accelerations
the rotor commands produce in the plant, converted back to force and moments with m
and I).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from offboard.link.setpoints import thrust_torque_norm
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from quadcore.wire.scales import WireScales, collective_thrust_norm, motor_u_from_speed
from sim_bridge.config import SimBridgeConfig
from sim_bridge.fc import setpoints as sp
from sim_bridge.fc.modes import Mode
from sim_bridge.link.params import ParamTable
from sim_bridge.vehicle import Vehicle

CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)
SCENARIO = load_scenario("configs/scenario/hover.yaml")
QUAD_X = load_config("configs/vehicle/px4_quad_x.yaml", VehicleParams)
PLUS = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
# a non-zero minimum rotor speed, so that a scale which forgets w_min shows
IDLE_100 = dataclasses.replace(QUAD_X, rotor_speed_min_rad_s=100.0)
VEHICLES = [QUAD_X, PLUS, IDLE_100]
IDS = ["quad_x", "plus", "quad_x_w_min_100"]


def definitions(v: VehicleParams) -> tuple[float, float, float]:
    """(TQ_RP, TQ_Y, thrust_max) as documented."""
    w2 = v.rotor_speed_max_rad_s**2
    return (
        v.thrust_coeff_N_s2 * v.arm_length_m * w2,
        2.0 * v.drag_coeff_N_m_s2 * w2,
        (4.0 * v.thrust_coeff_N_s2 * w2),
    )


def offboard_vehicle(v: VehicleParams) -> Vehicle:
    """The vehicle core, airborne and armed in OFFBOARD, level."""
    veh = Vehicle(v, SCENARIO, CFG.fc, "hover")
    veh.submit_setpoint(sp.RatesSetpoint((0.0, 0.0, 0.0), veh.onboard.hover_thrust_norm))
    assert veh.commander.set_mode(0.0, Mode.OFFBOARD, veh.state_ned().pos_ned_m, 0.0).accepted
    return veh


def applied_wrench(veh: Vehicle, w) -> tuple[float, np.ndarray]:
    """(U1 [N], moments [N m] FLU) that rotor speeds w give, measured as the plant's
    accelerations at the current (level, resting) state times m and I."""
    v = veh.params
    x = [*veh.x[:13], *w]
    dx = veh.plant.derivative(x, w)
    U1 = v.mass_kg * (dx[5] + v.gravity_m_s2)  # level: the thrust is vertical
    I = np.array([v.inertia_kg_m2.x, v.inertia_kg_m2.y, v.inertia_kg_m2.z])
    return U1, I * np.array(dx[10:13])


@pytest.mark.parametrize("v", VEHICLES, ids=IDS)
def test_offboard_thrust_torque_controls_are_the_documented_ratios(v):
    tq_rp, tq_y, t_max = definitions(v)
    n = WireScales.from_vehicle(v)
    U = (0.4 * t_max, 0.3 * tq_rp, -0.2 * tq_rp, 0.1 * tq_y)  # FLU
    c = thrust_torque_norm(U, n)
    # FRD: roll as is, pitch and yaw change sign
    assert c == pytest.approx((0.3, 0.2, -0.1, 0.4), rel=1e-12)


@pytest.mark.parametrize("v", VEHICLES, ids=IDS)
def test_vehicle_applies_thrust_torque_controls_at_the_documented_scales(v):
    tq_rp, tq_y, t_max = definitions(v)
    veh = offboard_vehicle(v)
    setpoint = sp.ThrustTorqueSetpoint((0.05, -0.04, 0.03), 0.37)
    want_U1 = 0.37 * t_max
    want_flu = np.array([0.05 * tq_rp, 0.04 * tq_rp, -0.03 * tq_y])  # FRD -> FLU
    # as applied on arrival (direct_rotor_speeds) and by the onboard loop of a step
    direct = veh.onboard.direct_rotor_speeds(setpoint)
    stepped = offboard_vehicle(v)
    stepped.submit_setpoint(setpoint)
    stepped.step()
    for w in (direct, stepped.w_cmd):
        U1, moments = applied_wrench(veh, w)  # at the level resting state
        assert U1 == pytest.approx(want_U1, rel=1e-9)
        assert moments == pytest.approx(want_flu, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("v", VEHICLES, ids=IDS)
def test_motor_commands_are_linear_in_speed_between_w_min_and_w_max(v):
    lo, hi = v.rotor_speed_min_rad_s, v.rotor_speed_max_rad_s
    w = (lo + 0.1 * (hi - lo), lo + 0.5 * (hi - lo), 0.75 * hi + 0.25 * lo, hi)
    u = motor_u_from_speed(w, WireScales.from_vehicle(v))
    assert u == pytest.approx((0.1, 0.5, 0.75, 1.0), rel=1e-12)
    veh = offboard_vehicle(v)
    setpoint = sp.MotorsSetpoint((0.1, 0.5, 0.75, 1.0))
    assert veh.onboard.direct_rotor_speeds(setpoint) == pytest.approx(w, rel=1e-12)
    veh.submit_setpoint(setpoint)
    veh.step()
    assert veh.w_cmd == pytest.approx(w, rel=1e-12)


@pytest.mark.parametrize("v", [QUAD_X, PLUS], ids=IDS[:2])
def test_vehicle_hovers_at_its_advertised_mpc_thr_hover(v):
    """A level SET_ATTITUDE_TARGET at thrust = the MPC_THR_HOVER the vehicle
    reports holds altitude: a relative thrust error k shows as a vertical speed
    k g t after t seconds; the bound is that of k = 0.1 % (float32 on the wire
    alone gives k ~ 1e-7)."""
    veh = offboard_vehicle(v)
    params = ParamTable(veh.fc_params, veh.onboard.hover_thrust_norm)
    hover = params.wire_value(params.by_name["MPC_THR_HOVER"])
    assert 0.0 < hover < 1.0
    q_level = veh.state_ned().q_ned_frd
    for _ in range(round(0.5 / veh.dt)):
        veh.submit_setpoint(sp.AttitudeSetpoint(q_level, hover, 0.0))
        veh.step()
    assert abs(veh.x[5]) < 1e-3 * v.gravity_m_s2 * 0.5


@pytest.mark.parametrize("v", [QUAD_X, PLUS], ids=IDS[:2])
def test_offboard_collective_thrust_uses_mpc_thr_hover_or_the_nominal_fallback(v):
    _tq_rp, _tq_y, t_max = definitions(v)
    weight = v.mass_kg * v.gravity_m_s2
    with_param = WireScales.from_vehicle(v, hover_thrust_norm=0.42)
    assert collective_thrust_norm(weight, with_param) == pytest.approx(0.42, rel=1e-12)
    assert collective_thrust_norm(0.5 * weight, with_param) == pytest.approx(0.21, rel=1e-12)
    # no MPC_THR_HOVER from the vehicle: the nominal vehicle's m g / thrust_max
    fallback = WireScales.from_vehicle(v)
    assert collective_thrust_norm(weight, fallback) == pytest.approx(weight / t_max, rel=1e-12)
    assert math.isclose(fallback.hover_thrust_norm, weight / t_max, rel_tol=1e-12)
