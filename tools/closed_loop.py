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

Impairments (:class:`LoopImpairments`, all off by default; off, the loop is
the plain one above, float for float):

- latency d [physics steps]: the command computed from the state sampled at
  physics step i = k n_sub acts from step i + d on; until the first command
  acts, the rotor speeds of the start state are commanded (the ESC holds them);
- jitter J [physics steps]: command k gets an extra delay j_k, uniform on the
  integers 0..J; a command that arrives after a newer one is dropped, so the
  command acting at step i is the newest one arrived by then
  (:func:`command_schedule`);
- sensor noise: the controller reads the state plus Gaussian noise, per tick
  and channel (position, velocity, Euler angles, body rates, 3 each), std per
  group; the log, the divergence test and the metrics use the true state.

The draws come from numpy generators seeded from ``LoopImpairments.seed``
only (:func:`impairment_draws`: noise from SeedSequence(seed, spawn_key=(0,)),
jitter from spawn_key=(1,)), so a run is reproducible from its seed.

Latency compensation (``latency_compensation=True``; off by default): as the
offboard process does (offboard/app.py, the same
:class:`~offboard.timing.latency.LatencyCompensator` on the nominal vehicle),
the state read at t_k is predicted to t_k + d dt_phys, when this tick's command
will act, replaying the commands still in flight; the controller steps on the
prediction.

Divergence: a run stops (``diverged``) when its position error exceeds
:data:`DIVERGED_ERROR_M`, its state is not finite, or its tilt (the angle of
body z from world z, arccos(cos phi cos theta): roll and pitch) exceeds
:data:`DIVERGED_TILT_RAD`.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from offboard.controllers import ControlOutput, VehicleState, controller_class_for
from offboard.reference import make_trajectory
from offboard.timing.latency import LatencyCompensator
from quadcore.airframe import VehicleParams
from quadcore.rotations import euler_from_quat
from quadcore.scenario import ScenarioSpec, control_period
from sim_bridge.disturbances import Disturbances
from sim_bridge.dynamics.plant import OMEGA, POS, QUAT, ROTORS, VEL, QuadrotorPlant, Z

DIVERGED_ERROR_M = 20.0  # a run whose position error exceeds this is unstable
DIVERGED_TILT_RAD = math.radians(80.0)  # ... or whose tilt (roll and pitch) exceeds this
COS_DIVERGED_TILT = math.cos(DIVERGED_TILT_RAD)  # tilt > limit <=> cos phi cos theta < this
N_NOISE = 12  # noise channels per tick: position, velocity, Euler angles, body rates


@dataclass(frozen=True)
class LoopImpairments:
    """Latency, jitter and sensor noise of the in-process loop (module docstring)."""

    latency_steps: int = 0  # d: physics steps from the state sample to the command acting
    jitter_steps: int = 0  # J: extra delay uniform on 0..J physics steps, per command
    noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # pos m, vel m/s,
    # Euler rad, rates rad/s
    seed: int = 0  # the noise and jitter generators derive from it

    @property
    def active(self) -> bool:
        return bool(self.latency_steps or self.jitter_steps or any(self.noise_std))

    def __post_init__(self) -> None:
        if self.latency_steps < 0 or self.jitter_steps < 0:
            raise ValueError("latency_steps and jitter_steps must be >= 0")
        if len(self.noise_std) != 4 or min(self.noise_std) < 0.0:
            raise ValueError("noise_std is 4 standard deviations >= 0")


NO_IMPAIRMENTS = LoopImpairments()


def impairment_rng(seed: int, stream: int) -> np.random.Generator:
    """The generator of one impairment stream (0: noise, 1: jitter) of a run."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream,)))


def noise_draws(imp: LoopImpairments, n_ticks: int) -> np.ndarray:
    """(n_ticks, 12) sensor noise, std applied, in the order of :data:`N_NOISE`'s
    channels (the same numbers whether drawn at once or tick by tick)."""
    std = np.repeat(np.asarray(imp.noise_std, dtype=float), 3)
    return impairment_rng(imp.seed, 0).standard_normal((n_ticks, N_NOISE)) * std


def command_schedule(imp: LoopImpairments, n_ticks: int, n_sub: int) -> np.ndarray:
    """The tick whose command acts at each physics step (-1: the start state's rotor
    speeds): command k arrives at step k n_sub + d + j_k (j_k uniform on 0..J), and
    the newest command arrived by step i acts at i."""
    n_steps = n_ticks * n_sub
    jitter = (
        impairment_rng(imp.seed, 1).integers(0, imp.jitter_steps + 1, size=n_ticks)
        if imp.jitter_steps
        else np.zeros(n_ticks, dtype=np.int64)
    )
    arrival = np.arange(n_ticks) * n_sub + imp.latency_steps + jitter
    newest = np.full(n_steps, -1, dtype=np.int64)
    ok = arrival < n_steps
    np.maximum.at(newest, arrival[ok], np.arange(n_ticks)[ok])
    return np.maximum.accumulate(newest)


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


@dataclass(frozen=True)
class RunSetup:
    """Everything one in-process run takes (the arguments of :func:`run_closed_loop`);
    tools/batched_loop.py reads the same objects, so both paths fly the same run."""

    vehicle: VehicleParams  # the true vehicle (the plant)
    controller_params: object  # a controller's Params (its class: controller_class_for)
    scenario: ScenarioSpec
    nominal_vehicle: VehicleParams | None = None  # the controller's model (default: true)
    control_rate_hz: float | None = None  # default: the scenario's
    x0: tuple[float, ...] | None = None  # plant state at t = 0 (default: the scenario's start)
    impairments: LoopImpairments = NO_IMPAIRMENTS
    latency_compensation: bool = False  # predict the state over the latency (module docstring)

    def run(self) -> RunLog:
        """This run on the scalar path."""
        return run_closed_loop(
            self.vehicle,
            self.controller_params,
            self.scenario,
            nominal_vehicle=self.nominal_vehicle,
            control_rate_hz=self.control_rate_hz,
            x0=None if self.x0 is None else list(self.x0),
            impairments=self.impairments,
            latency_compensation=self.latency_compensation,
        )


def observe(x: list[float], plant: QuadrotorPlant) -> VehicleState:
    """Plant state -> the controller's view (perfect sensing)."""
    return VehicleState(
        tuple(x[POS]),
        tuple(x[VEL]),
        euler_from_quat(tuple(x[QUAT])),
        tuple(x[OMEGA]),
        plant.mixer.signed_speed_sum(x[ROTORS]),
    )


def initial_state(plant: QuadrotorPlant, scenario: ScenarioSpec) -> list[float]:
    ref0 = make_trajectory(scenario.reference).sample(0.0)
    x = plant.hover_state(ref0.pos_enu, ref0.yaw_rad)
    if scenario.start.condition == "landed":
        x[Z] = 0.0
        x[ROTORS] = [0.0] * 4
    return x


def loop_timing(
    scenario: ScenarioSpec, control_rate_hz: float | None = None
) -> tuple[int, float, float, int]:
    """(physics steps per control tick, physics dt [s], control dt [s], ticks)."""
    rate = control_rate_hz or scenario.control_rate_hz
    period = control_period(scenario.physics_rate_hz, rate)  # ConfigError if not whole steps
    n_sub = period.physics_steps
    dt_phys = 1.0 / scenario.physics_rate_hz
    dt_ctrl = period.period_s
    return n_sub, dt_phys, dt_ctrl, int(round(scenario.duration_s / dt_ctrl))


def motor_controller(params: object, vehicle: VehicleParams, dt: float):
    """The controller ``params`` belong to (controller protocol), built on ``vehicle``
    and prepared for the period dt; it must fill the motors level (the loop commands
    rotor speeds)."""
    cls = controller_class_for(params)
    if "motors" not in cls.output_levels:
        raise ValueError(f"controller {cls.name} has no motors output: not flyable in process")
    ctrl = cls(vehicle, params)
    ctrl.prepare(dt)
    return ctrl


def run_closed_loop(
    vehicle: VehicleParams,
    controller_params: object,
    scenario: ScenarioSpec,
    *,
    nominal_vehicle: VehicleParams | None = None,
    control_rate_hz: float | None = None,
    x0: list[float] | None = None,
    observe_fn: Callable[[list[float], QuadrotorPlant, int], VehicleState] | None = None,
    actuate_fn: Callable[[ControlOutput, QuadrotorPlant, int], Sequence[float]] | None = None,
    impairments: LoopImpairments = NO_IMPAIRMENTS,
    latency_compensation: bool = False,
) -> RunLog:
    """Fly ``scenario`` with the true ``vehicle``; the controller is built on
    ``nominal_vehicle`` (default: the true one, as in the paper), through the
    controller protocol (offboard/controllers/protocol.py: any controller with a
    motors output, its class found from the parameters). ``x0``
    overrides the scenario's start state (plant state layout).

    ``observe_fn(x, plant, time_usec)`` and ``actuate_fn(out, plant, time_usec)``
    replace the perfect-sensing view and the rotor speed command (default:
    :func:`observe` and ``out.rotor_speeds_rad_s``); time_usec is the physics
    time of the sample. tools/closed_loop_mavlink_view.py uses them to pass both
    edges through MAVLink's float32 encoding. ``impairments``: latency, jitter and
    sensor noise (module docstring); none by default. ``latency_compensation``:
    offboard's LatencyCompensator predicts each state over the latency."""
    plant = QuadrotorPlant(vehicle)
    traj = make_trajectory(scenario.reference)
    dist = Disturbances(scenario.disturbances, random.Random(scenario.seed))
    n_sub, dt_phys, dt_ctrl, n_ticks = loop_timing(scenario, control_rate_hz)
    ctrl = motor_controller(controller_params, nominal_vehicle or vehicle, dt_ctrl)
    x = list(x0) if x0 is not None else initial_state(plant, scenario)
    compensator = None
    if latency_compensation and impairments.latency_steps:
        compensator = LatencyCompensator(nominal_vehicle or vehicle)
        horizon = impairments.latency_steps * dt_phys  # state sample -> command acting
        in_flight: deque[tuple[float, tuple[float, ...]]] = deque(maxlen=256)  # as offboard/app.py
    if impairments.active:
        noise = noise_draws(impairments, n_ticks).tolist() if any(impairments.noise_std) else None
        acting = command_schedule(impairments, n_ticks, n_sub).tolist()
        commands = {-1: tuple(x[ROTORS])}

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
        if impairments.active and noise is not None:
            n = noise[k]
            seen = VehicleState(
                (s.pos_enu[0] + n[0], s.pos_enu[1] + n[1], s.pos_enu[2] + n[2]),
                (s.vel_enu[0] + n[3], s.vel_enu[1] + n[4], s.vel_enu[2] + n[5]),
                (s.euler_rad[0] + n[6], s.euler_rad[1] + n[7], s.euler_rad[2] + n[8]),
                (s.omega_flu[0] + n[9], s.omega_flu[1] + n[10], s.omega_flu[2] + n[11]),
                s.rotor_speed_sum_rad_s,
            )
        else:
            seen = s
        if compensator is not None and in_flight:  # predict to when this command acts
            seen = compensator.predict_piecewise(seen, list(in_flight), t, t + horizon)
        out = ctrl.step(seen, ref, dt_ctrl)
        if compensator is not None:
            in_flight.append((t + horizon, out.U))
        rows["t"].append(t)
        rows["pos"].append(s.pos_enu)
        rows["vel"].append(s.vel_enu)
        rows["eul"].append(s.euler_rad)
        rows["om"].append(s.omega_flu)
        rows["rp"].append(ref.pos_enu)
        rows["rv"].append(ref.vel_enu)
        rows["Uc"].append(out.U)
        rows["Ua"].append(plant.mixer.forward(x[ROTORS]))
        rows["x1d"].append(out.x1d_rad)
        rows["w"].append(out.rotor_speeds_rad_s)
        rows["sat"].append(out.rotor_saturated)
        err = math.dist(s.pos_enu, ref.pos_enu)
        if (
            not math.isfinite(err)
            or err > DIVERGED_ERROR_M
            or not math.cos(s.euler_rad[0]) * math.cos(s.euler_rad[1]) >= COS_DIVERGED_TILT
        ):
            diverged_at = t
            break
        w_cmd = out.rotor_speeds_rad_s if actuate_fn is None else actuate_fn(out, plant, time_usec)
        if impairments.active:
            commands[k] = w_cmd
            for j in range(n_sub):
                w_act = commands[acting[k * n_sub + j]]
                x = step(x, w_act, dt_phys, dist.sample(t + j * dt_phys))
            continue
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
