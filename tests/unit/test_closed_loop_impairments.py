"""The latency, jitter and noise knobs of tools/closed_loop.py do what its
docstring says (and nothing when they are off)."""

from __future__ import annotations

import dataclasses

import numpy as np

from offboard.controllers import VehicleState, load_controller_params
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tools.closed_loop import (
    LoopImpairments,
    command_schedule,
    impairment_rng,
    noise_draws,
    observe,
    run_closed_loop,
)

IDEAL = dataclasses.replace(
    load_config("configs/vehicle/paper_plus.yaml", VehicleParams), esc_gain_1_s=None
)
SC = dataclasses.replace(load_scenario("configs/scenario/paper_helix.yaml"), duration_s=1.0)
PARAMS = load_controller_params("configs/controller/ibs_cf.yaml")
N_SUB = 4  # 1 kHz physics, 250 Hz control


def _applied_from(log, k: int) -> np.ndarray:
    """U of a rotor speed command clipped to the limits (the ideal ESC applies it)."""
    w = np.clip(log.rotor_cmd_rad_s[k], IDEAL.rotor_speed_min_rad_s, IDEAL.rotor_speed_max_rad_s)
    return np.array(Mixer(IDEAL).forward(tuple(w)))


def test_without_latency_the_command_of_the_last_tick_is_what_acts():
    log = run_closed_loop(IDEAL, PARAMS, SC)
    for k in range(1, len(log.t)):
        np.testing.assert_allclose(log.U_applied[k], _applied_from(log, k - 1), rtol=1e-12)


def test_latency_delays_the_command_by_whole_physics_steps():
    # d = 5 steps: at the last step before t_k (step 4k - 1) command k - 2 acts
    log = run_closed_loop(IDEAL, PARAMS, SC, impairments=LoopImpairments(latency_steps=5))
    w0 = np.array(Mixer(IDEAL).forward((IDEAL.hover_rotor_speed_rad_s,) * 4))
    np.testing.assert_allclose(log.U_applied[1], w0, rtol=1e-12)  # no command yet: the start's
    for k in range(2, len(log.t)):
        np.testing.assert_allclose(log.U_applied[k], _applied_from(log, k - 2), rtol=1e-12)
    assert np.abs(log.pos_enu - run_closed_loop(IDEAL, PARAMS, SC).pos_enu).max() > 1e-4


def test_jitter_schedule_is_the_newest_command_arrived():
    imp = LoopImpairments(latency_steps=2, jitter_steps=9, seed=3)
    n_ticks = 250
    acting = command_schedule(imp, n_ticks, N_SUB)
    j = impairment_rng(3, 1).integers(0, 10, size=n_ticks)
    arrival = np.arange(n_ticks) * N_SUB + 2 + j
    assert j.min() == 0 and j.max() == 9  # the whole range is drawn
    for i in range(n_ticks * N_SUB):
        arrived = np.nonzero(arrival <= i)[0]
        assert acting[i] == (arrived.max() if arrived.size else -1)
        assert acting[i] <= i // N_SUB  # causal
    assert np.all(np.diff(acting) >= 0)
    log = run_closed_loop(IDEAL, PARAMS, SC, impairments=imp)
    for k in range(1, len(log.t)):
        a = acting[k * N_SUB - 1]
        want = (
            _applied_from(log, a) if a >= 0
            else np.array(Mixer(IDEAL).forward((IDEAL.hover_rotor_speed_rad_s,) * 4))
        )  # fmt: skip
        np.testing.assert_allclose(log.U_applied[k], want, rtol=1e-12)


def test_noise_is_added_to_what_the_controller_reads_and_the_log_keeps_the_truth():
    imp = LoopImpairments(noise_std=(0.02, 0.03, 0.004, 0.01), seed=11)
    log = run_closed_loop(IDEAL, PARAMS, SC, impairments=imp)
    noise = noise_draws(imp, len(log.t))

    # the same noise through the observe hook: the controller sees the same states ...
    def noisy(x, plant, time_usec):
        k = round(time_usec / 4000)
        s, n = observe(x, plant), noise[k]
        return VehicleState(
            tuple(np.add(s.pos_enu, n[0:3])), tuple(np.add(s.vel_enu, n[3:6])),
            tuple(np.add(s.euler_rad, n[6:9])), tuple(np.add(s.omega_flu, n[9:12])),
            s.rotor_speed_sum_rad_s,
        )  # fmt: skip

    hooked = run_closed_loop(IDEAL, PARAMS, SC, observe_fn=noisy)
    assert np.array_equal(hooked.U_cmd, log.U_cmd)
    # ... and logs them, where the impairment path logs the true state
    np.testing.assert_allclose(hooked.pos_enu - log.pos_enu, noise[:, 0:3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(hooked.euler_rad - log.euler_rad, noise[:, 6:9], atol=1e-12)
    # drawn per channel with the configured std, from the run's seed only
    assert np.allclose(noise.std(axis=0), np.repeat(imp.noise_std, 3), rtol=0.15)
    assert np.array_equal(noise_draws(imp, 10), noise[:10])
    assert not np.array_equal(noise_draws(dataclasses.replace(imp, seed=12), 10), noise[:10])


def test_latency_compensation_steps_the_controller_on_offboards_prediction():
    """With compensation each tick's state is predicted from its sample time t_k to
    t_k + d dt_phys by offboard's LatencyCompensator (nominal vehicle), replaying the
    commands in flight (each acting from its own tick + d), as offboard/app.py does;
    the controller steps on that prediction. Replayed here tick by tick from the
    logged true states: the commanded U must be the same floats."""
    from collections import deque

    from offboard.controllers import make_controller
    from offboard.reference import make_trajectory
    from offboard.timing.latency import LatencyCompensator

    vehicle = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
    d, dt_phys, dt = 12, 1e-3, N_SUB * 1e-3
    imp = LoopImpairments(latency_steps=d)
    log = run_closed_loop(vehicle, PARAMS, SC, impairments=imp, latency_compensation=True)
    plain = run_closed_loop(vehicle, PARAMS, SC, impairments=imp)
    comp, ctrl = LatencyCompensator(vehicle), make_controller(vehicle, PARAMS)
    traj = make_trajectory(SC.reference)
    in_flight: deque = deque(maxlen=256)
    for k in range(len(log.t)):
        t = k * dt
        s = VehicleState(tuple(log.pos_enu[k]), tuple(log.vel_enu[k]),
                         tuple(log.euler_rad[k]), tuple(log.omega_flu[k]),
                         Mixer(vehicle).signed_speed_sum(_speeds_at(log, k, vehicle)))  # fmt: skip
        if in_flight:
            s = comp.predict_piecewise(s, list(in_flight), t, t + d * dt_phys)
        U = ctrl.step(s, traj.sample(t), dt).U
        in_flight.append((t + d * dt_phys, U))
        np.testing.assert_allclose(U, log.U_cmd[k], rtol=1e-9, atol=1e-9)
    assert np.abs(log.U_cmd - plain.U_cmd).max() > 1e-3  # the prediction changed the commands


def _speeds_at(log, k: int, vehicle) -> tuple[float, ...]:
    """The rotor speeds at tick k, from the applied U (eq 4 inverted: w_i^2 = M^-1 U)."""
    sq = np.array(Mixer(vehicle).inverse) @ log.U_applied[k]
    return tuple(np.sqrt(np.maximum(sq, 0.0)))
