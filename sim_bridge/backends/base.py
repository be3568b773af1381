"""What both simulator backends' shells share: the vehicle, its sensors, the
rotor command path, logs and statistics. No sockets here."""

from __future__ import annotations

import json

from quadcore.scenario import control_period
from sim_bridge.backends.sensors import SensorModel, wmm_field_ned_gauss
from sim_bridge.config import SimBridgeConfig
from sim_bridge.fc.setpoints import SetpointStats, motors_from_hil_actuator_controls
from sim_bridge.logs import Logs
from sim_bridge.runner import build_vehicle
from sim_bridge.vehicle import Vehicle

TRUTH_MODE = "External"  # truth.csv mode column: an external autopilot flies


def substeps(physics_rate_hz: float, step_rate_hz: float, key: str) -> int:
    """Physics steps per backend step; the step rate must divide the physics rate
    (quadcore.scenario.control_period: a ConfigError naming ``key``)."""
    return control_period(physics_rate_hz, step_rate_hz, key).physics_steps


class BackendBase:
    """The vehicle under an external autopilot. ``step_plant(n)`` integrates n
    physics steps with the held rotor commands ``w_cmd`` [rad/s, airframe order]."""

    name = "backend"

    def __init__(self, cfg: SimBridgeConfig) -> None:
        self.cfg = cfg
        self.vehicle = self._new_vehicle()
        self.stop = False
        self.fail_at_s: float | None = None  # fault injection (--fail-at-s)
        self.logs: Logs | None = None  # opened by open_logs(), once the backend is set up
        self.truth_div = max(1, round(self.vehicle.physics_rate_hz / cfg.log.truth_rate_hz))
        self.setpoint_stats = SetpointStats()  # the vehicle's validation of [0, 1] commands
        self.armed = False  # as the autopilot says (truth.csv)
        self.physics_steps = 0

    def _new_vehicle(self) -> Vehicle:
        v = build_vehicle(self.cfg)
        fc = self.cfg.fc
        home = (fc.home_lat_deg, fc.home_lon_deg, fc.home_alt_m)
        mag = wmm_field_ned_gauss(*home, self.cfg.px4_sitl.wmm_decimal_year)
        self.sensors = SensorModel(self.cfg.noise, home, v.home_ned_m, mag)
        self.w_cmd: tuple[float, ...] = tuple(v.w_cmd)  # the start rotor speeds, held
        return v

    def open_logs(self) -> None:
        """Last in a backend's __init__: a config or socket error leaves no log behind."""
        if self.cfg.log.directory:
            self.logs = Logs(self.cfg.log.directory, self.vehicle.plant.mixer)

    def reset_vehicle(self) -> None:
        """Back to the start state and time 0 (an autopilot that restarted)."""
        self.vehicle = self._new_vehicle()

    def rotor_command(self, u_norm: list[float]) -> tuple[float, ...] | None:
        """Rotor speed commands [rad/s] for normalised commands u in [0, 1] (our rotor
        order), by the vehicle's own HIL_ACTUATOR_CONTROLS validation (non-finite:
        None, out of range: clamped) and speed mapping w_min + u (w_max - w_min)."""
        sp = motors_from_hil_actuator_controls(u_norm, self.setpoint_stats)
        if sp is None:
            return None
        return self.vehicle.onboard.direct_rotor_speeds(sp)

    def step_plant(self, n: int) -> None:
        v = self.vehicle
        for _ in range(n):
            if self.fail_at_s is not None and v.t_s >= self.fail_at_s:
                raise RuntimeError(f"injected fault at vehicle time {v.t_s:.3f} s")
            if self.logs and v.k % self.truth_div == 0:
                # the state at t_s; the command and disturbance over the step (logs.py)
                t_s, landed, x = v.t_s, v.landed, v.x
                v.step_rotors(self.w_cmd)
                self.logs.truth.write(
                    t_s, TRUTH_MODE, self.armed, landed, x, self.w_cmd, tuple(v.dist), False
                )
            else:
                v.step_rotors(self.w_cmd)
            self.physics_steps += 1

    def close(self) -> None:
        if self.logs:
            self.logs.close()
            self.logs = None

    def statistics(self) -> dict:
        return {
            "backend": self.name,
            "sim_time_s": self.vehicle.t_s,
            "physics_steps": self.physics_steps,
            "commands": {
                "accepted": self.setpoint_stats.accepted,
                "clamped": self.setpoint_stats.clamped,
                "dropped": self.setpoint_stats.dropped,
            },
        }

    def statistics_json(self) -> str:
        return json.dumps(self.statistics(), default=str)
