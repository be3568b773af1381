"""MAVProxy as the GCS of sim_bridge, driven as a user would drive it.

Starts ``sim_bridge`` (API port, GCS port) and ``mavproxy.py --master
udpin:127.0.0.1:GCS`` (no GUI modules: MAVProxy's default module list), types
MAVProxy commands into its stdin and reads its console output line by line, each
line stamped on arrival. The session: connect, parameter download, ``link``
(sequence-number loss), PX4 mode names, ``param set``, ``arm throttle``, ``takeoff``,
land, ``disarm``; then, optionally, the real ``offboard`` process flies a short
scenario on the API port (``--vehicle external``) while MAVProxy watches and asks
for LOCAL_POSITION_NED at 10 Hz on its own link. MAVProxy's own telemetry log
(mav.tlog) tells which messages reached the GCS and when.

MAVProxy 1.8.75's ``mode NAME`` (and a bare mode name) fails on PX4 with "required
argument is not a float": its mode module passes pymavlink's PX4 mode tuple (base
mode, main mode, sub mode) as the single ``mode`` argument of
``mavfile.set_mode``, which sends it as param1 of DO_SET_MODE. The session uses the
workaround ``long DO_SET_MODE 1 MAIN SUB`` (docs/sim_bridge.md).

``python -m tools.mavproxy_gcs [--offboard]`` runs it and prints the figures (JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from tools.bench_procs import stop_vehicle

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("MAVLINK20", "1")

# PX4 custom modes as DO_SET_MODE params (base CUSTOM_MODE_ENABLED, main, sub)
PX4_MODE_PARAMS = {
    "LOITER": (1, 4, 3), "TAKEOFF": (1, 4, 2), "LAND": (1, 4, 6), "OFFBOARD": (1, 6, 0),
}  # fmt: skip
LINK_RE = re.compile(r"link \d+ OK \((\d+) packets.*?(\d+) lost, ([\d.]+)% loss")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def reserve_udp_port() -> socket.socket:
    """A socket bound to a free loopback port, held until the real user of the port
    starts (on a busy machine a port found free may be taken a minute later)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def mavproxy_executable() -> str:
    """``mavproxy.py`` next to this Python, else on PATH."""
    here = Path(sys.executable).with_name("mavproxy.py")
    found = str(here) if here.exists() else shutil.which("mavproxy.py")
    if found is None:
        raise FileNotFoundError("mavproxy.py not found (pip install MAVProxy)")
    return found


class Console:
    """A process whose stdout lines are read by a thread and stamped on arrival."""

    def __init__(self, cmd: list[str], cwd: Path, log: Path) -> None:
        self.log = open(log, "w")  # noqa: SIM115 - closed in close()
        self.proc = subprocess.Popen(
            cmd, cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, bufsize=1,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},  # lines as they are printed
        )  # fmt: skip
        self.lines: list[tuple[float, str]] = []
        self._q: queue.Queue[tuple[float, str] | None] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._seen = 0  # lines already matched by expect()

    def _read(self) -> None:
        for line in self.proc.stdout:
            item = (time.monotonic(), line.rstrip("\n"))
            self.log.write(f"{item[0]:.3f} {item[1]}\n")
            self._q.put(item)
        self._q.put(None)

    def send(self, command: str) -> float:
        self.log.write(f"{time.monotonic():.3f} >>> {command}\n")
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return time.monotonic()

    def expect(self, pattern: str, timeout_s: float) -> tuple[float, re.Match]:
        """The first line (after those already matched) that matches ``pattern``."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while True:
            while self._seen < len(self.lines):
                t, line = self.lines[self._seen]
                self._seen += 1
                m = rx.search(line)
                if m:
                    return t, m
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"MAVProxy never printed /{pattern}/ in {timeout_s} s")
            try:
                item = self._q.get(timeout=min(left, 0.1))
            except queue.Empty:
                continue
            if item is None:
                if self._seen >= len(self.lines):
                    raise EOFError(f"MAVProxy exited before printing /{pattern}/")
                continue
            self.lines.append(item)

    def text(self) -> str:
        while True:
            try:
                item = self._q.get_nowait()
            except queue.Empty:
                break
            if item is not None:
                self.lines.append(item)
        return "\n".join(line for _, line in self.lines)

    def close(self, timeout_s: float = 10.0) -> int:
        """End the process: EOF on its stdin first (MAVProxy 1.8.75's input_loop sets
        its stop event on EOFError, unloads its modules and exits with code 1; SIGTERM
        alone sets the event but the loop stays blocked reading stdin), then SIGKILL
        after ``timeout_s``."""
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()
            except OSError:  # a broken pipe: it is exiting anyway
                pass
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(2.0)
        self.log.close()
        return self.proc.returncode


def _set_mode(gcs: Console, name: str) -> None:
    base, main, sub = PX4_MODE_PARAMS[name]
    gcs.send(f"long DO_SET_MODE {base} {main} {sub}")
    gcs.expect(r"DO_SET_MODE: ACCEPTED", 5.0)
    gcs.expect(rf"Mode {name}\b", 5.0)


def _link_figures(gcs: Console) -> dict:
    gcs.send("link")
    _t, m = gcs.expect(LINK_RE.pattern, 5.0)
    return {"packets": int(m.group(1)), "lost": int(m.group(2)), "loss_pct": float(m.group(3))}


def tlog_rates(tlog: Path, names: tuple[str, ...], mode: int) -> dict:
    """Messages per second of ``names`` from the vehicle in MAVProxy's tlog while
    the vehicle's HEARTBEAT showed custom_mode ``mode`` (by the tlog's stamps)."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    counts = dict.fromkeys(names, 0)
    t_in = t_out = None
    while (m := log.recv_match()) is not None:
        if m.get_srcSystem() != 1:
            continue
        if m.get_type() == "HEARTBEAT":
            if m.custom_mode == mode and t_in is None:
                t_in = m._timestamp
            elif m.custom_mode != mode and t_in is not None and t_out is None:
                t_out = m._timestamp
        elif t_in is not None and t_out is None and m.get_type() in counts:
            counts[m.get_type()] += 1
    if t_in is None or t_out is None or t_out <= t_in:
        return {"seconds": 0.0, **dict.fromkeys(names, 0.0)}
    span = t_out - t_in
    return {"seconds": span, **{k: v / span for k, v in counts.items()}}


def run_session(workdir: Path, offboard: bool = True, connect_only: bool = False) -> dict:
    """The whole session (``connect_only``: up to the first loss figure); returns its
    figures and raises on any step that fails."""
    workdir.mkdir(parents=True, exist_ok=True)
    api_reserved = reserve_udp_port()  # the API port, until offboard binds it
    api = api_reserved.getsockname()[1]
    gcs_port, bind = free_udp_port(), free_udp_port()
    sim = subprocess.Popen(
        [sys.executable, "-m", "sim_bridge.cli", "--udp", str(api), "--gcs-port", str(gcs_port),
         "--bind-port", str(bind), "--log", str(workdir / "vehicle")],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    state = workdir / "mavproxy"
    gcs = Console(
        [mavproxy_executable(), "--master", f"udpin:127.0.0.1:{gcs_port}",
         "--state-basedir", str(state)],
        workdir, workdir / "mavproxy_console.log",
    )  # fmt: skip
    out: dict = {"ports": {"api": api, "gcs": gcs_port, "vehicle": bind}}
    try:
        t_online, _ = gcs.expect(r"online system 1", 30.0)
        _t, m = gcs.expect(r"Mode (\w+)", 10.0)
        out["mode_shown"] = m.group(1)
        t_params, m = gcs.expect(r"Received (\d+) parameters", 20.0)
        out["params"] = {"count": int(m.group(1)), "fetch_s": t_params - t_online}
        time.sleep(2.0)  # a few seconds of streams before the loss figure
        out["link_before"] = _link_figures(gcs)
        if connect_only:
            return out
        gcs.send("param set MIS_TAKEOFF_ALT 3.0")
        gcs.send("param set COM_DISARM_LAND 0")  # disarm by hand after landing
        for _ in range(10):  # MAVProxy's cache takes the vehicle's PARAM_VALUE answer
            time.sleep(0.5)
            gcs.send("param show MIS_TAKEOFF_ALT")
            _t, m = gcs.expect(r"MIS_TAKEOFF_ALT\s+([\d.]+)", 5.0)
            if float(m.group(1)) == 3.0:
                break
        out["param_set_seen"] = float(m.group(1))
        gcs.send("arm throttle")
        gcs.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", 5.0)
        gcs.expect(r"^ARMED", 5.0)
        gcs.send("takeoff 5")  # MAVProxy sends p7 = 5: PX4 reads it as AMSL, clamps
        gcs.expect(r"NAV_TAKEOFF: ACCEPTED", 5.0)
        _t, m = gcs.expect(r"Using minimum takeoff altitude: ([\d.]+) m", 5.0)
        out["takeoff_min_alt_text"] = m.group(0)
        gcs.expect(r"Mode TAKEOFF", 5.0)
        gcs.expect(r"Mode LOITER", 15.0)  # takeoff done -> Hold
        _set_mode(gcs, "LAND")
        refused = 0
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:  # disarm: refused in the air, then accepted
            gcs.send("disarm")
            _t, m = gcs.expect(r"COMPONENT_ARM_DISARM: (\w+)", 5.0)
            if m.group(1) == "ACCEPTED":
                break
            refused += 1
            time.sleep(1.0)
        gcs.expect(r"^DISARMED", 5.0)
        out["disarm_refused_in_air"] = refused
        _set_mode(gcs, "LOITER")  # Hold: the mode offboard arms in
        if offboard:
            api_reserved.close()
            out["offboard"] = _offboard_flight(gcs, api, workdir)
        out["link_after"] = _link_figures(gcs)
    finally:
        api_reserved.close()
        out["mavproxy_rc"] = gcs.close()
        console = gcs.text()
        out["sim_rc"], out["sim_stderr_tail"] = stop_vehicle(sim, tail_chars=2000)
        out["ftp_timeouts"] = console.count("FTP: request timed out")
        out["mode_name_errors"] = console.count("required argument is not a float")
    tlog = state / "mav.tlog"
    if offboard and tlog.exists():
        names = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD")
        out["gcs_rates_in_offboard_hz"] = tlog_rates(tlog, names, 0x00060000)
    return out


def start_offboard(api: int, workdir: Path) -> subprocess.Popen:
    """The real offboard process flying a 6 s helix on the API port (external
    vehicle, attitude setpoints at 100 Hz: the lightest load on a shared machine),
    its scenario, config and logs in ``workdir``."""
    import yaml

    scen = yaml.safe_load((REPO / "configs/scenario/paper_helix.yaml").read_text())
    scen["duration_s"] = 6.0
    scen_path = workdir / "scenario_6s.yaml"
    scen_path.write_text(yaml.safe_dump(scen))
    # offboard's own staleness bounds relaxed for a shared 2-core machine (what is
    # tested here is the GCS's link, not offboard's timing: tests/integration/
    # test_offboard_realtime.py holds that)
    ocfg = yaml.safe_load((REPO / "configs/offboard/default.yaml").read_text())
    ocfg["session"]["link_timeout_s"], ocfg["session"]["stale_abort_s"] = 2.0, 1.5
    cfg_path = workdir / "offboard.yaml"
    cfg_path.write_text(yaml.safe_dump(ocfg))
    return subprocess.Popen(
        [sys.executable, "-m", "offboard", "--config", str(cfg_path), "--vehicle", "external",
         "--udp", str(api), "--output", "attitude", "--rate-hz", "100",
         "--scenario", str(scen_path), "--log-dir", str(workdir / "offboard"), "--no-figures"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _offboard_flight(gcs: Console, api: int, workdir: Path) -> dict:
    """offboard flies (:func:`start_offboard`); MAVProxy asks for LOCAL_POSITION_NED
    at 10 Hz on its link during OFFBOARD."""
    proc = start_offboard(api, workdir)
    try:
        gcs.expect(r"Mode OFFBOARD", 60.0)
        gcs.send("long SET_MESSAGE_INTERVAL 32 100000")  # LOCAL_POSITION_NED 10 Hz, GCS link
        _t, m = gcs.expect(r"SET_MESSAGE_INTERVAL: (\w+)", 5.0)
        result = m.group(1)
        _stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return {"rc": proc.returncode, "gcs_interval_ack": result, "stderr_tail": stderr[-1500:]}


def markdown(res: dict, label: str) -> str:
    """The figures as one Markdown line between ``mavproxy-gcs-LABEL`` markers."""
    p, lb = res["params"], res["link_before"]
    line = (
        f"{res['date_utc']}, {label}: MAVProxy 1.8.75 received {p['count']} parameters "
        f"{p['fetch_s']:.1f} s after it saw the vehicle ({res['ftp_timeouts']} FTP timeouts "
        f"printed); `link` after ~2 s: {lb['packets']} packets, {lb['lost']} lost, "
        f"{lb['loss_pct']:.1f} % loss"
    )
    if "link_after" in res:
        la = res["link_after"]
        line += f"; after the whole session: {la['packets']} packets, {la['lost']} lost"
    if "gcs_rates_in_offboard_hz" in res:
        g = res["gcs_rates_in_offboard_hz"]
        line += (
            f"; offboard exit code {res['offboard']['rc']}, GCS stream request "
            f"{res['offboard']['gcs_interval_ack']}"
            f"; received by the GCS while offboard flew ({g['seconds']:.1f} s): ATTITUDE "
            f"{g['ATTITUDE']:.1f} Hz, GLOBAL_POSITION_INT {g['GLOBAL_POSITION_INT']:.1f} Hz, "
            f"LOCAL_POSITION_NED {g['LOCAL_POSITION_NED']:.1f} Hz (10 Hz requested), "
            f"VFR_HUD {g['VFR_HUD']:.1f} Hz"
        )
    return f"<!-- mavproxy-gcs-{label}: begin (tools/mavproxy_gcs.py) -->\n{line}.\n" + (
        f"<!-- mavproxy-gcs-{label}: end -->"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/mavproxy_gcs", help="work folder")
    ap.add_argument("--offboard", action="store_true", help="also fly offboard on the API port")
    ap.add_argument("--connect-only", action="store_true", help="connect, parameters, loss")
    ap.add_argument("--doc", metavar="FILE", help="write the figures into this Markdown file")
    ap.add_argument("--label", default="after", help="which block of --doc (before/after)")
    args = ap.parse_args(argv)
    res = run_session(Path(args.out), offboard=args.offboard, connect_only=args.connect_only)
    res["date_utc"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(json.dumps(res, indent=2, default=str))
    if args.doc:
        begin = f"<!-- mavproxy-gcs-{args.label}: begin (tools/mavproxy_gcs.py) -->"
        end = f"<!-- mavproxy-gcs-{args.label}: end -->"
        doc = Path(args.doc)
        text = doc.read_text()
        if begin not in text or end not in text:
            print(f"mavproxy_gcs: {doc} has no {begin} ... {end} block", file=sys.stderr)
            return 2
        head, rest = text.split(begin, 1)
        doc.write_text(head + markdown(res, args.label) + rest.split(end, 1)[1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
