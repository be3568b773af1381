"""MAVProxy 1.8.75 as the GCS of sim_bridge's ArduCopter persona, driven through its
console (tools/mavproxy_gcs_ardupilot.py): ArduPilot is MAVProxy's native autopilot,
so its mode names, ``mode guided``, ``takeoff`` (relative) and ``param`` work as
they do against ArduCopter; then the real offboard process flies through GUIDED on
the API port while MAVProxy watches."""

from __future__ import annotations

import pytest

pytest.importorskip("MAVProxy")

from tools.mavproxy_gcs_ardupilot import run_session  # noqa: E402


@pytest.mark.slow
def test_mavproxy_drives_the_ardupilot_persona_and_offboard_flies_guided(tmp_path):
    r = run_session(tmp_path, offboard=True)
    assert r["sim_rc"] == 0, r["sim_stderr_tail"]
    assert r["mode_shown"] == "STABILIZE"  # ArduCopter boots in STABILIZE
    assert r["mode_name_errors"] == 0 and r["unknown_mode"] == 0
    assert r["params"]["count"] > 50 and r["params"]["fetch_s"] < 10.0, r["params"]
    for key in ("link_before", "link_after"):
        assert r[key]["packets"] > 50 and r[key]["lost"] == 0, r[key]
    assert r["param_set_seen"] == 2.0
    assert r["acro_refused_text"] == "Mode change to ACRO failed: not emulated"
    assert r["landed_disarmed"]
    # "takeoff 3": 3 m above home, as MAVProxy saw it (None: no position streamed)
    top = r["takeoff_top_alt_m"]
    assert top is not None and 2.5 < top < 3.6, top
    off = r["offboard"]
    assert off["rc"] == 0, off["stderr_tail"]
    assert off["rmse_m"] is not None and off["rmse_m"] < 1.0
