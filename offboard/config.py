"""offboard configuration: configs/offboard/*.yaml -> :class:`OffboardConfig`.

Loaded strictly through :mod:`quadcore.config` (unknown, missing, mistyped or
out-of-range keys are errors naming file and key); units are in the key names.
The CLI overrides single keys after loading (:func:`replace_nested`); every
value is documented in docs/offboard.md and next to it in
configs/offboard/default.yaml.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from quadcore.config import (
    MAVLINK_ID,
    PORT,
    PORT_OR_ZERO,
    ConfigError,
    from_mapping,
    load_config,
    resolve_path,
    shipped_config,
    spec,
    to_dict,
)

DEFAULT_CONFIG = shipped_config("offboard/default.yaml")
OUTPUT_LEVELS = ("motors", "thrust_torque", "rates", "attitude")  # = controllers.protocol's


@dataclass(frozen=True)
class LinkSpec:
    """offboard's MAVLink link: where it listens, who it is, whom it flies."""

    bind_address: str = spec(doc="local address offboard binds (loopback by default)")
    port: int = spec(**PORT, doc="UDP port offboard binds; the vehicle sends to it")
    sysid: int = spec(**MAVLINK_ID, doc="our MAVLink system id")
    compid: int = spec(**MAVLINK_ID, doc="our component id (191 = ONBOARD_COMPUTER)")
    target_sysid: int = spec(**MAVLINK_ID)
    target_compid: int = spec(**MAVLINK_ID)
    actuator_output_is_rpm: bool = spec(
        doc="ACTUATOR_OUTPUT_STATUS carries rotor rpm (sim_bridge); false on a real PX4"
    )
    signing_key_file: str | None = spec(
        default=None, doc="MAVLink 2 signing key file (hex or passphrase, mode 600); null: off"
    )
    signing_unsigned_ids: tuple[int, ...] = spec(
        default=(109,), min=0, max=16777215, doc="with signing: unsigned ids still accepted"
    )


@dataclass(frozen=True)
class SessionSpec:
    heartbeat_timeout_s: float = spec(min=0.1, max=120.0, doc="no autopilot heartbeat: exit 3")
    command_timeout_s: float = spec(min=0.05, max=10.0, doc="COMMAND_ACK wait per attempt")
    command_attempts: int = spec(min=1, max=10)
    param_timeout_s: float = spec(min=0.05, max=10.0, doc="PARAM_VALUE wait per attempt")
    timesync_samples: int = spec(min=1, max=100, doc="TIMESYNC round trips before arming")
    prestream_s: float = spec(min=0.0, max=10.0, doc="setpoint stream before the mode switch")
    takeoff_speed_m_s: float = spec(min=0.05, max=5.0, doc="mean speed of the transfer to start")
    takeoff_min_duration_s: float = spec(min=0.1, max=60.0)
    settle_time_s: float = spec(min=0.0, max=60.0, doc="time inside the tolerances")
    settle_pos_tol_m: float = spec(min=0.0, min_exclusive=True)
    settle_vel_tol_m_s: float = spec(min=0.0, min_exclusive=True)
    settle_timeout_s: float = spec(min=0.1, max=600.0, doc="not settled in time: exit 8")
    end_action: str = spec(choices=("land", "hold"), doc="after the scenario: Land+disarm, Hold")
    land_timeout_s: float = spec(min=0.1, max=600.0, doc="not landed in time: warn")
    link_timeout_s: float = spec(min=0.05, max=60.0, doc="no telemetry for this long: exit 6")
    divergence_error_m: float = spec(min=0.0, min_exclusive=True, doc="tracking error: exit 7")
    hover_thrust_param: str = spec(doc="PX4 parameter holding the hover thrust (MPC_THR_HOVER)")
    streams_off_ids: tuple[int, ...] = spec(
        min=0, max=65535, doc="message ids whose streams offboard turns off (decode cost)"
    )
    stale_abort_s: float = spec(
        default=0.5, min=0.0, min_exclusive=True, max=60.0,
        doc="controlled phase without a fresh state this long: safe state, exit 6",
    )  # fmt: skip
    restart_backstep_s: float = spec(
        default=0.5, min=0.0, min_exclusive=True, doc="state time this far back: vehicle restart"
    )
    restart_confirm_states: int = spec(
        default=3, min=1, max=1000, doc="consecutive such states before exit 10"
    )
    # protocol timings (units in the names; the source of each in its doc)
    future_state_slack_s: float = spec(
        default=2.5, min=0.0, max=60.0,
        doc="a state time more than link_timeout_s + this ahead is dropped: no genuine clock "
        "jumps that far without offboard stopping on silence first (project choice)",
    )  # fmt: skip
    lockstep_link_slack_s: float = spec(
        default=1.5, min=0.0, max=60.0,
        doc="added to link_timeout_s in lockstep: a vehicle waiting for a setpoint sends one "
        "HEARTBEAT per wall second (sim_bridge/runner.py run_lockstep)",
    )  # fmt: skip
    mode_shown_timeout_s: float = spec(
        default=3.0, min=0.1, max=60.0,
        doc="OFFBOARD accepted but not in a HEARTBEAT this long: exit 4 (PX4 and sim_bridge "
        "send HEARTBEAT at 1 Hz and at once on a mode change)",
    )  # fmt: skip
    timesync_burst_spacing_s: float = spec(
        default=0.02, min=0.001, max=1.0,
        doc="configure: TIMESYNC requests at most this often until timesync_samples answers "
        "(project choice: 50/s, a few ms of link time)",
    )  # fmt: skip
    timesync_wait_s: float = spec(
        default=2.0, min=0.0, max=60.0,
        doc="configure: go on after this long without timesync_samples answers (warning: "
        "state ages unknown)",
    )  # fmt: skip
    timesync_period_s: float = spec(
        default=0.5, min=0.01, max=60.0,
        doc="while streaming: one TIMESYNC request this often; the estimator keeps the best of "
        "its last 20 (MAVSDK sends one every 5 s, src/mavsdk/core/timesync.h)",
    )  # fmt: skip
    timesync_pending_max: int = spec(
        default=50, min=1, max=100000,
        doc="unanswered TIMESYNC requests remembered (beyond: forgotten, a bound on memory)",
    )  # fmt: skip


@dataclass(frozen=True)
class SchedulerSpec:
    rate_hz: float | None = spec(min=1.0, max=2000.0, doc="null: scenario control_rate_hz")
    stale_state_s: float = spec(min=0.0, min_exclusive=True, doc="older state is stale")
    align_to_state: bool = spec(doc="real time: phase-lock the ticks to the state arrivals")
    align_margin_s: float = spec(min=0.0, max=0.1, doc="phase lock: least margin after a state")
    phase_slew_max_s_per_s: float = spec(min=0.0, max=0.1, doc="phase lock: grid slew bound")
    phase_min_gap_fraction: float = spec(min=0.5, max=1.0, doc="phase lock: ticks never closer "
                                         "than this x the period")  # fmt: skip
    timer_slack_ns: int = spec(min=1, max=1000000, doc="prctl(PR_SET_TIMERSLACK) value")
    spin_s: float = spec(min=0.0, max=0.002, doc="real time: poll (no sleep) this last bit "
                         "before each deadline")  # fmt: skip
    fifo_priority: int = spec(
        default=0, min=0, max=99,
        doc="real time: run the loop (and the bundled vehicle) under SCHED_FIFO at this "
        "priority when the kernel allows it; 0: the normal scheduler",
    )  # fmt: skip


@dataclass(frozen=True)
class CompensationSpec:
    enabled: bool = spec(doc="predict the state forward by the latency (nominal model)")
    latency_s: float | None = spec(
        min=0.0, max=1.0,
        doc="uplink latency the prediction assumes; null: half the best TIMESYNC round trip "
        "(real time), the bundled vehicle's injected latency (lockstep)",
    )  # fmt: skip


@dataclass(frozen=True)
class BundledVehicleSpec:
    """The sim_bridge child process offboard starts with --vehicle bundled."""

    command: str = spec(doc="how to start it: a python -m module name")
    config: str | None = spec(doc="sim_bridge --config FILE; null: its default")
    bind_port: int = spec(**PORT_OR_ZERO, doc="its --bind-port; 0 picks a free port")
    gcs_port: int = spec(**PORT_OR_ZERO, doc="its --gcs-port; 0 disables the GCS link")
    start_condition: str | None = spec(choices=("hover", "landed"), doc="null: sim default")
    start_mode: str | None = spec(choices=("hold", "offboard"), doc="airborne start mode")
    latency_s: float = spec(min=0.0, max=10.0, doc="injected link latency, each direction")
    jitter_s: float = spec(min=0.0, max=10.0)
    loss_prob: float = spec(min=0.0, max=1.0)
    startup_timeout_s: float = spec(min=0.1, max=120.0, doc="heartbeat wait at least this")
    persona: str = spec(
        default="px4",
        choices=("px4", "ardupilot"),
        doc="the bundled vehicle speaks as PX4 (OFFBOARD) or as ArduCopter (GUIDED)",
    )
    separate_cpus: bool = spec(
        default=True,
        doc="pin offboard and the vehicle to two different CPUs (Linux, >= 2 allowed), as a "
        "companion computer and an autopilot are separate processors",
    )


@dataclass(frozen=True)
class LogSpec:
    directory: str = spec(doc="run folders are created below it")
    tlog: bool = spec()
    figures: bool = spec(doc="paper-style figures (needs matplotlib)")


@dataclass(frozen=True)
class FaultInjectionSpec:
    """Test hooks (fault injection); inactive by default."""

    stall_at_s: float | None = spec(
        default=None, min=0.0, doc="once, at this flight time, one tick stalls for stall_s"
    )
    stall_s: float = spec(default=0.0, min=0.0, max=10.0, doc="length of the stall")


@dataclass(frozen=True)
class OffboardConfig:
    """Top-level offboard config (configs/offboard/default.yaml)."""

    controller: str = spec(
        doc="a built-in (ibs, ibs_cf, se3, px4_cascade), an entry point of the group "
        "ibs_offboard.controllers, or pkg.module:Class (docs/controllers.md)"
    )
    controller_config: str | None = spec(doc="null: the controller's default_config")
    vehicle_config: str = spec(doc="the controller's nominal vehicle (motor order!)")
    scenario_config: str = spec()
    output: str = spec(choices=OUTPUT_LEVELS)
    vehicle: str = spec(choices=("bundled", "external"))
    lockstep: bool = spec()
    link: LinkSpec = spec()
    session: SessionSpec = spec()
    scheduler: SchedulerSpec = spec()
    compensation: CompensationSpec = spec()
    bundled: BundledVehicleSpec = spec()
    log: LogSpec = spec()
    faults: FaultInjectionSpec = spec(default=FaultInjectionSpec())

    def validate(self) -> str | None:
        """Cross-key checks (single keys are checked by their spec)."""
        ln = self.link
        if (ln.sysid, ln.compid) == (ln.target_sysid, ln.target_compid):
            return "key 'link.sysid'/'link.compid' must differ from the target's ids"
        if self.scheduler.stale_state_s >= self.session.link_timeout_s:
            return (
                f"key 'scheduler.stale_state_s' ({self.scheduler.stale_state_s}) must be below "
                f"'session.link_timeout_s' ({self.session.link_timeout_s})"
            )
        if not self.scheduler.stale_state_s < self.session.stale_abort_s:
            return (
                f"key 'session.stale_abort_s' ({self.session.stale_abort_s}) must be above "
                f"'scheduler.stale_state_s' ({self.scheduler.stale_state_s})"
            )
        if self.vehicle == "bundled" and self.bundled.bind_port == ln.port:
            return f"key 'bundled.bind_port' must differ from 'link.port' ({ln.port})"
        if self.faults.stall_s > 0.0 and self.faults.stall_at_s is None:
            return "key 'faults.stall_s' needs 'faults.stall_at_s'"
        return None


def load_offboard_config(path: str | Path | None = None) -> OffboardConfig:
    """``path`` (resolved by :func:`resolve_path`), or the shipped default."""
    return load_config(resolve_path(path) if path else DEFAULT_CONFIG, OffboardConfig)


def replace_nested(cfg, dotted: str, value: object):
    """``cfg`` with one dotted key replaced, re-validated like a file value."""
    data = to_dict(cfg)
    node = data
    *heads, last = dotted.split(".")
    for h in heads:
        node = node[h]
    if last not in node:
        raise ConfigError(f"<command line>: unknown key '{dotted}'")
    node[last] = value
    return from_mapping(data, type(cfg), source="<command line>")


def airframe_controller_config(vehicle_config: str, controller: str) -> Path | None:
    """The shipped gains of ``controller`` for the airframe ``vehicle_config`` names,
    configs/controller_airframe/<airframe>_<controller>.yaml, if there is one (the
    scaling rule of docs/controllers.md made a file: IBS's absolute thrust limits)."""
    p = shipped_config(f"controller_airframe/{Path(vehicle_config).stem}_{controller}.yaml")
    return p if p.is_file() else None


def controller_config_path(cfg: OffboardConfig) -> Path | None:
    """The controller YAML the run reads: controller_config; else the shipped one for
    this airframe (:func:`airframe_controller_config`); else the controller's
    default_config (None: its schema's defaults). ControllerError (exit 2) if the
    controller cannot be found."""
    from offboard.controllers.registry import find_controller, params_path

    cls = find_controller(cfg.controller)
    if cfg.controller_config is None:
        per_airframe = airframe_controller_config(cfg.vehicle_config, cfg.controller)
        if per_airframe is not None:
            return per_airframe
    return params_path(cls, cfg.controller_config)


__all__ = [
    "OUTPUT_LEVELS",
    "ConfigError",
    "OffboardConfig",
    "controller_config_path",
    "load_offboard_config",
    "replace_nested",
    "resolve_path",
]
