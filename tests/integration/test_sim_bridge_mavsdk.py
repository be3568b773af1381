"""MAVSDK (PyPI mavsdk 4.x, the ctypes binding of libmavsdk) flies the vehicle:
connect, health ok, arm, offboard attitude climb >= 0.5 m, stop offboard, land, disarm.

Real time on a shared machine: waits are generous upper bounds (the vehicle
climbs at ~1 m/s with the thrust used, lands at 0.7 m/s, disarms 2 s after
touchdown), the asserted quantities are vehicle states, not durations.
"""

from __future__ import annotations

import time

import pytest

from tests.helpers import SimBridge

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Attitude, Offboard  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

HOVER_THRUST = 2.25 * 9.81 / 64.8  # MPC_THR_HOVER of px4_quad_x.yaml


def _wait(pred, timeout: float, period: float = 0.1) -> bool:  # noqa: ANN001
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(period)
    return False


def test_mavsdk_arm_offboard_attitude_climb_land_disarm():
    sim = SimBridge()
    drone = None
    try:
        cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        drone = mavsdk.Mavsdk(cfg)
        assert drone.add_any_connection(f"udpin://127.0.0.1:{sim.api_port}") == (
            mavsdk.ConnectionResult.SUCCESS
        )
        system = drone.first_autopilot(10.0)
        assert system is not None and system.is_connected()
        tel, action, offboard = Telemetry(system), Action(system), Offboard(system)

        def healthy() -> bool:
            h = tel.health()
            return all(
                (h.is_gyrometer_calibration_ok, h.is_accelerometer_calibration_ok,
                 h.is_magnetometer_calibration_ok, h.is_local_position_ok,
                 h.is_global_position_ok, h.is_home_position_ok, h.is_armable)
            )  # fmt: skip

        assert _wait(healthy, 10.0)
        assert tel.landed_state() == LandedState.ON_GROUND
        action.arm()
        assert _wait(tel.armed, 3.0)
        z0 = tel.position_velocity_ned().position.down_m
        climb = Attitude(0.0, 0.0, 0.0, HOVER_THRUST + 0.06)
        offboard.set_attitude(climb)
        offboard.start()  # MAVSDK streams ~0.5 s, then DO_SET_MODE OFFBOARD
        assert _wait(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 2.0)

        def climbed() -> bool:
            offboard.set_attitude(climb)
            return tel.position_velocity_ned().position.down_m < z0 - 0.5

        assert _wait(climbed, 8.0, 0.05)
        assert _wait(tel.in_air, 2.5)  # EXTENDED_SYS_STATE: MAVSDK asks for 1 Hz
        offboard.stop()  # MAVSDK switches to Hold
        assert _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 3.0)
        action.land()
        assert _wait(lambda: tel.landed_state() == LandedState.ON_GROUND, 15.0)
        assert _wait(lambda: not tel.armed(), 6.0)  # COM_DISARM_LAND = 2 s
        assert abs(tel.position_velocity_ned().position.down_m) < 0.05
    finally:
        if drone is not None:
            drone.destroy()
        assert sim.stop() == 0
