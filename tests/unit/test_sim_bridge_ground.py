"""Ground contact: starts landed, cannot sink, stays level on the ground, lifts off."""

from __future__ import annotations

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from sim_bridge.dynamics.ground import GroundedPlant
from sim_bridge.dynamics.plant import QuadrotorPlant

PARAMS = load_config("configs/vehicle/px4_quad_x.yaml", VehicleParams)


def test_rests_on_ground_without_thrust_and_cannot_sink():
    g = GroundedPlant(QuadrotorPlant(PARAMS))
    x = g.landed_state([3.0, 4.0, 9.0], yaw_rad=0.5)
    assert x[:3] == [3.0, 4.0, 0.0]
    x[5] = -5.0  # falling fast
    for _ in range(1000):
        x, on_ground = g.step(x, [0.0] * 4, 0.001, (0.3, 0.0, -2.0, 0.1, 0.1, 0.0))
        assert x[2] == 0.0 and on_ground
    assert x[3:6] == [0.0, 0.0, 0.0] and x[10:13] == [0.0, 0.0, 0.0]
    assert abs(x[7]) < 1e-12 and abs(x[8]) < 1e-12  # level (roll/pitch torque absorbed)


def test_lifts_off_when_thrust_exceeds_weight():
    g = GroundedPlant(QuadrotorPlant(PARAMS))
    x = g.landed_state([0.0, 0.0, 0.0])
    w = [1.1 * PARAMS.hover_rotor_speed_rad_s] * 4
    for _ in range(500):
        x, on_ground = g.step(x, w, 0.001)
    assert not on_ground and x[2] > 0.01 and x[5] > 0.0
