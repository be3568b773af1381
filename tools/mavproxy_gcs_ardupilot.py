"""MAVProxy as the GCS of sim_bridge's ArduCopter persona (``--persona ardupilot``),
driven through its console as a user would (the Console of tools/mavproxy_gcs.py).

ArduPilot is MAVProxy's native autopilot: its mode names come from pymavlink's
ArduCopter table (mode_mapping_acm), ``mode guided`` sends SET_MODE with the
ArduCopter number, ``takeoff N`` sends NAV_TAKEOFF with p7 = N m (relative, as
ArduCopter reads it), ``param set/show`` use ArduPilot's names. The session:
connect (parameter download: MAVProxy tries FTP first), ``set streamrate 4`` once
the vehicle is online (ArduCopter streams nothing until asked), ``param set
GUID_TIMEOUT``, ``mode acro`` (refused: not emulated, the STATUSTEXT shown),
``mode guided``, ``arm throttle``, ``takeoff 3``, ``mode land`` (disarms on
touchdown); then optionally the real offboard process flies a short helix on
the API port through GUIDED while MAVProxy watches.

``python -m tools.mavproxy_gcs_ardupilot [--offboard]`` runs it and prints JSON.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from tools.bench_procs import stop_vehicle
from tools.mavproxy_gcs import (
    REPO,
    Console,
    _link_figures,
    free_udp_port,
    mavproxy_executable,
    reserve_udp_port,
    start_offboard,
)

GCS_STREAM_RATE_HZ = 4  # MAVProxy's default streamrate
TAKEOFF_WAIT_S = 4.0  # from takeoff 3 to mode land


def _alt_from_tlog(tlog: Path) -> float | None:
    """The highest relative altitude (GLOBAL_POSITION_INT) in MAVProxy's tlog before
    the first LAND (9): the height ``takeoff`` reached; None if the GCS saw none."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    top = None
    while (m := log.recv_match(type=["GLOBAL_POSITION_INT", "HEARTBEAT"])) is not None:
        if m.get_type() == "HEARTBEAT":
            if m.get_srcSystem() == 1 and m.custom_mode == 9:
                break
        else:
            alt_m = m.relative_alt / 1000.0
            top = alt_m if top is None else max(top, alt_m)
    return top


def run_session(workdir: Path, offboard: bool = True) -> dict:
    workdir.mkdir(parents=True, exist_ok=True)
    api_reserved = reserve_udp_port()
    api = api_reserved.getsockname()[1]
    gcs_port, bind = free_udp_port(), free_udp_port()
    sim = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.cli", "--persona", "ardupilot", "--udp", str(api),
         "--gcs-port", str(gcs_port), "--bind-port", str(bind), "--log", str(workdir / "vehicle")],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    state = workdir / "mavproxy"
    # --streamrate -1, then "set streamrate 4" once the vehicle is online: ArduCopter
    # streams nothing until asked (SRn_ defaults 0), and MAVProxy 1.8.75 asks
    # (REQUEST_DATA_STREAM ALL) only the vehicles it has already seen, at its main
    # loop's start and then every 15 s (mavproxy.py set_stream_rates, msg_period).
    # Whether sim_bridge's first HEARTBEAT beats MAVProxy's start is a race between
    # two process start-ups: lost, the GCS saw no position until after the landing.
    gcs = Console(
        [mavproxy_executable(), "--master", f"udpin:127.0.0.1:{gcs_port}",
         "--state-basedir", str(state), "--streamrate", "-1"],
        workdir, workdir / "mavproxy_console.log",
    )  # fmt: skip
    out: dict = {"ports": {"api": api, "gcs": gcs_port, "vehicle": bind}}
    try:
        t_online, _ = gcs.expect(r"online system 1", 30.0)
        gcs.send(f"set streamrate {GCS_STREAM_RATE_HZ}")
        _t, m = gcs.expect(r"Mode (\w+)", 10.0)
        out["mode_shown"] = m.group(1)
        t_params, m = gcs.expect(r"Received (\d+) parameters", 30.0)
        out["params"] = {"count": int(m.group(1)), "fetch_s": t_params - t_online}
        time.sleep(1.0)
        out["link_before"] = _link_figures(gcs)
        gcs.send("param set GUID_TIMEOUT 2")
        for _ in range(10):
            time.sleep(0.5)
            gcs.send("param show GUID_TIMEOUT")
            _t, m = gcs.expect(r"GUID_TIMEOUT\s+([\d.]+)", 5.0)
            if float(m.group(1)) == 2.0:
                break
        out["param_set_seen"] = float(m.group(1))
        gcs.send("mode acro")  # ACRO (1): not emulated, refused with a STATUSTEXT
        _t, m = gcs.expect(r"(Mode change to ACRO failed: [\w ]+)", 5.0)
        out["acro_refused_text"] = m.group(1)
        gcs.send("mode guided")
        gcs.expect(r"Mode GUIDED", 5.0)
        gcs.send("arm throttle")
        gcs.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", 5.0)
        gcs.expect(r"^ARMED", 5.0)
        t_to = gcs.send("takeoff 3")  # 3 m above home (ArduCopter: relative)
        gcs.expect(r"NAV_TAKEOFF: ACCEPTED", 5.0)
        # the climb at WPNAV_SPEED_UP peaks ~1.8 s after takeoff (3.3 m, then 2.9 m
        # held: the vehicle's truth.csv, 2026-12-17); the top is read from the tlog
        time.sleep(max(0.0, TAKEOFF_WAIT_S - (time.monotonic() - t_to)))
        gcs.send("mode land")
        gcs.expect(r"Mode LAND", 5.0)
        _t, _m = gcs.expect(r"^DISARMED", 30.0)  # ArduCopter LAND disarms on touchdown
        out["landed_disarmed"] = True
        if offboard:
            api_reserved.close()
            out["offboard"] = _offboard_flight(gcs, api, workdir)
        out["link_after"] = _link_figures(gcs)
    finally:
        api_reserved.close()
        out["mavproxy_rc"] = gcs.close()
        console = gcs.text()
        out["sim_rc"], out["sim_stderr_tail"] = stop_vehicle(sim, tail_chars=2000)
        out["mode_name_errors"] = console.count("required argument is not a float")
        out["unknown_mode"] = console.count("Unknown mode")
    tlog = state / "mav.tlog"
    if tlog.exists():
        out["takeoff_top_alt_m"] = _alt_from_tlog(tlog)
    return out


def _offboard_flight(gcs: Console, api: int, workdir: Path) -> dict:
    """offboard flies a 6 s helix on the API port through GUIDED (attitude, 100 Hz:
    :func:`tools.mavproxy_gcs.start_offboard`)."""
    proc = start_offboard(api, workdir)
    try:
        gcs.expect(r"Mode GUIDED", 60.0)
        gcs.expect(r"^ARMED", 30.0)
        _stdout, stderr = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    summaries = list((workdir / "offboard").glob("*/summary.json"))
    rmse = json.loads(summaries[0].read_text()).get("tracking_rmse_m") if summaries else None
    return {"rc": proc.returncode, "rmse_m": rmse, "stderr_tail": stderr[-1500:]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/mavproxy_gcs_ardupilot", help="work folder")
    ap.add_argument("--offboard", action="store_true", help="also fly offboard on the API port")
    args = ap.parse_args(argv)
    res = run_session(Path(args.out), offboard=args.offboard)
    print(json.dumps(res, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
