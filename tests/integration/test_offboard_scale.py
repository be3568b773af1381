"""Cross-process scale: the force and moments the vehicle applied (its truth log)
against what offboard's controller asked (ticks.csv U1..U4), within 1 %, for every
output level, the plus airframe besides quad-X (quad-X itself on the helix flights of
test_offboard_lockstep.py), a vehicle with an idle rotor speed
(and an ideal ESC, so the actual rotor speeds are checked too), the MPC_THR_HOVER
fallback, and a vehicle whose thrust coefficient differs from offboard's nominal one.

offboard and sim_bridge run as processes over UDP in lockstep (deterministic). For
each controlled flight tick the setpoint is found in the vehicle's setpoints.csv by
the state time it echoes, and the truth.csv row of the physics step in which it took
effect gives what the vehicle commanded to its ESCs (eq 4 of the commanded rotor
speeds, through the airframe's mixer). "Asked": at motors and thrust_torque the
controller asks all of U (compared where neither mixer saturates); at rates and
attitude it asks the collective thrust U1 (the moments are the vehicle's own loops).
The float32 fields leave ~1e-6 relative; 1 % is the issue's bound, and a 5 % scale
error on either side fails it (the cheap fast-tier twin is
test_scale_across_the_wire.py)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from tests.helpers import REPO, SimBridge, free_udp_port
from tests.integration.offboard_faults_common import offboard_config
from tests.integration.offboard_run import run_offboard, short_scenario
from tests.integration.scale_check import SCALE_TOL, check_scale
from tests.integration.udp_proxy import UdpProxy

HOVER_START = ("--lockstep", "--start", "hover", "--start-mode", "offboard", "--end", "hold")
MSG_PARAM_VALUE = 22
VEHICLES = {
    "plus": ("paper_plus.yaml", {}),
    # idle at 150 rad/s (thrust floor 1.8 N) and an ideal ESC: the actual rotor speeds
    # are the command, so the wrench the plant integrated is checked as well
    "idle_ideal_esc": ("px4_quad_x.yaml", {"rotor_speed_min_rad_s": 150.0, "esc_gain_1_s": None}),
}


def vehicle_file(tmp_path: Path, name: str) -> Path:
    base, changes = VEHICLES[name]
    data = yaml.safe_load((REPO / "configs/vehicle" / base).read_text())
    data.update(changes)
    p = tmp_path / f"vehicle_{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.slow
@pytest.mark.parametrize(
    ("airframe", "level"),
    [
        # quad_x (the bundled default vehicle) at every level: checked on the 8 s
        # helix flights of test_offboard_lockstep.py (both controllers), same checks
        ("plus", "motors"),
        ("plus", "thrust_torque"),
        ("plus", "rates"),
        ("idle_ideal_esc", "motors"),
        ("idle_ideal_esc", "thrust_torque"),
        ("idle_ideal_esc", "rates"),
    ],
)
def test_applied_force_and_moments_match_the_asked(tmp_path, airframe, level):
    vf = vehicle_file(tmp_path, airframe)
    cfg = offboard_config(tmp_path, vehicle_config=str(vf))
    sc = short_scenario(tmp_path, 2.0)
    r = run_offboard(
        "--config", str(cfg), "--output", level, "--scenario", str(sc), *HOVER_START,
        "--no-figures", log_dir=tmp_path / "runs",
    )  # fmt: skip
    assert r.rc == 0, r
    v = load_config(vf, VehicleParams)
    # the vehicle's MPC_THR_HOVER, read over MAVLink (float32)
    assert r.summary["hover_thrust_norm"] == pytest.approx(
        v.mass_kg * v.gravity_m_s2 / v.thrust_max_N, rel=1e-6
    )
    check_scale(r.run_dir, level, actual=airframe == "idle_ideal_esc")


@pytest.mark.slow
def test_hover_thrust_fallback_gives_the_scale_of_the_bundled_vehicle(tmp_path):
    """The bundled vehicle never answers the hover-thrust read (offboard asks for a
    parameter it does not have): offboard falls back to the nominal m g / thrust_max,
    which is the bundled vehicle's (built from the same vehicle file), so the thrust
    it applies is still the asked one."""
    cfg = offboard_config(tmp_path, session={"hover_thrust_param": "NO_SUCH_PARAM"})
    sc = short_scenario(tmp_path, 2.0)
    r = run_offboard(
        "--config", str(cfg), "--output", "rates", "--scenario", str(sc), *HOVER_START,
        "--no-figures", log_dir=tmp_path / "runs",
    )  # fmt: skip
    assert r.rc == 0, r
    assert r.summary["hover_thrust_norm"] is None
    assert "WARNING: no NO_SUCH_PARAM from the vehicle" in r.events
    check_scale(r.run_dir, "rates")


def _external_lockstep(tmp_path: Path, vehicle: Path, drop_param_value: bool):
    """offboard --vehicle external --lockstep at the rates level against a sim_bridge
    built from ``vehicle`` (offboard's nominal vehicle stays px4_quad_x.yaml),
    through a proxy that drops PARAM_VALUE if asked."""
    tmp_path.mkdir()
    sc = short_scenario(tmp_path, 2.0)
    port = free_udp_port()
    proxy = UdpProxy(port, 0, frozenset({MSG_PARAM_VALUE}) if drop_param_value else frozenset())
    sim = SimBridge(
        "--lockstep", "--start", "hover", "--scenario", str(sc), "--vehicle", str(vehicle),
        "--log", str(tmp_path / "vehicle"), api_port=proxy.port,
    )  # fmt: skip
    proxy.vehicle = ("127.0.0.1", sim.bind_port)
    try:
        time.sleep(0.2)  # the vehicle waits with its first state
        r = run_offboard(
            "--vehicle", "external", "--controller", "ibs_cf", "--output", "rates",
            "--scenario", str(sc), "--lockstep", "--end", "hold", "--no-figures",
            log_dir=tmp_path / "runs", port=port,
        )  # fmt: skip
    finally:
        assert sim.stop() == 0
        proxy.close()
    return r, proxy


@pytest.mark.slow
def test_vehicle_hover_thrust_makes_the_thrust_right_when_the_nominal_rotors_are_not(tmp_path):
    """The vehicle's rotors give 10 % more thrust than offboard's nominal model says.
    At the rates level the thrust is normalised with the vehicle's MPC_THR_HOVER
    (U1 / (m g) x hover, as PX4's hover-thrust estimator models it), so the applied
    thrust is the asked one all the same; the nominal m g / thrust_max would be 10 %
    off. Without MPC_THR_HOVER (the proxy drops PARAM_VALUE) offboard therefore
    refuses to fly an external vehicle at this level: exit 4 before arming."""
    data = yaml.safe_load((REPO / "configs/vehicle/px4_quad_x.yaml").read_text())
    data["thrust_coeff_N_s2"] *= 1.10
    vf = tmp_path / "vehicle_strong.yaml"
    vf.write_text(yaml.safe_dump(data))
    strong = load_config(vf, VehicleParams)
    nominal = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)

    r, _ = _external_lockstep(tmp_path / "with", vf, drop_param_value=False)
    assert r.rc == 0, r
    hover = strong.mass_kg * strong.gravity_m_s2 / strong.thrust_max_N
    assert r.summary["hover_thrust_norm"] == pytest.approx(hover, rel=1e-6)
    r.run_dir.joinpath("vehicle").symlink_to(tmp_path / "with" / "vehicle")
    m = check_scale(r.run_dir, "rates")
    # what the nominal normalisation would have applied: 10 % more
    wrong = m["asked"][:, 0] * strong.thrust_max_N / nominal.thrust_max_N
    assert np.all(wrong / m["asked"][:, 0] > 1.0 + 5 * SCALE_TOL)

    r, proxy = _external_lockstep(tmp_path / "without", vf, drop_param_value=True)
    assert r.rc == 4, r
    assert proxy.dropped_frames >= 3  # every PARAM_VALUE answer (3 attempts) dropped
    assert "no MPC_THR_HOVER from the vehicle" in r.summary["reason"]
    assert r.summary["flight_ticks"] == 0
    assert "phase configure -> done" in r.events and "arm: ACCEPTED" not in r.events
