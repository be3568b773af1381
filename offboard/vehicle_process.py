"""The bundled software vehicle as a child process (``--vehicle bundled``).

offboard never imports sim_bridge: it starts ``python -m sim_bridge`` with
command-line options (and, when a setting has no option, a derived copy of
the sim_bridge YAML written into the run folder), talks to it over MAVLink
only, and stops it with SIGINT at the end (SIGKILL after a grace period).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import yaml

from offboard.config import OffboardConfig, resolve_path
from quadcore.config import load_yaml

DEFAULT_SIM_CONFIG = "configs/sim_bridge/default.yaml"


def vehicle_command(
    cfg: OffboardConfig, scenario_path: Path, rate_hz: float, run_dir: Path
) -> list[str]:
    b = cfg.bundled
    cmd = [sys.executable, "-m", b.command]
    sim_cfg = resolve_path(b.config or DEFAULT_SIM_CONFIG)
    if b.start_mode is not None:
        data = load_yaml(sim_cfg)
        data.setdefault("fc", {})["start_mode"] = b.start_mode
        derived = run_dir / "sim_bridge_config.yaml"
        derived.write_text(yaml.safe_dump(data, sort_keys=False))
        sim_cfg = derived
    cmd += ["--config", str(sim_cfg)]
    cmd += ["--udp", str(cfg.link.port), "--bind", cfg.link.bind_address]
    cmd += ["--bind-port", str(b.bind_port), "--gcs-port", str(b.gcs_port)]
    cmd += ["--scenario", str(scenario_path), "--vehicle", str(resolve_path(cfg.vehicle_config))]
    if b.start_condition is not None:
        cmd += ["--start", b.start_condition]
    if cfg.lockstep:
        cmd += ["--lockstep", "--lockstep-rate-hz", repr(float(rate_hz))]
    if b.latency_s:
        cmd += ["--latency-s", repr(b.latency_s)]
    if b.jitter_s:
        cmd += ["--jitter-s", repr(b.jitter_s)]
    if b.loss_prob:
        cmd += ["--loss-prob", repr(b.loss_prob)]
    if cfg.link.signing_key_file is not None:  # the vehicle signs and verifies with it too
        cmd += ["--signing-key-file", str(resolve_path(cfg.link.signing_key_file))]
    cmd += ["--log", str(run_dir / "vehicle")]
    return cmd


class VehicleProcess:
    def __init__(self, cmd: list[str], log_path: Path, cwd: Path) -> None:
        self.cmd = cmd
        self.log_path = log_path
        self._log = log_path.open("wb")
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(cwd), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        )
        self.proc = subprocess.Popen(
            cmd, stdout=self._log, stderr=subprocess.STDOUT, cwd=str(cwd), env=env
        )

    def exited(self) -> int | None:
        return self.proc.poll()

    def log_tail(self, n: int = 15) -> str:
        try:
            self._log.flush()
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(lines[-n:])

    def stop(self, timeout_s: float = 5.0) -> int | None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(2.0)
        self._log.close()
        return self.proc.returncode
