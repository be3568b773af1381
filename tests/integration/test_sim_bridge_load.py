"""Load: while the owner (255/190) flies a line in OFFBOARD in real time, a second
process (tools/flood_mavlink.py) floods the vehicle with 10,000 valid messages/s from
sysid 66 for 5 s (loopback). The vehicle keeps flying the owner's setpoints (tracking
error < 0.3 m; a single applied flood setpoint targets 20 m away or tilts it hard),
answers the owner's commands, keeps its heartbeat, and counts the flood as refused
setpoints. Physics lateness and ACK latency are printed (``-s``), not asserted: they
are wall-clock figures on a shared machine."""

from __future__ import annotations

import json
import math
import select
import subprocess
import sys
import time

import pytest

from tests.helpers import REPO, Client, SimBridge, mavutil

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

M = mavutil.mavlink
MASK_POS_VEL = 0x0DC0  # position + velocity feed-forward; no accel, no yaw/yaw rate
FLOOD_S, RATE = 5.0, 10_000


@pytest.mark.parametrize("mix", ["setpoints", "commands"])
def test_flood_from_another_system_while_the_owner_flies(mix):
    """``setpoints``: the four setpoint types + HEARTBEAT (refused by ownership);
    ``commands``: REQUEST_MESSAGE, PING, PARAM_REQUEST_READ, which the vehicle would
    answer (rate-limited per source: 500/s)."""
    sim = SimBridge("--start", "hover")
    c = Client(sim.api_port)
    flooder = None
    try:
        assert c.wait_heartbeat(5.0) is not None
        lp = c.recv("LOCAL_POSITION_NED", 2.0)
        p0 = (lp.x, lp.y, lp.z)
        v = (0.4, 0.0, 0.0)
        tv = [lp.time_boot_ms * 1e-3, None]  # newest vehicle time seen, ramp start

        def sp_at(t_vehicle: float) -> tuple[float, ...]:
            """The line, in vehicle time (the sample times the vehicle stamps), so
            that the test process's own scheduling delays do not count as error."""
            t = max(0.0, t_vehicle - tv[1]) if tv[1] is not None else 0.0
            return (p0[0] + v[0] * t, p0[1], p0[2])

        def send_sp(t: float) -> None:
            c.mav.set_position_target_local_ned_send(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, MASK_POS_VEL, *sp_at(t), *v, 0, 0, 0, 0, 0
            )

        c.mav.set_position_target_local_ned_send(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, MASK_POS_VEL, *p0, 0, 0, 0, 0, 0, 0, 0, 0
        )
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert c.command_long(M.MAV_CMD_DO_SET_MODE, base, 6, 0).result == 0
        flooder = subprocess.Popen(
            [sys.executable, "-m", "tools.flood_mavlink", "--port", str(sim.bind_port),
             "--rate", str(RATE), "--seconds", str(FLOOD_S), "--mix", mix],
            cwd=REPO, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        t0 = time.monotonic()
        tv[1] = tv[0]
        errs, ack_lat, hb_t = [], [], [t0]
        pending = None
        next_probe, next_sp = t0 + 0.25, t0
        while time.monotonic() - t0 < FLOOD_S + 0.5:
            now = time.monotonic()
            if now >= next_sp:  # 50 Hz setpoints, 5 ms receive polls (ACK latency)
                send_sp(tv[0])
                next_sp = now + 0.02
            if pending is None and now >= next_probe:
                c.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
                pending, next_probe = now, now + 0.25
            select.select([c.conn.port], [], [], 0.005)  # wake on arrival (ACK latency)
            while (m := c.conn.recv_match(blocking=False)) is not None:
                mt = m.get_type()
                if mt == "LOCAL_POSITION_NED":
                    tv[0] = max(tv[0], m.time_boot_ms * 1e-3)
                    if tv[0] - tv[1] > 1.0:  # after the start transient
                        errs.append(math.dist((m.x, m.y, m.z), sp_at(m.time_boot_ms * 1e-3)))
                elif mt == "COMMAND_ACK" and m.command == 512 and m.target_system == 255:
                    if pending is not None:
                        ack_lat.append(time.monotonic() - pending)
                        pending = None
                elif mt == "HEARTBEAT" and m.get_srcSystem() == 1:
                    hb_t.append(time.monotonic())
        flood = json.loads(flooder.communicate(timeout=10)[0])
        assert sim.stop() == 0
    finally:
        c.close()
        sim.stop()
        if flooder is not None and flooder.poll() is None:
            flooder.kill()
    st = json.loads(sim.stats_line.split("sim_bridge: stats ", 1)[1])
    hb_gap = max(b - a for a, b in zip(hb_t, hb_t[1:], strict=False))
    ack_lat.sort()
    print(
        f"\n{mix} flood: {flood}\nvehicle rx_datagrams {st['link']['rx_datagrams']} (shed "
        f"{st['link']['rx_shed']}, rate-limited {st['link']['rx_rate_limited']}), refused "
        f"setpoints {st['ownership']['setpoints_refused']}, lateness p50/p99/max "
        f"{st['lateness_p50_ms']:.3f}/{st['lateness_p99_ms']:.3f}/{st['lateness_max_ms']:.3f}"
        f" ms, overruns {st['overruns']}/{st['physics_steps']}\nowner ACK latency "
        f"p50/max {ack_lat[len(ack_lat) // 2] * 1e3:.1f}/{ack_lat[-1] * 1e3:.1f} ms "
        f"({len(ack_lat)} probes), tracking error max {max(errs):.3f} m, heartbeat gap "
        f"max {hb_gap:.2f} s"
    )
    assert flood["sent"] >= 0.9 * RATE * FLOOD_S  # the flood really happened
    assert st["link"]["rx_datagrams"] >= 0.9 * flood["sent"]  # and reached the vehicle
    handled = st["link"]["rx_datagrams"] - st["link"]["rx_shed"]
    assert st["link"]["rx_shed"] < 0.5 * st["link"]["rx_datagrams"]
    if mix == "setpoints":
        # every flood datagram was refused (4 of 5 are setpoints) or ignored, or shed
        # by the receive budget when the machine was too busy (counted; most were not)
        assert st["ownership"]["setpoints_refused"] >= 0.75 * handled
    else:  # at most 500/s of the flooder's requests answered, the rest dropped unparsed
        assert st["link"]["rx_rate_limited"] >= 0.8 * flood["sent"]
        # parsed: the flooder's <= 500/s (+ a one-second bucket) and the owner's ~60/s
        assert st["codec"]["rx_messages"] <= 500 * (FLOOD_S + 1) + 1000
    assert st["setpoints"]["accepted"] < 1000  # only the owner's 50 Hz
    assert len(ack_lat) >= 15  # the owner's probes were answered throughout
    assert max(errs) < 0.3
    assert hb_gap < 1.5
