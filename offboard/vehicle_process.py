"""The bundled software vehicle as a child process (``--vehicle bundled``).

offboard never imports sim_bridge: it starts ``python -m sim_bridge`` with
command-line options (and, when a setting has no option, a derived copy of
the sim_bridge YAML written into the run folder), talks to it over MAVLink
only, and stops it with SIGINT at the end (SIGKILL after a grace period).
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import IO

import yaml

from offboard.config import OffboardConfig, resolve_path
from quadcore.config import load_yaml, shipped_config
from quadcore.io.realtime import die_with_parent

DEFAULT_SIM_CONFIG = shipped_config("sim_bridge/default.yaml")
# lockstep with offboard and the vehicle on CPUs of their own: each polls this long for
# the other's message before sleeping (a wait is usually 0.1-0.3 ms; a sleeping process
# takes tens of us to wake)
LOCKSTEP_SPIN_S = 0.0005
# ... but polling keeps both CPUs busy for the whole run, so it pays only while the
# machine has at least one more idle CPU for everything else. Measured 2026-12-17 on
# this project's 2-CPU machine (`offboard --lockstep --no-figures`, runs alternated):
# alone, polling flew the paper flight 5-18 % faster (900-1000 Hz against 850-890 Hz);
# beside one other busy process it was 2.5x slower (290 Hz, 30 s for the whole
# command against 760-800 Hz, 12 s without polling), its wait starved by the other.
SPIN_SPARE_CPUS = 1.0


def lockstep_spin_pays(cpus: int, load_1min: float) -> bool:
    """Whether the pinned pair may poll in lockstep: ``cpus`` usable CPUs, minus the
    pair, minus the machine's 1-minute load average (what else wants a CPU), leaves
    at least SPIN_SPARE_CPUS."""
    return cpus - 2 - load_1min >= SPIN_SPARE_CPUS


def vehicle_command(
    cfg: OffboardConfig, scenario_path: Path, rate_hz: float, run_dir: Path, spin: bool = False
) -> list[str]:
    """``spin``: the vehicle will have a CPU of its own (lockstep: it may poll)."""
    b = cfg.bundled
    # -P: the working directory is not put on sys.path, so the child imports the
    # sim_bridge beside this offboard (VehicleProcess) even when run from another checkout
    cmd = [sys.executable, "-P", "-m", b.command]
    sim_cfg = resolve_path(b.config or DEFAULT_SIM_CONFIG)
    if b.start_mode is not None:
        data = load_yaml(sim_cfg)
        data.setdefault("fc", {})["start_mode"] = b.start_mode
        derived = run_dir / "sim_bridge_config.yaml"
        derived.write_text(yaml.safe_dump(data, sort_keys=False))
        sim_cfg = derived.absolute()
    cmd += ["--config", str(sim_cfg)]
    cmd += ["--udp", str(cfg.link.port), "--bind", cfg.link.bind_address]
    cmd += ["--bind-port", str(b.bind_port), "--gcs-port", str(b.gcs_port)]
    cmd += ["--scenario", str(scenario_path), "--vehicle", str(resolve_path(cfg.vehicle_config))]
    if b.start_condition is not None:
        cmd += ["--start", b.start_condition]
    if b.persona != "px4":
        cmd += ["--persona", b.persona]
    if cfg.lockstep:
        cmd += ["--lockstep", "--lockstep-rate-hz", repr(float(rate_hz))]
        if spin:
            cmd += ["--lockstep-spin-s", repr(LOCKSTEP_SPIN_S)]
    elif cfg.scheduler.fifo_priority:  # real time: the vehicle's loop as offboard's
        cmd += ["--fifo-priority", str(cfg.scheduler.fifo_priority)]
    if b.latency_s:
        cmd += ["--latency-s", repr(b.latency_s)]
    if b.jitter_s:
        cmd += ["--jitter-s", repr(b.jitter_s)]
    if b.loss_prob:
        cmd += ["--loss-prob", repr(b.loss_prob)]
    if cfg.link.signing_key_file is not None:  # the vehicle signs and verifies with it too
        cmd += ["--signing-key-file", str(resolve_path(cfg.link.signing_key_file))]
    cmd += ["--log", str((run_dir / "vehicle").absolute())]
    return cmd


def process_cpu_s(pid: int) -> float | None:
    """CPU time [s] (user + system, every thread) process ``pid`` has used so far,
    from /proc/PID/stat; None where there is no /proc or the process is gone.
    Resolution: one clock tick (SC_CLK_TCK, usually 10 ms)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def can_separate_cpus() -> bool:
    """Linux, and this process may use at least two CPUs."""
    return hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) >= 2


class CpuPair:
    """Two CPUs, one for offboard and one for its bundled vehicle, claimed for the
    life of this process (an flock'ed file per pair in the temp directory), so
    that offboard runs in parallel never pin two processes to one CPU.

    Why pin: a UDP send wakes the receiver with a "sync" hint, so Linux tends to
    run the woken vehicle on the sender's CPU, preempting offboard in the middle
    of its tick (its send then returns only after the vehicle has handled the
    setpoint) while the other CPU idles. On separate CPUs each side runs as it
    would on its own processor, and in lockstep both may poll instead of sleep."""

    def __init__(self, ours: int, theirs: int, lock: IO[bytes], allowed: set[int]) -> None:
        self.ours, self.theirs, self._lock, self._allowed = ours, theirs, lock, allowed

    @classmethod
    def claim(cls, lock_dir: Path | None = None) -> CpuPair | None:
        """The first free pair of disjoint CPUs this process may use, or None (not
        Linux, one CPU, every pair taken by other offboard runs). ``lock_dir``
        holds the pair locks: by default the temp directory, which every offboard
        run on the machine shares; a test passes its own to be independent of them."""
        if not can_separate_cpus():
            return None
        directory = Path(tempfile.gettempdir()) if lock_dir is None else lock_dir
        cpus = sorted(os.sched_getaffinity(0))
        for ours, theirs in zip(cpus[0::2], cpus[1::2], strict=False):
            path = directory / f"offboard-cpus-{ours}-{theirs}.lock"
            try:
                lock = path.open("ab")
            except OSError:
                continue
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:  # another offboard run holds it
                lock.close()
                continue
            return cls(ours, theirs, lock, set(cpus))
        return None

    def pin(self, vehicle_pid: int) -> bool:
        """Pin the vehicle to its CPU and this process to ours."""
        try:
            os.sched_setaffinity(vehicle_pid, {self.theirs})
            os.sched_setaffinity(0, {self.ours})
        except OSError:
            return False
        return True

    def release(self) -> None:
        """This process may use all its CPUs again; the pair is free for others."""
        try:
            os.sched_setaffinity(0, self._allowed)
        except OSError:
            pass
        self._lock.close()  # closing drops the flock


class VehicleProcess:
    """The child vehicle: runs in this process's working directory (so relative
    paths, such as the run folder, mean the same to both) and imports the
    packages from ``import_root``, the folder this offboard was imported from
    (a checkout that is not installed, or site-packages)."""

    def __init__(self, cmd: list[str], log_path: Path, import_root: Path) -> None:
        self.cmd = cmd
        self.log_path = log_path
        self._log = log_path.open("wb")
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(import_root), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        )
        # the vehicle gets SIGTERM if this process dies without stopping it (SIGKILL)
        self.proc = subprocess.Popen(
            cmd, stdout=self._log, stderr=subprocess.STDOUT, env=env, preexec_fn=die_with_parent
        )

    def exited(self) -> int | None:
        return self.proc.poll()

    def cpu_s(self) -> float | None:
        """CPU time the vehicle has used so far (None once it has exited)."""
        return process_cpu_s(self.proc.pid) if self.proc.poll() is None else None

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
