"""sim_bridge measurements for tools/bench.py (section ``vehicle``): real-time
CPU share and physics lateness with ODOMETRY at 250 Hz while the vehicle sits
disarmed on the ground (the vehicle's CPU share while it flies is measured by the
``offboard`` section), and the lockstep real-time factor with a minimal 250 Hz
client. Run through ``python -m tools.bench --only vehicle``.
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

from offboard.vehicle_process import LOCKSTEP_SPIN_S, process_cpu_s  # noqa: E402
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


def _stop(p: subprocess.Popen) -> dict:
    """SIGINT, then the statistics the vehicle prints as it stops."""
    p.send_signal(signal.SIGINT)
    _out, err = p.communicate(timeout=10)
    line = [ln for ln in err.splitlines() if ln.startswith("sim_bridge: stats ")][-1]
    return json.loads(line.split("sim_bridge: stats ", 1)[1])


def _kill(p: subprocess.Popen) -> None:
    """After a failure: the vehicle never outlives the measurement."""
    if p.poll() is None:
        p.kill()
        p.communicate()


def bench_realtime(seconds: float) -> dict:
    """The vehicle on the ground, disarmed, streaming at its default rates with
    ODOMETRY raised to 250 Hz, for ``seconds`` after one second of settling."""
    port = _free_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(10.0)  # the first datagram: the vehicle may start slowly under load
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    p = _start(port)
    try:
        data, peer = sock.recvfrom(65535)
        sock.settimeout(0.01)
        sock.sendto(M.MAVLink_command_long_message(1, 1, 511, 0, 331, 4000, 0, 0, 0, 0, 0)
                    .pack(mav), peer)  # fmt: skip  # ODOMETRY at 250 Hz
        n_odo = 0
        end = time.monotonic() + 1.0  # settle, then count only what arrives in the window
        while time.monotonic() < end:
            try:
                sock.recvfrom(65535)
            except TimeoutError:
                pass
        cpu0, wall0 = process_cpu_s(p.pid), time.monotonic()
        while time.monotonic() - wall0 < seconds:
            try:
                data, _ = sock.recvfrom(65535)
            except TimeoutError:
                continue
            n_odo += sum(m.get_type() == "ODOMETRY" for m in mav.parse_buffer(data) or [])
        cpu1, wall1 = process_cpu_s(p.pid), time.monotonic()
        stats = _stop(p)
    finally:
        _kill(p)
        sock.close()
    return {
        "cpu_share_pct": 100 * (cpu1 - cpu0) / (wall1 - wall0),
        "odometry_rate_hz": round(n_odo / (wall1 - wall0), 1),
        "physics_lateness_ms": {
            "p50": stats["lateness_p50_ms"],
            "p99": stats["lateness_p99_ms"],
            "max": stats["lateness_max_ms"],
        },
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
    try:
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
        stats = _stop(p)
    finally:
        client.close()
        _kill(p)
        if pin:
            os.sched_setaffinity(0, set(cpus))
    return {
        "separate_cpus": pin,
        "other_streams": "off" if only_odometry else "default rates",
        "lockstep_steps": steps,
        "sim_time_s": sim_s,
        "wall_time_s": wall,
        "real_time_factor": sim_s / wall,
        "period_us": 1e6 * wall / steps,
        "vehicle_integrate_us_per_period": 1e6
        * stats["lockstep_integrate_s"]
        / stats["lockstep_steps"],
        "vehicle_wait_us_per_period": 1e6 * stats["lockstep_wait_s"] / stats["lockstep_steps"],
    }
