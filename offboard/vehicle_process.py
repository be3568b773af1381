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
# lockstep with offboard and the vehicle on CPUs of their own: each polls this long for
# the other's message before sleeping (a wait is usually 0.1-0.3 ms; a sleeping process
# takes tens of us to wake)
LOCKSTEP_SPIN_S = 0.0005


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
        if b.separate_cpus and can_separate_cpus():
            cmd += ["--lockstep-spin-s", repr(LOCKSTEP_SPIN_S)]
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


def can_separate_cpus() -> bool:
    """Linux, and this process may use at least two CPUs."""
    return hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) >= 2


def separate_cpus(vehicle_pid: int) -> tuple[int, int] | None:
    """Pin this process and the vehicle to two different CPUs of those this
    process may use; (ours, the vehicle's), or None (not Linux, one CPU, refused).

    Why: a UDP send wakes the receiver with a "sync" hint, so Linux tends to run
    the woken vehicle on the sender's CPU, preempting offboard in the middle of
    its tick (its send then returns only after the vehicle has handled the
    setpoint) while the other CPU idles. On separate CPUs each side runs as it
    would on its own processor."""
    if not can_separate_cpus():
        return None
    cpus = sorted(os.sched_getaffinity(0))
    ours, theirs = cpus[0], cpus[-1]
    try:
        os.sched_setaffinity(vehicle_pid, {theirs})
        os.sched_setaffinity(0, {ours})
    except OSError:
        return None
    return ours, theirs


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
