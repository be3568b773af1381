"""The linearised closed loop (tools/linearise.py) is the loop's own map, differentiated.

- flying the map's pieces is tools/closed_loop.py's loop, float for float;
- the Jacobian assembled from the controller's and the plant's parts (and the
  commands in flight) is the whole period map's Jacobian, for delays within a
  period and across periods;
- the plant's period Jacobian composed from its physics steps is the period's;
- the rotor-speed block is eq 5's exact solution (a physics check that does not
  go through the code's Jacobian machinery);
- a delay of whole periods moves commands through the in-flight states.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from offboard.controllers import load_controller_params
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tools.closed_loop import run_closed_loop
from tools.linearise import (
    N_PLANT,
    PeriodMap,
    PlantSteps,
    assemble,
    controller_jacobian,
    delay_split,
    fly_to,
    full_jacobian,
    modes,
    plant_jacobian,
    spectral_radius,
    state_labels,
)

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
PAPER = load_scenario("configs/scenario/paper_helix.yaml")
PARAMS = {k: load_controller_params(f"configs/controller/{k}.yaml") for k in ("ibs", "ibs_cf")}


@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
def test_flying_the_map_is_the_loop(kind):
    sc = dataclasses.replace(PAPER, duration_s=4.6)  # past the x step at 4 s
    pm = PeriodMap(VEHICLE, PARAMS[kind], sc, control_rate_hz=125.0)
    ticks = [1, 300, 570]
    ops = fly_to(pm, ticks)
    log = run_closed_loop(VEHICLE, PARAMS[kind], sc, control_rate_hz=125.0)
    for k, op in zip(ticks, ops, strict=True):
        assert op.xp[0:3] == tuple(log.pos_enu[k]) and op.xp[3:6] == tuple(log.vel_enu[k])
        assert op.xp[9:12] == tuple(log.omega_flu[k])
        assert np.abs(np.array(op.xp[6:9]) - log.euler_rad[k]).max() < 1e-12
        assert op.cmd == tuple(log.rotor_cmd_rad_s[k])


@pytest.fixture(scope="module")
def helix_point():
    pm = PeriodMap(VEHICLE, PARAMS["ibs_cf"], PAPER, control_rate_hz=250.0)
    (op,) = fly_to(pm, [round(5.0 * 250)])  # climbing, after the x step
    return pm, op, controller_jacobian(pm, op)


@pytest.mark.parametrize("latency_steps", [0, 3, 4, 9])
def test_the_assembled_jacobian_is_the_whole_maps(helix_point, latency_steps):
    pm, op, cj = helix_point
    q, r, n_fl = delay_split(latency_steps, pm.n_sub)
    A = assemble(cj, PlantSteps(pm, op, pm.plant).period(r), q, r)
    F = full_jacobian(pm, op, latency_steps)
    assert A.shape == F.shape == (N_PLANT + len(op.cs) + 4 * n_fl,) * 2
    assert np.abs(A - F).max() <= 1e-7 * np.abs(F).max()
    assert abs(spectral_radius(A) - spectral_radius(F)) < 1e-7


@pytest.mark.parametrize("r", [0, 1, 3])
def test_the_composed_plant_jacobian_is_the_periods(helix_point, r):
    pm, op, _cj = helix_point
    a, b = plant_jacobian(pm, op, r, pm.plant), PlantSteps(pm, op, pm.plant).period(r)
    for x, y in ((a.Phi, b.Phi), (a.G_old, b.G_old), (a.G_new, b.G_new)):
        assert np.abs(x - y).max() <= 1e-8 * max(1.0, np.abs(x).max())


@pytest.mark.parametrize("km", [10.0, 50.0, None])
def test_the_rotor_block_is_eq5s_solution(helix_point, km):
    """dw(T)/dw(0) = e^(-K_m T), dw(T)/dw_cmd = 1 - e^(-K_m T) per rotor (eq 5 with the
    command held; ideal ESC: the command itself), nothing across rotors."""
    pm, op, _cj = helix_point
    pj = PlantSteps(pm, op, pm.plant_for(km)).period(0)
    decay = 0.0 if km is None else math.exp(-km * pm.dt_ctrl)
    assert pj.Phi[12:16, 12:16] == pytest.approx(decay * np.eye(4), abs=1e-7)
    assert pj.G_new[12:16] == pytest.approx((1.0 - decay) * np.eye(4), abs=1e-7)
    assert np.abs(pj.Phi[12:16, :12]).max() < 1e-9  # the rigid body does not drive the ESC


def test_a_delay_of_whole_periods_is_a_shift_register(helix_point):
    pm, op, cj = helix_point
    A = assemble(cj, PlantSteps(pm, op, pm.plant).period(0), 2, 0)
    n0 = N_PLANT + len(op.cs)
    # slot 0 is the fresh command, slot 1 the previous one, and the plant takes slot 1
    assert np.array_equal(A[n0 + 4 : n0 + 8, n0 : n0 + 4], np.eye(4))
    assert np.abs(A[:N_PLANT, n0 + 4 : n0 + 8]).max() > 0.1
    assert np.abs(A[:N_PLANT, n0 : n0 + 4]).max() == 0.0


def test_modes_report_the_continuous_rate_and_frequency():
    """A 2x2 rotation-contraction with known s = -1 +- 2 pi 3j at dt = 0.01 s."""
    dt, s = 0.01, complex(-1.0, 2 * math.pi * 3.0)
    z = np.exp(s * dt)
    A = np.array([[z.real, -z.imag], [z.imag, z.real]])
    (m,) = modes(A, dt, ["a", "b"])
    assert m.growth_1_s == pytest.approx(-1.0) and m.freq_hz == pytest.approx(3.0)
    assert m.damping == pytest.approx(1.0 / abs(s))


def test_hover_is_stable_at_the_vehicles_esc_and_labels_fit(helix_point):
    pm, op, cj = helix_point
    A = assemble(cj, PlantSteps(pm, op, pm.plant).period(0), 0, 0)
    assert spectral_radius(A) < 1.0
    assert len(state_labels(op, 0)) == A.shape[0]
