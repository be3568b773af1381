"""One flight with DroneKit (dronekit2 3.0.0, the maintained fork of DroneKit-Python)
against sim_bridge's ArduCopter persona (tools/dronekit_flight.py): connect with
wait_ready, GUIDED, arm, simple_takeoff(3), a local position target, LAND."""

from __future__ import annotations

import pytest

pytest.importorskip("dronekit")

from tools.dronekit_flight import run_flight  # noqa: E402


@pytest.mark.slow
def test_dronekit_guided_takeoff_move_and_land(tmp_path):
    r = run_flight(tmp_path)
    assert r["sim_rc"] == 0, r["sim_stderr_tail"]
    assert r["connect_ready_s"] < 15.0 and r["params"] > 50
    assert r["mode_at_connect"] == "STABILIZE" and r["guid_timeout"] == 3.0
    assert 2.85 <= r["alt_after_takeoff_m"] < 3.6
    assert 1.5 < r["north_moved_m"] < 2.3
    assert r["ekf_ok"]
    assert r["landed_disarmed_s"] < 30.0
