"""sim_bridge measurements for tools/bench.py (section ``vehicle``): real-time
CPU share and physics lateness with ODOMETRY at 250 Hz, and the lockstep
real-time factor with a minimal 250 Hz client.

Targets (issue 3): <= 40 % of one core, lateness p99 <= 1 ms on an idle machine,
lockstep >= 10x real time. Run through ``python -m tools.bench --only vehicle``.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from offboard.vehicle_process import LOCKSTEP_SPIN_S  # noqa: E402
from tools.lockstep_client import LockstepClient  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
M = mavlink
HOVER_THRUST = 2.25 * 9.81 / 64.8
STREAMS_OFF = (0, 1, 24, 30, 31, 32, 33, 105, 111, 141, 147, 242, 245)  # all but 331 and 375


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(api_port: int, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "sim_bridge.cli", "--udp", str(api_port), "--gcs-port", "0",
           "--bind-port", str(_free_port()), *extra]  # fmt: skip
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    p.stdout.readline()
    return p


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stop(p: subprocess.Popen) -> dict:
    p.send_signal(signal.SIGINT)
    _out, err = p.communicate(timeout=10)
    line = [ln for ln in err.splitlines() if ln.startswith("sim_bridge: stats ")][-1]
    return json.loads(line.split("sim_bridge: stats ", 1)[1])


def bench_realtime(seconds: float) -> dict:
    port = _free_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.01)
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    p = _start(port)
    data, peer = sock.recvfrom(65535)
    sock.sendto(M.MAVLink_command_long_message(1, 1, 511, 0, 331, 4000, 0, 0, 0, 0, 0)
                .pack(mav), peer)  # fmt: skip  # ODOMETRY at 250 Hz
    n_odo = 0
    end = time.monotonic() + 1.0  # settle, then count only what arrives in the window
    while time.monotonic() < end:
        try:
            sock.recvfrom(65535)
        except TimeoutError:
            pass
    cpu0, wall0 = _cpu_s(p.pid), time.monotonic()
    while time.monotonic() - wall0 < seconds:
        try:
            data, _ = sock.recvfrom(65535)
        except TimeoutError:
            continue
        n_odo += sum(m.get_type() == "ODOMETRY" for m in mav.parse_buffer(data) or [])
    cpu1, wall1 = _cpu_s(p.pid), time.monotonic()
    stats = _stop(p)
    sock.close()
    return {
        "cpu_share_of_one_core": round((cpu1 - cpu0) / (wall1 - wall0), 3),
        "odometry_rate_hz": round(n_odo / (wall1 - wall0), 1),
        "physics_lateness_p50_ms": round(stats["lateness_p50_ms"], 3),
        "physics_lateness_p99_ms": round(stats["lateness_p99_ms"], 3),
        "physics_lateness_max_ms": round(stats["lateness_max_ms"], 3),
        "overruns": stats["overruns"],
        "physics_steps": stats["physics_steps"],
    }


def bench_lockstep(steps: int, only_odometry: bool, separate_cpus: bool = True) -> dict:
    """``only_odometry``: the client first turns off the streams it does not use
    (SET_MESSAGE_INTERVAL -1), as a controller that needs only the state would.
    ``separate_cpus`` (>= 2 CPUs): the vehicle and the client on CPUs of their own,
    both polling 0.5 ms for the other's message before sleeping (the vehicle:
    --lockstep-spin-s), as offboard runs its bundled vehicle."""
    port = _free_port()
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pin = separate_cpus and len(cpus) >= 2
    client = LockstepClient(
        port,
        decode_ids=frozenset({M.MAVLINK_MSG_ID_ODOMETRY, M.MAVLINK_MSG_ID_COMMAND_ACK}),
        spin_s=LOCKSTEP_SPIN_S if pin else 0.0,
    )
    spin = ["--lockstep-spin-s", repr(LOCKSTEP_SPIN_S)] if pin else []
    p = _start(port, "--lockstep", "--start", "hover", *spin)
    if pin:
        os.sched_setaffinity(p.pid, {cpus[-1]})
        os.sched_setaffinity(0, {cpus[0]})
    q = [1.0, 0.0, 0.0, 0.0]
    odom = client.wait_odometry()
    if only_odometry:
        for msg_id in STREAMS_OFF:
            client.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1)
    t0 = time.monotonic()
    for _ in range(steps):
        client.attitude_target(odom, q, HOVER_THRUST)
        odom = client.wait_odometry()
    wall = time.monotonic() - t0
    sim_s = odom.time_usec * 1e-6
    client.close()
    stats = _stop(p)
    if pin:
        os.sched_setaffinity(0, set(cpus))
    return {
        "separate_cpus": pin,
        "vehicle_wait_s": stats["lockstep_wait_s"],
        "vehicle_integrate_s": stats["lockstep_integrate_s"],
        "other_streams": "off" if only_odometry else "default rates",
        "lockstep_steps": steps,
        "sim_time_s": sim_s,
        "wall_time_s": round(wall, 3),
        "real_time_factor": round(sim_s / wall, 2),
        "exchanges_per_s": round(steps / wall, 1),
    }
