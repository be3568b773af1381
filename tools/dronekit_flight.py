"""One flight with DroneKit (dronekit2 3.0.0, the maintained fork of DroneKit-Python
on PyPI, ArduPilot's client library) against sim_bridge's ArduCopter persona.

DroneKit talks to ArduCopter only: ``connect(wait_ready=True)`` waits for the
parameter download and the attributes it fills from ArduPilot's streams (it asks
for them with REQUEST_DATA_STREAM), ``vehicle.mode = VehicleMode("GUIDED")`` sends
SET_MODE with ArduCopter's number, ``vehicle.armed = True`` arms, and
``simple_takeoff(alt)`` sends NAV_TAKEOFF with a relative altitude. The flight:
GUIDED, arm, take off to 3 m, a SET_POSITION_TARGET_LOCAL_NED 2 m north, LAND
(ArduCopter disarms on touchdown).

``python -m tools.dronekit_flight`` prints the figures (JSON).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from tools.bench_procs import stop_vehicle
from tools.mavproxy_gcs import REPO, free_udp_port


def _wait(cond, timeout_s: float, what: str) -> float:  # noqa: ANN001
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout_s:
            raise TimeoutError(f"DroneKit: {what} not within {timeout_s} s")
        time.sleep(0.05)
    return time.monotonic() - t0


def run_flight(workdir: Path) -> dict:
    from dronekit import VehicleMode, connect
    from pymavlink import mavutil

    workdir.mkdir(parents=True, exist_ok=True)
    api, gcs_port, bind = free_udp_port(), free_udp_port(), free_udp_port()
    sim = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.cli", "--persona", "ardupilot", "--udp", str(api),
         "--gcs-port", str(gcs_port), "--bind-port", str(bind), "--log", str(workdir / "vehicle")],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    out: dict = {}
    vehicle = None
    try:
        t0 = time.monotonic()
        vehicle = connect(f"udpin:127.0.0.1:{gcs_port}", wait_ready=True, heartbeat_timeout=30)
        out["connect_ready_s"] = time.monotonic() - t0
        out["params"] = len(vehicle.parameters.keys())
        out["autopilot_version"] = str(vehicle.version)
        out["mode_at_connect"] = vehicle.mode.name
        out["guid_timeout"] = vehicle.parameters["GUID_TIMEOUT"]
        vehicle.mode = VehicleMode("GUIDED")
        out["guided_s"] = _wait(lambda: vehicle.mode.name == "GUIDED", 10, "GUIDED")
        _wait(lambda: vehicle.is_armable, 10, "is_armable")
        vehicle.armed = True
        out["armed_s"] = _wait(lambda: vehicle.armed, 10, "armed")
        vehicle.simple_takeoff(3.0)
        out["takeoff_s"] = _wait(
            lambda: vehicle.location.global_relative_frame.alt >= 2.85, 20, "3 m"
        )
        out["alt_after_takeoff_m"] = vehicle.location.global_relative_frame.alt
        n0 = vehicle.location.local_frame.north or 0.0
        msg = vehicle.message_factory.set_position_target_local_ned_encode(
            0, 0, 0, mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0b0000111111111000,
            n0 + 2.0, 0.0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0,
        )  # fmt: skip
        t_sp = time.monotonic()
        while time.monotonic() - t_sp < 6.0:
            vehicle.send_mavlink(msg)
            time.sleep(0.2)
        out["north_moved_m"] = (vehicle.location.local_frame.north or 0.0) - n0
        out["heading_deg"] = vehicle.heading
        out["ekf_ok"] = vehicle.ekf_ok
        vehicle.mode = VehicleMode("LAND")
        _wait(lambda: vehicle.mode.name == "LAND", 10, "LAND")
        out["landed_disarmed_s"] = _wait(lambda: not vehicle.armed, 30, "disarmed after LAND")
    finally:
        if vehicle is not None:
            vehicle.close()
        out["sim_rc"], out["sim_stderr_tail"] = stop_vehicle(sim, tail_chars=1500)
    return out


def main() -> int:
    res = run_flight(Path("runs/dronekit_flight"))
    print(json.dumps(res, indent=2, default=str))
    return 0 if res.get("sim_rc") == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
