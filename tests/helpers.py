"""Shared test helpers: free ports, a sim_bridge process, a pymavlink client."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from pymavlink import mavutil  # noqa: E402

from tools.bench_procs import stop_vehicle  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


def free_udp_port() -> int:
    """A UDP port nobody listens on now (bind port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port() -> int:
    """A TCP port nobody listens on now (bind port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SimBridge:
    """``sim_bridge`` as a real process on free ports; stop() asserts exit code 0."""

    def __init__(self, *extra: str, api_port: int | None = None) -> None:
        self.api_port = api_port or free_udp_port()
        self.bind_port = free_udp_port()
        while self.bind_port == self.api_port:
            self.bind_port = free_udp_port()
        cmd = [
            sys.executable, "-m", "sim_bridge.cli", "--udp", str(self.api_port),
            "--bind-port", str(self.bind_port), "--gcs-port", "0", *extra,
        ]  # fmt: skip
        self.proc = subprocess.Popen(
            cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.banner = self.proc.stdout.readline()
        if not self.banner:
            err = self.proc.stderr.read()
            raise RuntimeError(f"sim_bridge did not start: {err}")
        self.stats_line = ""

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig: int = 2) -> int:
        rc, self.stats_line = stop_vehicle(self.proc, sig=sig)
        return rc


def _wanted(m, types: str | list[str] | None) -> bool:  # noqa: ANN001
    if types is None:
        return True
    return m.get_type() == types if isinstance(types, str) else m.get_type() in types


class Client:
    """A pymavlink GCS-like client (sysid 255, compid 190) on the API port."""

    def __init__(self, port: int, sysid: int = 255, compid: int = 190) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=sysid, source_component=compid
        )
        self.mav = self.conn.mav
        self.history: list = []  # every message recv()/collect() has seen

    def seen(self, msg_type: str, cond=None) -> list:  # noqa: ANN001
        return [m for m in self.history if m.get_type() == msg_type and (cond is None or cond(m))]

    def recv(self, types: str | list[str] | None = None, timeout: float = 3.0, cond=None):  # noqa: ANN001, ANN201
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            self.history.append(m)
            if _wanted(m, types) and (cond is None or cond(m)):
                return m
        return None

    def wait_for(self, msg_type: str, timeout: float = 2.0, cond=None):  # noqa: ANN001, ANN201
        """Like recv, but a matching message seen since the last drain() also counts."""
        old = self.seen(msg_type, cond)
        return old[0] if old else self.recv(msg_type, timeout, cond)

    def drain(self) -> None:
        """Discard everything received so far (pymavlink queues old messages)."""
        while self.conn.recv_match(blocking=False) is not None:
            pass
        self.history.clear()

    def param(self, name: str, timeout: float = 2.0):  # noqa: ANN201
        self.mav.param_request_read_send(1, 1, name.encode(), -1)
        return self.recv("PARAM_VALUE", timeout, lambda m: m.param_id == name)

    def collect(self, seconds: float, types: str | list[str] | None = None) -> list:
        out = []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            m = self.conn.recv_match(blocking=True, timeout=0.02)
            if m is None:
                continue
            self.history.append(m)
            if _wanted(m, types):
                out.append(m)
        return out

    def wait_heartbeat(self, timeout: float = 5.0):  # noqa: ANN201
        return self.recv("HEARTBEAT", timeout, lambda m: m.get_srcSystem() == 1)

    def command_long(self, command: int, *params: float, target=(1, 1), timeout: float = 2.0):  # noqa: ANN001, ANN201
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(target[0], target[1], command, 0, *p)
        return self.recv("COMMAND_ACK", timeout, lambda m: m.command == command)

    def close(self) -> None:
        self.conn.close()
