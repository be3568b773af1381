"""``sim_bridge --backend px4-sitl`` against a peer that connects and reads like
PX4's simulator_mavlink (tests/integration/px4_peer.py), over real TCP between
real processes: every field PX4 reads is checked on every message, and the peer
flies the vehicle on the sensor data (takeoff, then hover)."""

from __future__ import annotations

import csv
import json
import math

import pytest

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from sim_bridge.backends.motor_order import px4_airframe_params
from sim_bridge.backends.sensors import wmm_field_ned_gauss
from tests.helpers import REPO, SimBridge, free_tcp_port
from tests.integration.px4_peer import Px4Peer

PARAMS = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)
HOME = (47.397742, 8.545594, 488.0)  # configs/sim_bridge/default.yaml fc.home_*
HOVER_Z_NED_M = -2.0


def _peer(port: int) -> Px4Peer:
    b_n, b_e, _ = wmm_field_ned_gauss(*HOME, 2026.0)  # what PX4 looks up in its WMM tables
    return Px4Peer(
        port, px4_airframe_params(PARAMS), PARAMS.mass_kg,
        (PARAMS.inertia_kg_m2.x, PARAMS.inertia_kg_m2.y, PARAMS.inertia_kg_m2.z),
        PARAMS.thrust_max_N / 4.0, HOME[0], HOME[1], math.atan2(b_e, b_n),
    )  # fmt: skip


def takeoff_and_hover(z_ned_m: float, climb_s: float):  # noqa: ANN201
    """Disarmed for 0.5 s (controls all 0), then climb to -z_ned_m in climb_s and hold."""

    def profile(t_s: float) -> tuple[bool, tuple[float, float, float]]:
        if t_s < 0.5:
            return False, (0.0, 0.0, 0.0)
        return True, (0.0, 0.0, z_ned_m * min(1.0, (t_s - 0.5) / climb_s))

    return profile


def _fly(tmp_path, seconds: float, profile, *extra: str):  # noqa: ANN001, ANN202
    port = free_tcp_port()
    log = tmp_path / "log"
    sim = SimBridge("--backend", "px4-sitl", "--px4-port", str(port), "--start", "landed",
                    "--log", str(log), "--max-time-s", str(seconds), *extra)  # fmt: skip
    assert "px4-sitl backend listening on tcp 127.0.0.1:" in sim.banner
    peer = _peer(port)
    try:
        peer.fly(profile, seconds)
        assert sim.proc.wait(30) == 0
    finally:
        sim.stop()
    stats = json.loads(sim.stats_line.split("sim_bridge: stats ", 1)[1])
    with open(log / "truth.csv") as f:
        truth = list(csv.DictReader(f))
    return peer, stats, truth


def _common_checks(peer: Px4Peer, stats: dict, seconds: float) -> None:
    c = peer.checks
    assert c.violations == []
    steps = round(seconds * 250)
    px4 = stats["px4"]
    assert px4["steps"] == steps and c.counts["HIL_SENSOR"] == steps
    # lockstep: every step after PX4's first answer waited for its answer (none timed
    # out); before it the vehicle ran free on the wall clock, 4 ms a step, while the
    # peer connected (at most 1 s of it on a loaded machine)
    assert px4["lockstep_steps"] + px4["free_run_steps"] == steps
    assert 1 <= px4["free_run_steps"] <= 250 and px4["lockstep_timeouts"] == 0
    assert px4["hil_actuator_controls"] == c.answered
    assert px4["state_interval_us"] == 5000  # PX4's SET_MESSAGE_INTERVAL was honoured
    # rates in simulated time: MAG 100 Hz, BARO 50 Hz, GPS 10 Hz, HEARTBEAT 1 Hz,
    # HIL_STATE_QUATERNION 200 Hz after the request (4 ms steps: 5 ms on average)
    assert abs(c.mag_samples - 100 * seconds) <= 1 and abs(c.baro_samples - 50 * seconds) <= 1
    assert abs(c.gps_samples - 10 * seconds) <= 1 and abs(c.heartbeats - seconds) <= 1
    state_span_s = (c.last_sensor_us - c.first_state_us) * 1e-6
    assert c.state_after_request == pytest.approx(200 * state_span_s, abs=2)
    assert stats["commands"]["dropped"] == {}


def test_px4_peer_takeoff_short(tmp_path):
    seconds = 2.5
    peer, stats, truth = _fly(tmp_path, seconds, takeoff_and_hover(-0.5, 1.0))
    _common_checks(peer, stats, seconds)
    rows = [r for r in truth if float(r["t_s"]) < 0.5]
    assert all(r["armed"] == "0" and float(r["pz_enu_m"]) == 0.0 for r in rows)  # disarmed: zeros
    end = truth[-1]
    assert end["armed"] == "1" and abs(float(end["pz_enu_m"]) - 0.5) < 0.15  # climbed on sensors
    assert math.hypot(float(end["px_enu_m"]), float(end["py_enu_m"])) < 0.1


@pytest.mark.slow
def test_px4_peer_hovers_60_s_within_10_cm(tmp_path):
    """The issue's criterion: 60 s of lockstep hover with the PX4 peer, truth within 0.1 m."""
    settle_s, hover_s = 8.0, 60.0
    profile = takeoff_and_hover(HOVER_Z_NED_M, 3.0)
    peer, stats, truth = _fly(tmp_path, settle_s + hover_s, profile, "--noise")
    _common_checks(peer, stats, settle_s + hover_s)
    errors = [
        math.sqrt(float(r["px_enu_m"]) ** 2 + float(r["py_enu_m"]) ** 2
                  + (float(r["pz_enu_m"]) + HOVER_Z_NED_M) ** 2)
        for r in truth if float(r["t_s"]) >= settle_s
    ]  # fmt: skip
    assert len(errors) >= hover_s * 250
    print(f"60 s hover with --noise: max error {max(errors):.4f} m, "
          f"rms {math.sqrt(sum(e * e for e in errors) / len(errors)):.4f} m")  # fmt: skip
    assert max(errors) < 0.1
