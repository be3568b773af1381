"""offboard's receive path under load: a real-time flight against the bundled
vehicle while another process floods offboard's port with valid MAVLink from
another system (tools/flood_mavlink.py, 3,000 msg/s: setpoints and HEARTBEATs
from sysid 66). offboard must decode and ignore them (they are not its
vehicle's) and fly as without them.

Real time on a shared 2-core machine with three busy processes: the bounds are
those of the unflooded short flight (test_offboard_realtime.py) - rate within
5 %, tracking 2x the lockstep figures, stale ticks at most 1 % (CI saw one of 997
when the machine was busy) - not performance figures."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.helpers import REPO, free_udp_port
from tests.integration.offboard_run import Result, offboard_cmd, short_scenario

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

RATE, FLOOD_S = 3000, 6.0


def test_flood_from_another_system_while_offboard_flies(tmp_path):
    sc = short_scenario(tmp_path, 4.0)
    port = free_udp_port()
    log_dir = tmp_path / "runs"
    cmd = offboard_cmd(
        "--scenario", str(sc), "--start", "hover", "--start-mode", "offboard", "--end", "hold",
        "--no-figures", port=port, log_dir=log_dir,
    )  # fmt: skip
    proc = subprocess.Popen(
        cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    flooder = subprocess.Popen(
        [sys.executable, "-m", "tools.flood_mavlink", "--port", str(port),
         "--rate", str(RATE), "--seconds", str(FLOOD_S)],
        cwd=REPO, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        out, err = proc.communicate(timeout=90)
        flood = json.loads(flooder.communicate(timeout=20)[0])
    finally:
        for p in (proc, flooder):
            if p.poll() is None:
                p.kill()
                p.communicate()
    r = Result(subprocess.CompletedProcess(cmd, proc.returncode, out, err), log_dir)
    assert r.rc == 0, r
    assert flood["sent"] >= 0.8 * RATE * FLOOD_S
    s = r.summary
    t = s["timing_flight"]
    print(
        f"\nflood {flood}; offboard received {s['link']['received_messages']} messages, "
        f"rate {t['achieved_rate_hz']:.2f} Hz, lateness p99 {t['lateness_p99_ms']:.2f} ms, "
        f"e2e p50 {t['e2e_latency_p50_ms']:.2f} ms, compute p50 {t['compute_p50_us']:.0f} us, "
        f"RMSE {s['tracking_rmse_m']:.3f} m"
    )
    # the flood really reached offboard's decoder (heartbeats + setpoints of sysid 66)
    assert s["link"]["received_messages"] > 0.5 * flood["sent"], s["link"]
    assert abs(t["deadline_rate_hz"] - 250.0) < 5.0, t  # absolute deadlines (served: bench)
    # a flood that starved the decoder would leave many ticks without a fresh state (and
    # after stale_abort_s end the flight); one preempted moment on 2 busy cores may leave one
    assert t["stale_ticks"] <= 0.01 * t["ticks"], t
    assert 3.9 < s["flight_time_s"] <= 4.0
    assert s["tracking_rmse_m"] < 0.3 and s["tracking_max_error_m"] < 0.6, s
    assert s["autopilot"] == "px4"  # the flood's heartbeats did not replace the vehicle
