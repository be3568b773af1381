"""What ``offboard`` settles before its heavy imports: the configs, the port, the run
folder and the bundled vehicle's process.

The bundled vehicle's start-up (its interpreter, imports and set-up: about a second
on the project's 2-core machine, docs/timing.md) used to begin only after offboard's
own (imports of pymavlink, the session, the loops; the controller; the logs), one
after the other. :meth:`Launch.begin` starts it as soon as every configuration
error has had its chance (:func:`resolve_configs`: offboard's, the scenario's, the
vehicle's and the controller's files, the control period) and the port is bound, so
the two start-ups overlap; offboard.cli calls it before importing offboard.app.
A bad configuration still starts nothing: no run folder, no vehicle (exit 2).
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from offboard.config import OffboardConfig, controller_config_path, resolve_path
from offboard.controllers import find_controller, load_params
from offboard.link.transport import UdpTransport
from offboard.vehicle_process import (
    LOCKSTEP_SPIN_S,
    CpuPair,
    VehicleProcess,
    lockstep_spin_pays,
    vehicle_command,
)
from quadcore.airframe import VehicleParams
from quadcore.config import ConfigError, load_config
from quadcore.io.realtime import set_timer_slack
from quadcore.scenario import ScenarioSpec, control_period, load_scenario


def control_period_s(
    rate_hz: float, scenario: ScenarioSpec, lockstep: bool, rate_key: str, scenario_path: str
) -> float:
    """In lockstep the vehicle integrates each control period in whole physics steps,
    so the period is the one tools/closed_loop.py uses (the very same float), and a
    rate that does not divide the physics rate is a ConfigError naming both keys
    (quadcore.scenario.control_period). In real time the vehicle's physics runs on
    its own clock: the period is 1 / rate."""
    if lockstep:
        return control_period(scenario.physics_rate_hz, rate_hz, rate_key, scenario_path).period_s
    return 1.0 / rate_hz


@dataclass(frozen=True)
class Resolved:
    """The files a config names, loaded and checked (every ConfigError is raised here)."""

    scenario_path: Path
    scenario: ScenarioSpec
    vehicle: VehicleParams
    controller_cls: type
    controller_params_path: Path | None
    controller_params: object
    rate_hz: float
    period_s: float


def resolve_configs(cfg: OffboardConfig) -> Resolved:
    """Scenario, nominal vehicle, controller (class and parameters), control rate and
    period; a ConfigError names the file and the key."""
    scenario_path = resolve_path(cfg.scenario_config)
    scenario = load_scenario(str(scenario_path))
    vehicle: VehicleParams = load_config(resolve_path(cfg.vehicle_config), VehicleParams)
    cls = find_controller(cfg.controller)
    params_path = controller_config_path(cfg)
    params = load_params(cls, params_path)
    kind = getattr(params, "kind", cls.name)
    if kind != cls.name:
        raise ConfigError(
            f"{params_path}: kind '{kind}' does not match --controller {cfg.controller} "
            f"({cls.name})"
        )
    if cfg.output not in cls.output_levels:
        raise ConfigError(
            f"controller '{cfg.controller}' does not produce the output level "
            f"'{cfg.output}' (it produces: {', '.join(cls.output_levels)})"
        )
    rate_hz = cfg.scheduler.rate_hz or scenario.control_rate_hz
    rate_key = "scheduler.rate_hz" if cfg.scheduler.rate_hz else "control_rate_hz"
    period_s = control_period_s(rate_hz, scenario, cfg.lockstep, rate_key, str(scenario_path))
    return Resolved(scenario_path, scenario, vehicle, cls, params_path, params, rate_hz, period_s)


def new_run_dir(cfg: OffboardConfig, unix_time: float) -> Path:
    base = Path(cfg.log.directory)  # relative to the working directory
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(unix_time))
    ctrl = cfg.controller.replace(":", "-").replace("/", "-")  # pkg.module:Class
    name = f"{stamp}-{ctrl}-{cfg.output}{'-lockstep' if cfg.lockstep else ''}"
    d = base / name
    i = 1
    while d.exists():
        i += 1
        d = base / f"{name}-{i}"
    return d


@dataclass
class BundledVehicle:
    """The bundled vehicle's process, its CPU pair (None: not pinned) and what the
    run's events log says about its start."""

    proc: VehicleProcess
    cpu_pair: CpuPair | None
    notes: list[str] = field(default_factory=list)
    spin: bool = False  # lockstep: both sides poll (pinned, and a CPU to spare)

    @property
    def lockstep_spin_s(self) -> float:
        """> 0 once offboard and the vehicle have CPUs of their own and the machine
        has a CPU to spare besides (both may poll; ``lockstep_spin_pays``)."""
        return LOCKSTEP_SPIN_S if self.spin and self.cpu_pair is not None else 0.0

    def stop(self) -> int | None:
        """SIGINT (SIGKILL after a grace period), then its CPUs freed; again: a no-op."""
        rc = self.proc.stop()
        if self.cpu_pair is not None:
            self.cpu_pair.release()
            self.cpu_pair = None
        return rc


def start_bundled_vehicle(cfg: OffboardConfig, r: Resolved, run_dir: Path) -> BundledVehicle:
    """``python -m sim_bridge.cli`` (``bundled.command``) on the link's port, logging
    into ``run_dir`` (created), pinned to a CPU of its own when a pair is free
    (``bundled.separate_cpus``; docs/offboard.md)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    pair = CpuPair.claim() if cfg.bundled.separate_cpus else None
    spin = pair is not None and lockstep_spin_pays(len(os.sched_getaffinity(0)), os.getloadavg()[0])
    cmd = vehicle_command(cfg, r.scenario_path, r.rate_hz, run_dir, spin=spin)
    proc = VehicleProcess(cmd, run_dir / "vehicle.log", Path(__file__).resolve().parent.parent)
    notes = [f"started bundled vehicle: {' '.join(cmd)}"]
    if pair is not None and pair.pin(proc.proc.pid):
        notes.append(
            f"offboard on CPU {pair.ours}, the vehicle on CPU {pair.theirs}; lockstep "
            + ("polling" if spin else "sleeping (no CPU to spare for polling)")
        )
    else:
        if pair is not None:  # claimed but the kernel refused the affinity
            pair.release()
            pair = None
        if cfg.bundled.separate_cpus:
            notes.append("no free pair of CPUs (or no affinity control): processes not pinned")
    return BundledVehicle(proc, pair, notes, spin)


@dataclass
class Launch:
    """The configs resolved, the port bound, the run folder named and the bundled
    vehicle (if any) started: what :func:`offboard.app.run` flies with."""

    resolved: Resolved
    transport: UdpTransport
    run_dir: Path
    vehicle: BundledVehicle | None = None

    @classmethod
    def begin(cls, cfg: OffboardConfig) -> Launch:
        """ConfigError / OSError (port in use) before anything is started."""
        set_timer_slack(cfg.scheduler.timer_slack_ns)  # before the vehicle: it inherits it
        resolved = resolve_configs(cfg)
        transport = UdpTransport(cfg.link.bind_address, cfg.link.port)
        try:
            launch = cls(resolved, transport, new_run_dir(cfg, time.time()))
            if cfg.vehicle == "bundled":
                launch.vehicle = start_bundled_vehicle(cfg, resolved, launch.run_dir)
        except BaseException:
            transport.close()
            raise
        return launch

    def abandon(self) -> None:
        """The run never began (offboard failed to build after the vehicle started):
        stop the vehicle, close the port, and remove the run folder, which holds only
        the vehicle's start-up logs."""
        if self.vehicle is not None:
            self.vehicle.stop()
            shutil.rmtree(self.run_dir, ignore_errors=True)
        self.transport.close()
