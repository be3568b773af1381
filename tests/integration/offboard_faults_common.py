"""Shared pieces of the offboard fault / nothing-lost process tests: an
external real-time sim_bridge airborne in OFFBOARD (optionally behind a
link-cutting proxy), offboard as a process, and readers for its logs."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import yaml
from pymavlink import mavutil

from tests.helpers import REPO, free_udp_port
from tests.integration.offboard_run import Result, offboard_cmd, sim_config_with
from tests.integration.udp_proxy import UdpProxy

os.environ["MAVLINK20"] = "1"


def offboard_config(tmp_path: Path, name: str = "offboard.yaml", **sections: dict) -> Path:
    """configs/offboard/default.yaml with some keys replaced ({section: {key: v}})."""
    data = yaml.safe_load((REPO / "configs/offboard/default.yaml").read_text())
    for sec, kv in sections.items():
        if isinstance(kv, dict):
            data[sec].update(kv)
        else:
            data[sec] = kv
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


class Vehicle:
    """sim_bridge in real time, airborne in OFFBOARD, sending to ``api_port``;
    restartable on the same ports."""

    def __init__(self, tmp_path: Path, api_port: int, *extra: str) -> None:
        self.cfg = sim_config_with(tmp_path, start_mode="offboard")
        self.api_port = api_port
        self.bind_port = free_udp_port()
        while self.bind_port == api_port:
            self.bind_port = free_udp_port()
        self.extra = extra
        self.proc: subprocess.Popen | None = None
        self.start()

    def start(self) -> None:
        cmd = [
            sys.executable, "-m", "sim_bridge.cli", "--config", str(self.cfg), "--start", "hover",
            "--udp", str(self.api_port), "--bind-port", str(self.bind_port), "--gcs-port", "0",
            *self.extra,
        ]  # fmt: skip
        self.proc = subprocess.Popen(
            cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        if not self.proc.stdout.readline():
            raise RuntimeError(f"sim_bridge did not start: {self.proc.stderr.read()}")

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


class Flight:
    """offboard --vehicle external against a :class:`Vehicle` (through a
    :class:`UdpProxy` when ``proxy``)."""

    def __init__(
        self, tmp_path: Path, scenario: Path, *args: str, proxy: bool = False, vehicle_args=()
    ) -> None:
        self.port = free_udp_port()
        self.proxy = None
        api = self.port
        self.log_dir = tmp_path / "runs"
        self.cmd = offboard_cmd(
            "--vehicle", "external", "--no-figures", "--scenario", str(scenario), *args,
            port=self.port, log_dir=self.log_dir,
        )  # fmt: skip
        if proxy:  # its vehicle address is set once the vehicle has its port
            self.proxy = UdpProxy(self.port, 0)
            api = self.proxy.port
        # offboard first (it waits for a heartbeat), then the vehicle: offboard finds
        # it armed in OFFBOARD and flies from the first state (no takeoff, and the
        # vehicle never waits long enough without setpoints to fail safe)
        self.proc = subprocess.Popen(
            self.cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        wait_for_event(self.log_dir, "waiting for an autopilot heartbeat", 30)  # bound
        # the vehicle hovers at the scenario's start (and applies its disturbances)
        self.vehicle = Vehicle(tmp_path, api, "--scenario", str(scenario), *vehicle_args)
        if self.proxy is not None:
            self.proxy.vehicle = ("127.0.0.1", self.vehicle.bind_port)

    def wait(self, timeout: float = 30.0) -> Result:
        try:
            out, err = self.proc.communicate(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                out, err = self.proc.communicate()
        return Result(subprocess.CompletedProcess(self.cmd, self.proc.returncode, out, err),
                      self.log_dir)  # fmt: skip

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
        self.vehicle.kill()
        if self.proxy is not None:
            self.proxy.close()


def read_tlog(path: Path) -> list:
    """Every message of a .tlog (pymavlink); each has ``_timestamp`` (unix s)."""
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while True:
        m = conn.recv_match()
        if m is None:
            break
        if m.get_type() != "BAD_DATA":
            out.append(m)
    conn.close()
    return out


def event_time(events: str, needle: str) -> float:
    """Monotonic time of the first events.log line containing ``needle``."""
    for line in events.splitlines():
        if needle in line:
            return float(line.split()[0])
    raise AssertionError(f"{needle!r} not in events.log:\n{events}")


def wait_for_event(log_dir: Path, needle: str, timeout: float) -> Path:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        for d in log_dir.glob("*/events.log"):
            if needle in d.read_text():
                return d.parent
        time.sleep(0.02)
    raise TimeoutError(f"no {needle!r} within {timeout} s")
