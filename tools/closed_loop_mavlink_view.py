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

:func:`run_closed_loop_view` is tools/closed_loop.py's ``run_closed_loop``
with two hooks (``observe`` and ``actuate``); with the default hooks it is
bit-identical to it (tests/unit/test_offboard_view.py checks this), so the
only difference of :func:`run_closed_loop_mavlink` is the quantisation.
Only the ``motors`` level has an in-process counterpart (the other levels run
sim_bridge's onboard loops, which the in-process loop does not have).
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable

import numpy as np

from offboard.controllers import ControlOutput, VehicleState, make_controller
from offboard.controllers.common import ControllerParams
from offboard.link.codec import MavCodec
from offboard.link.setpoints import Normalisation, SetpointEncoder
from offboard.link.telemetry import decode_odometry, decode_rotor_speeds
from offboard.reference import make_trajectory
from quadcore.airframe import VehicleParams
from quadcore.rotations import enu_to_ned, flu_to_frd, q_enu_flu_to_ned_frd, quat_conj, quat_rotate
from quadcore.scenario import ScenarioSpec
from sim_bridge.disturbances import Disturbances
from sim_bridge.dynamics.plant import QuadrotorPlant
from sim_bridge.fc.setpoints import SetpointStats, motors_from_hil_actuator_controls
from sim_bridge.link.codec import Codec as VehicleCodec
from tools.closed_loop import DIVERGED_ERROR_M, RunLog, initial_state, observe

Observe = Callable[[list[float], QuadrotorPlant, int], VehicleState]
Actuate = Callable[[ControlOutput, QuadrotorPlant, int], tuple[float, ...]]


def _observe_exact(x: list[float], plant: QuadrotorPlant, _time_usec: int) -> VehicleState:
    return observe(x, plant)


def _actuate_exact(out: ControlOutput, _plant: QuadrotorPlant, _time_usec: int):
    return out.rotor_speeds_rad_s


def run_closed_loop_view(
    vehicle: VehicleParams,
    controller_params: ControllerParams,
    scenario: ScenarioSpec,
    *,
    nominal_vehicle: VehicleParams | None = None,
    control_rate_hz: float | None = None,
    observe_fn: Observe = _observe_exact,
    actuate_fn: Actuate = _actuate_exact,
) -> RunLog:
    """tools/closed_loop.run_closed_loop with observe/actuate hooks (same loop)."""
    plant = QuadrotorPlant(vehicle)
    ctrl = make_controller(nominal_vehicle or vehicle, controller_params)
    traj = make_trajectory(scenario.reference)
    dist = Disturbances(scenario.disturbances, random.Random(scenario.seed))
    rate = control_rate_hz or scenario.control_rate_hz
    ratio = scenario.physics_rate_hz / rate
    n_sub = round(ratio)
    if abs(ratio - n_sub) > 1e-9 or n_sub < 1:
        raise ValueError("physics rate is not an integer multiple of the control rate")
    dt_phys = 1.0 / scenario.physics_rate_hz
    dt_ctrl = n_sub * dt_phys
    n_ticks = int(round(scenario.duration_s / dt_ctrl))
    x = initial_state(plant, scenario)
    rows: dict[str, list] = {
        k: [] for k in ("t", "pos", "vel", "eul", "om", "rp", "rv", "Uc", "Ua", "x1d", "w", "sat")
    }
    diverged_at = None
    step = plant.step
    k_phys = 0
    for k in range(n_ticks):
        t = k * dt_ctrl
        time_usec = round(k_phys * dt_phys * 1e6)
        s = observe_fn(x, plant, time_usec)
        ref = traj.sample(t)
        out = ctrl.step(s, ref, dt_ctrl)
        rows["t"].append(t)
        rows["pos"].append(s.pos_enu)
        rows["vel"].append(s.vel_enu)
        rows["eul"].append(s.euler_rad)
        rows["om"].append(s.omega_flu)
        rows["rp"].append(ref.pos_enu)
        rows["rv"].append(ref.vel_enu)
        rows["Uc"].append(out.U)
        rows["Ua"].append(plant.mixer.forward(x[13:17]))
        rows["x1d"].append(out.x1d_rad)
        rows["w"].append(out.rotor_speeds_rad_s)
        rows["sat"].append(out.rotor_saturated)
        err = math.dist(s.pos_enu, ref.pos_enu)
        if not math.isfinite(err) or err > DIVERGED_ERROR_M or abs(s.euler_rad[0]) > 1.5:
            diverged_at = t
            break
        w_cmd = actuate_fn(out, plant, time_usec)
        for j in range(n_sub):
            x = step(x, w_cmd, dt_phys, dist.sample(t + j * dt_phys))
        k_phys += n_sub

    def arr(key: str) -> np.ndarray:
        return np.asarray(rows[key], dtype=float)

    return RunLog(
        t=arr("t"),
        pos_enu=arr("pos"),
        vel_enu=arr("vel"),
        euler_rad=arr("eul"),
        omega_flu=arr("om"),
        ref_pos_enu=arr("rp"),
        ref_vel_enu=arr("rv"),
        U_cmd=arr("Uc"),
        U_applied=arr("Ua"),
        x1d_rad=arr("x1d"),
        rotor_cmd_rad_s=arr("w"),
        rotor_saturated=np.asarray(rows["sat"], dtype=bool),
        diverged=diverged_at is not None,
        diverged_at_s=diverged_at,
    )


class MavlinkEdges:
    """The observe/actuate hooks that push values through the real encoders."""

    def __init__(self, vehicle: VehicleParams) -> None:
        self.vehicle_codec = VehicleCodec()  # sysid 1 / compid 1, as sim_bridge
        self.client_codec = MavCodec(245, 191)
        self.encoder = SetpointEncoder(
            self.client_codec.mav, "motors", Normalisation.from_vehicle(vehicle), (1, 1)
        )
        self.encoder.lockstep = True
        self.stats = SetpointStats()
        self.w_min = vehicle.rotor_speed_min_rad_s
        self.w_max = vehicle.rotor_speed_max_rad_s

    def _roundtrip_to_client(self, msg):
        (decoded,) = self.client_codec.decode(self.vehicle_codec.encode(msg))
        return decoded

    def observe(self, x: list[float], plant: QuadrotorPlant, time_usec: int) -> VehicleState:
        M = self.vehicle_codec.mav
        # as sim_bridge/vehicle.py state_ned() and link/telemetry.py (ODOMETRY)
        pos_ned = enu_to_ned((x[0], x[1], x[2]))
        vel_ned = enu_to_ned((x[3], x[4], x[5]))
        q_ned_frd = q_enu_flu_to_ned_frd((x[6], x[7], x[8], x[9]))
        omega_frd = flu_to_frd((x[10], x[11], x[12]))
        v_frd = quat_rotate(quat_conj(q_ned_frd), vel_ned)
        nan21 = [math.nan] * 21
        odo = M.odometry_encode(
            time_usec, 1, 12, *pos_ned, list(q_ned_frd), *v_frd, *omega_frd, nan21, nan21, 0, 1, 100
        )
        rpm = [w * 60.0 / (2.0 * math.pi) for w in x[13:17]]
        aos = M.actuator_output_status_encode(time_usec, 15, rpm + [0.0] * 28)
        _t, w = decode_rotor_speeds(self._roundtrip_to_client(aos))
        sample = decode_odometry(self._roundtrip_to_client(odo), plant.mixer.signed_speed_sum(w))
        return sample.state

    def actuate(self, out: ControlOutput, _plant: QuadrotorPlant, time_usec: int):
        msg = self.encoder.encode(out, time_usec)
        (decoded,) = self.vehicle_codec.decode(self.client_codec.encode(msg))
        sp = motors_from_hil_actuator_controls(list(decoded.controls), self.stats)
        lo, hi = self.w_min, self.w_max
        return tuple(lo + u * (hi - lo) for u in sp.u_norm)  # as sim_bridge/fc/onboard.py


def run_closed_loop_mavlink(
    vehicle: VehicleParams,
    controller_params: ControllerParams,
    scenario: ScenarioSpec,
    *,
    control_rate_hz: float | None = None,
) -> RunLog:
    """The in-process loop with the MAVLink quantisation of the motors level."""
    edges = MavlinkEdges(vehicle)
    return run_closed_loop_view(
        vehicle,
        controller_params,
        scenario,
        control_rate_hz=control_rate_hz,
        observe_fn=edges.observe,
        actuate_fn=edges.actuate,
    )
