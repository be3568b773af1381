"""The in-process closed loop: controller at a fixed rate with zero-order
hold, plant at the physics rate, no MAVLink.

It composes ``offboard`` (controller, reference) and ``sim_bridge`` (plant,
disturbances), which never import each other; it is the reference that the
MAVLink loop is compared against, and the engine of tools/paper_study.py.

Timing: at each control instant t_k = k / control_rate the controller reads
the plant state x(t_k) and the reference at t_k; its rotor speed command is
held over [t_k, t_k+1), integrated in physics_rate / control_rate RK4 steps
(a whole number: :func:`quadcore.scenario.control_period`). Disturbances are
sampled at each physics step start.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from offboard.controllers import ControlOutput, VehicleState, make_controller
from offboard.controllers.common import ControllerParams
from offboard.reference import make_trajectory
from quadcore.airframe import VehicleParams
from quadcore.rotations import euler_from_quat
from quadcore.scenario import ScenarioSpec, control_period
from sim_bridge.disturbances import Disturbances
from sim_bridge.dynamics.plant import QuadrotorPlant

DIVERGED_ERROR_M = 20.0  # a run whose position error exceeds this is unstable


@dataclass
class RunLog:
    """Per control tick arrays (row k is t_k). Columns as named."""

    t: np.ndarray
    pos_enu: np.ndarray  # (N, 3) plant position
    vel_enu: np.ndarray
    euler_rad: np.ndarray  # (N, 3) phi, theta, psi
    omega_flu: np.ndarray
    ref_pos_enu: np.ndarray
    ref_vel_enu: np.ndarray
    U_cmd: np.ndarray  # (N, 4) commanded U1..U4 (controller output)
    U_applied: np.ndarray  # (N, 4) U produced by the actual rotor speeds at t_k
    x1d_rad: np.ndarray  # (N, 3) desired attitude
    rotor_cmd_rad_s: np.ndarray  # (N, 4)
    rotor_saturated: np.ndarray  # (N,) bool
    diverged: bool
    diverged_at_s: float | None
    extras: dict = field(default_factory=dict)


def observe(x: list[float], plant: QuadrotorPlant) -> VehicleState:
    """Plant state -> the controller's view (perfect sensing)."""
    return VehicleState(
        (x[0], x[1], x[2]),
        (x[3], x[4], x[5]),
        euler_from_quat((x[6], x[7], x[8], x[9])),
        (x[10], x[11], x[12]),
        plant.mixer.signed_speed_sum(x[13:17]),
    )


def initial_state(plant: QuadrotorPlant, scenario: ScenarioSpec) -> list[float]:
    ref0 = make_trajectory(scenario.reference).sample(0.0)
    x = plant.hover_state(ref0.pos_enu, ref0.yaw_rad)
    if scenario.start.condition == "landed":
        x[2] = 0.0
        x[13:17] = [0.0] * 4
    return x


def run_closed_loop(
    vehicle: VehicleParams,
    controller_params: ControllerParams,
    scenario: ScenarioSpec,
    *,
    nominal_vehicle: VehicleParams | None = None,
    control_rate_hz: float | None = None,
    x0: list[float] | None = None,
    observe_fn: Callable[[list[float], QuadrotorPlant, int], VehicleState] | None = None,
    actuate_fn: Callable[[ControlOutput, QuadrotorPlant, int], Sequence[float]] | None = None,
) -> RunLog:
    """Fly ``scenario`` with the true ``vehicle``; the controller is built on
    ``nominal_vehicle`` (default: the true one, as in the paper). ``x0``
    overrides the scenario's start state (plant state layout).

    ``observe_fn(x, plant, time_usec)`` and ``actuate_fn(out, plant, time_usec)``
    replace the perfect-sensing view and the rotor speed command (default:
    :func:`observe` and ``out.rotor_speeds_rad_s``); time_usec is the physics
    time of the sample. tools/closed_loop_mavlink_view.py uses them to pass both
    edges through MAVLink's float32 encoding."""
    plant = QuadrotorPlant(vehicle)
    ctrl = make_controller(nominal_vehicle or vehicle, controller_params)
    traj = make_trajectory(scenario.reference)
    dist = Disturbances(scenario.disturbances, random.Random(scenario.seed))
    rate = control_rate_hz or scenario.control_rate_hz
    period = control_period(scenario.physics_rate_hz, rate)  # ConfigError if not whole steps
    n_sub = period.physics_steps
    dt_phys = 1.0 / scenario.physics_rate_hz
    dt_ctrl = period.period_s
    n_ticks = int(round(scenario.duration_s / dt_ctrl))
    x = list(x0) if x0 is not None else initial_state(plant, scenario)

    rows: dict[str, list] = {
        k: [] for k in ("t", "pos", "vel", "eul", "om", "rp", "rv", "Uc", "Ua", "x1d", "w", "sat")
    }
    diverged_at = None
    step = plant.step
    for k in range(n_ticks):
        t = k * dt_ctrl
        time_usec = round(k * n_sub * dt_phys * 1e6)
        s = observe(x, plant) if observe_fn is None else observe_fn(x, plant, time_usec)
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
        w_cmd = out.rotor_speeds_rad_s if actuate_fn is None else actuate_fn(out, plant, time_usec)
        for j in range(n_sub):
            x = step(x, w_cmd, dt_phys, dist.sample(t + j * dt_phys))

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
