"""The in-process closed loop seen through MAVLink's float32 fields.

The lockstep MAVLink loop (offboard <-> sim_bridge) carries the state as
ODOMETRY (float32 NED position, FRD-body velocity, q_ned_frd, FRD rates),
the rotor speeds as ACTUATOR_OUTPUT_STATUS (float32 rpm), and the motors
setpoint as HIL_ACTUATOR_CONTROLS (float32 u in [0, 1]). Comparing it with
the float64 in-process loop of tools/closed_loop.py would mostly measure
float32 rounding, so this module runs the *same* in-process loop with the
same quantisation on both edges: the plant state is encoded exactly as
sim_bridge encodes it, packed and parsed by pymavlink, decoded by offboard's
telemetry decoder; the controller output is encoded by offboard's setpoint
encoder, packed, parsed and validated by sim_bridge's setpoint decoder, and
mapped to rotor speeds as sim_bridge's onboard code does.

:func:`run_closed_loop_mavlink` is tools/closed_loop.py's ``run_closed_loop``
with its ``observe_fn``/``actuate_fn`` hooks set to :class:`MavlinkEdges`, so
the only difference from the plain in-process loop is the quantisation.
Only the ``motors`` level has an in-process counterpart (the other levels run
sim_bridge's onboard loops, which the in-process loop does not have).
"""

from __future__ import annotations

import math

from offboard.controllers import ControlOutput, VehicleState
from offboard.controllers.common import ControllerParams
from offboard.link.codec import MavCodec
from offboard.link.setpoints import SetpointEncoder
from offboard.link.telemetry import decode_odometry, decode_rotor_speeds
from quadcore.airframe import VehicleParams
from quadcore.rotations import enu_to_ned, flu_to_frd, q_enu_flu_to_ned_frd, quat_conj, quat_rotate
from quadcore.scenario import ScenarioSpec
from quadcore.wire.scales import WireScales, motor_speed_from_u
from sim_bridge.dynamics.plant import OMEGA, POS, QUAT, ROTORS, VEL, QuadrotorPlant
from sim_bridge.fc.setpoints import SetpointStats, motors_from_hil_actuator_controls
from sim_bridge.link.codec import Codec as VehicleCodec
from tools.closed_loop import RunLog, run_closed_loop


class MavlinkEdges:
    """The observe/actuate hooks that push values through the real encoders."""

    def __init__(self, vehicle: VehicleParams) -> None:
        self.vehicle_codec = VehicleCodec()  # sysid 1 / compid 1, as sim_bridge
        self.client_codec = MavCodec(245, 191)
        self.scales = WireScales.from_vehicle(vehicle)
        self.encoder = SetpointEncoder(self.client_codec.mav, "motors", self.scales, (1, 1))
        self.encoder.lockstep = True
        self.stats = SetpointStats()

    def _roundtrip_to_client(self, msg):
        (decoded,) = self.client_codec.decode(self.vehicle_codec.encode(msg))
        return decoded

    def observe(self, x: list[float], plant: QuadrotorPlant, time_usec: int) -> VehicleState:
        M = self.vehicle_codec.mav
        # as sim_bridge/vehicle.py state_ned() and link/telemetry.py (ODOMETRY)
        pos_ned = enu_to_ned(tuple(x[POS]))
        vel_ned = enu_to_ned(tuple(x[VEL]))
        q_ned_frd = q_enu_flu_to_ned_frd(tuple(x[QUAT]))
        omega_frd = flu_to_frd(tuple(x[OMEGA]))
        v_frd = quat_rotate(quat_conj(q_ned_frd), vel_ned)
        nan21 = [math.nan] * 21
        odo = M.odometry_encode(
            time_usec, 1, 12, *pos_ned, list(q_ned_frd), *v_frd, *omega_frd, nan21, nan21, 0, 1, 100
        )
        rpm = [w * 60.0 / (2.0 * math.pi) for w in x[ROTORS]]
        aos = M.actuator_output_status_encode(time_usec, 15, rpm + [0.0] * 28)
        _t, w = decode_rotor_speeds(self._roundtrip_to_client(aos))
        sample = decode_odometry(self._roundtrip_to_client(odo), plant.mixer.signed_speed_sum(w))
        return sample.state

    def actuate(self, out: ControlOutput, _plant: QuadrotorPlant, time_usec: int):
        msg = self.encoder.encode(out, time_usec)
        (decoded,) = self.vehicle_codec.decode(self.client_codec.encode(msg))
        sp = motors_from_hil_actuator_controls(list(decoded.controls), self.stats)
        return motor_speed_from_u(sp.u_norm, self.scales)  # as sim_bridge/fc/onboard.py


def run_closed_loop_mavlink(
    vehicle: VehicleParams,
    controller_params: ControllerParams,
    scenario: ScenarioSpec,
    *,
    control_rate_hz: float | None = None,
) -> RunLog:
    """The in-process loop with the MAVLink quantisation of the motors level."""
    edges = MavlinkEdges(vehicle)
    return run_closed_loop(
        vehicle,
        controller_params,
        scenario,
        control_rate_hz=control_rate_hz,
        observe_fn=edges.observe,
        actuate_fn=edges.actuate,
    )
