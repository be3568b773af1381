"""The setpoint scales across the wire, every output level in one cheap run (fast tier).

A lockstep sim_bridge process, started airborne in OFFBOARD, is flown by a client
that encodes each level's setpoint with offboard's own encoder
(offboard/link/setpoints.py, normalised with the MPC_THR_HOVER the vehicle reports
over MAVLink), for a fixed asked U. The vehicle's truth log must show that U in what
it commands to its ESCs (eq 4 of the commanded rotor speeds) over the physics step
the setpoint drives: all four components at motors and thrust_torque, the
collective thrust at rates and attitude (there the moments are the vehicle's own
loops'). A thrust or torque scale wrong by 5 % on either side of the link fails it
(bound 1 %; the float32 fields leave ~1e-6). A second cheap test flies the offboard
process itself at the rates level against a vehicle with 5 % more rotor thrust than
offboard's nominal model: the MPC_THR_HOVER it reads must reach the encoder. The
same through the offboard process per level, airframe, idle speed and the
MPC_THR_HOVER fallback: test_offboard_scale.py (slow tier)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from offboard.controllers import ControlOutput
from offboard.link.setpoints import SetpointEncoder
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import load_config
from quadcore.wire.scales import WireScales
from tests.helpers import REPO, SimBridge, free_udp_port
from tests.integration.offboard_run import run_offboard, short_scenario, sim_config_with
from tests.integration.scale_check import (
    SCALE_TOL,
    U_CMD,
    matched_flight,
    read_columns,
    relative_errors,
    us,
)
from tools.lockstep_client import LockstepClient, M

VEHICLE = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)
LEVELS = ("motors", "thrust_torque", "rates", "attitude")
STEPS = 12  # per level
# asked: 3 % above the weight, moments well inside the rotors' authority (unsaturated)
U_ASK = (1.03 * VEHICLE.mass_kg * VEHICLE.gravity_m_s2, 0.25, -0.2, 0.03)


def _output(U: tuple[float, ...]) -> ControlOutput:
    w, saturated = Mixer(VEHICLE).rotor_speeds(U)
    assert not saturated
    return ControlOutput(U, (0.02, -0.01, 0.0), (0.1, -0.05, 0.02), w, False, False, {})


def test_every_level_applies_the_asked_force_and_moments(tmp_path):
    port = free_udp_port()
    client = LockstepClient(port)
    cfg = sim_config_with(tmp_path, start_mode="offboard")
    sim = SimBridge(
        "--config", str(cfg), "--lockstep", "--start", "hover", "--log", str(tmp_path / "v"),
        api_port=port,
    )  # fmt: skip
    answered: dict[str, list[int]] = {lvl: [] for lvl in LEVELS}
    try:
        odom = client.wait_odometry()
        client.send(M.MAVLink_param_request_read_message(1, 1, b"MPC_THR_HOVER", -1))
        pv = client.recv_until(lambda m: m.get_type() == "PARAM_VALUE")
        norm = WireScales.from_vehicle(VEHICLE, pv.param_value)
        out = _output(U_ASK)
        for level in LEVELS:
            enc = SetpointEncoder(client.mav, level, norm, (1, 1))
            enc.lockstep = True
            for _ in range(STEPS):
                client.send(enc.encode(out, odom.time_usec))
                answered[level].append(odom.time_usec)
                odom = client.wait_odometry()
    finally:
        client.close()
        assert sim.stop() == 0
    truth = read_columns(tmp_path / "v" / "truth.csv")
    row_at = {us(t): i for i, t in enumerate(truth["t_s"])}
    sps = read_columns(tmp_path / "v" / "setpoints.csv")
    # every setpoint took effect in OFFBOARD at the time of the state it answers
    # (lockstep, no injected latency: 0 simulated time), matched by that time
    assert len(sps["stamp_s"]) >= len(LEVELS) * STEPS
    assert all(o == 1.0 for o in sps["in_offboard"])
    assert [us(e) for e in sps["effect_vehicle_s"]] == [us(s) for s in sps["stamp_s"]]
    assert all(v == 0.0 for v in sps["e2e_vehicle_ms"][1:])  # [0]: time 0 is never matched
    for level in LEVELS:
        cmd = np.array([[truth[c][row_at[t]] for c in U_CMD] for t in answered[level]])
        axes = 4 if level in ("motors", "thrust_torque") else 1
        err = np.abs(cmd[:, :axes] - np.array(U_ASK[:axes])) / np.abs(U_ASK[:axes])
        assert err.max() < SCALE_TOL, (level, cmd[:, :axes], U_ASK[:axes])


def test_offboard_normalises_the_thrust_with_the_vehicles_hover_thrust(tmp_path):
    """The offboard process at the rates level against a vehicle whose rotors give 5 %
    more thrust than offboard's nominal model: with the MPC_THR_HOVER the vehicle
    reports, the thrust it applies is the asked one (the nominal m g / thrust_max
    would be 5 % off). Lockstep, airborne in OFFBOARD from the first state, 0.5 s."""
    data = yaml.safe_load((REPO / "configs/vehicle/px4_quad_x.yaml").read_text())
    data["thrust_coeff_N_s2"] *= 1.05
    vf = tmp_path / "vehicle_strong.yaml"
    vf.write_text(yaml.safe_dump(data))
    sc = short_scenario(tmp_path, 0.5)
    cfg = sim_config_with(tmp_path, start_mode="offboard")
    port = free_udp_port()
    sim = SimBridge(
        "--config", str(cfg), "--lockstep", "--start", "hover", "--scenario", str(sc),
        "--vehicle", str(vf), "--log", str(tmp_path / "vehicle"), api_port=port,
    )  # fmt: skip
    try:
        r = run_offboard(
            "--vehicle", "external", "--lockstep", "--output", "rates", "--scenario", str(sc),
            "--end", "hold", "--no-figures", log_dir=tmp_path / "runs", port=port,
        )  # fmt: skip
    finally:
        assert sim.stop() == 0
    assert r.rc == 0, r
    strong = load_config(vf, VehicleParams)
    hover = strong.mass_kg * strong.gravity_m_s2 / strong.thrust_max_N
    assert r.summary["hover_thrust_norm"] == pytest.approx(hover, rel=1e-6)
    r.run_dir.joinpath("vehicle").symlink_to(tmp_path / "vehicle")
    m = matched_flight(r.run_dir, "rates")
    assert len(m["asked"]) >= 0.75 * m["n_fly"] and m["n_fly"] == 125
    err = relative_errors(m["cmd"][:, :1], m["asked"][:, :1])
    assert err.max() < SCALE_TOL, err.max()
