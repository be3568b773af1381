"""MAVProxy 1.8.75 (the PyPI package, no GUI modules) as the GCS of a real sim_bridge
process on its GCS port, driven through its console as a user would
(tools/mavproxy_gcs.py), and the real offboard process flying on the API port.

What broke before, and is checked here: every frame carried sequence number 0
(MAVProxy reported 99.6 % loss on loopback), FTP was ignored (the parameter download
waited ~11 s for FTP timeouts), NAV_TAKEOFF below the minimum was refused, and
offboard's stream settings silenced the GCS's ATTITUDE, LOCAL_POSITION_NED and
GLOBAL_POSITION_INT (one stream table for all links) and refused its requests.
"""

from __future__ import annotations

import pytest

pytest.importorskip("MAVProxy")

from tools.mavproxy_gcs import run_session  # noqa: E402


@pytest.mark.slow
def test_mavproxy_gcs_session_with_offboard_flying_on_the_api_port(tmp_path):
    r = run_session(tmp_path, offboard=True)
    print(f"\nMAVProxy: parameters in {r['params']['fetch_s']:.2f} s, link {r['link_before']}, "
          f"after offboard {r['link_after']}, GCS rates in OFFBOARD "
          f"{r['gcs_rates_in_offboard_hz']}")  # fmt: skip
    assert r["sim_rc"] == 0, r["sim_stderr_tail"]
    # PX4 mode names (pymavlink's: Hold is AUTO.LOITER)
    assert r["mode_shown"] == "LOITER"
    # parameters: FTP answered at once (NAK), then the PARAM protocol; no FTP timeout
    assert r["params"]["count"] == 9 and r["params"]["fetch_s"] < 3.0, r["params"]
    assert r["ftp_timeouts"] == 0
    # sequence numbers: lossless on loopback, before and after the offboard flight
    for key in ("link_before", "link_after"):
        assert r[key]["packets"] > 50 and r[key]["lost"] == 0, r[key]
    # param set reached the vehicle: its takeoff minimum is the new MIS_TAKEOFF_ALT,
    # and MAVProxy's "takeoff 5" (5 m AMSL for PX4) is raised to it, as PX4 does
    assert r["param_set_seen"] == 3.0
    assert r["takeoff_min_alt_text"] == "Using minimum takeoff altitude: 3.00 m"
    assert r["disarm_refused_in_air"] >= 1  # disarm only once landed
    # offboard flew (its own exit code), the GCS's stream request on its link accepted
    off = r["offboard"]
    assert off["rc"] == 0, off["stderr_tail"]
    assert off["gcs_interval_ack"] == "ACCEPTED"
    # while offboard turned ATTITUDE/LOCAL_POSITION_NED/GLOBAL_POSITION_INT off on the
    # API link, the GCS link kept them (normal mode: 15, 1 -> 10 on request, 5 Hz);
    # bounds at half the nominal rate: the vehicle runs on a shared 2-core machine
    rates = r["gcs_rates_in_offboard_hz"]
    assert rates["seconds"] > 3.0, rates
    assert rates["ATTITUDE"] > 7.5 and rates["GLOBAL_POSITION_INT"] > 2.5, rates
    assert rates["LOCAL_POSITION_NED"] > 2.0, rates  # more than the 1 Hz default
    assert rates["VFR_HUD"] > 2.0, rates
