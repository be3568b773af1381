"""A cascaded PID/PD controller in one file: a small complete ibs-offboard controller.

Position PID -> desired acceleration -> thrust and tilt (small-angle inversion) ->
attitude PD on Euler angles -> body moments. It produces every output level
(motors through the nominal mixer). Its one internal state, the position-error
integral, is what reset() clears (offboard calls it when a controlled phase starts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from offboard.controllers.common import ControlOutput, VehicleState
from offboard.reference.trajectories import RefSample
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import spec
from quadcore.rotations import wrap_pi


@dataclass(frozen=True)
class Params:
    """pd.yaml (strict: quadcore.config.spec gives each key its range)."""

    position_kp_1_s2: float = spec(min=0.0, min_exclusive=True)
    position_kd_1_s: float = spec(min=0.0)
    position_ki_1_s3: float = spec(min=0.0)
    integral_max_m_s: float = spec(min=0.0)
    attitude_kp_1_s2: float = spec(min=0.0, min_exclusive=True)
    attitude_kd_1_s: float = spec(min=0.0)
    tilt_max_rad: float = spec(default=0.5, min=0.05, max=1.2)


class PDController:
    name = "pd_example"
    output_levels = ("motors", "thrust_torque", "rates", "attitude")
    Params = Params
    default_config = str(Path(__file__).with_name("pd.yaml"))

    def __init__(self, vehicle: VehicleParams, params: Params) -> None:
        self.m, self.g, self.p = vehicle.mass_kg, vehicle.gravity_m_s2, params
        I = vehicle.inertia_kg_m2
        self.J = (I.x, I.y, I.z)
        self.mixer = Mixer(vehicle)
        self.reset()

    def reset(self) -> None:
        self.integral = [0.0, 0.0, 0.0]  # of the position error [m s]

    def prepare(self, dt: float) -> None:  # nothing depends on dt
        pass

    def diag_columns(self) -> list[str]:
        return [f"diag_{n}_{i}" for n in ("a_cmd", "att_err") for i in range(3)]

    def step(self, x: VehicleState, ref: RefSample, dt: float) -> ControlOutput:
        p = self.p
        # desired acceleration (world ENU): PID on position plus the feed-forward
        e_pos = [ref.pos_enu[i] - x.pos_enu[i] for i in range(3)]
        a = [
            ref.acc_enu[i]
            + p.position_kp_1_s2 * e_pos[i]
            + p.position_kd_1_s * (ref.vel_enu[i] - x.vel_enu[i])
            + p.position_ki_1_s3 * self.integral[i]
            for i in range(3)
        ]
        lim = p.integral_max_m_s
        self.integral = [max(-lim, min(lim, self.integral[i] + e_pos[i] * dt)) for i in range(3)]
        phi, theta, psi = x.euler_rad
        U1 = self.m * (a[2] + self.g) / max(math.cos(phi) * math.cos(theta), 0.5)
        # small-angle inversion of the horizontal acceleration in the heading frame
        c, s, lim = math.cos(ref.yaw_rad), math.sin(ref.yaw_rad), p.tilt_max_rad
        theta_d = max(-lim, min(lim, (c * a[0] + s * a[1]) / self.g))
        phi_d = max(-lim, min(lim, (s * a[0] - c * a[1]) / self.g))
        err = (phi_d - phi, theta_d - theta, wrap_pi(ref.yaw_rad - psi))
        rates = tuple(p.attitude_kp_1_s2 / max(p.attitude_kd_1_s, 1e-9) * e for e in err)
        w = x.omega_flu
        M = tuple(
            self.J[i] * (p.attitude_kp_1_s2 * err[i] - p.attitude_kd_1_s * w[i]) for i in range(3)
        )
        U = (U1, M[0], M[1], M[2])
        speeds, saturated = self.mixer.rotor_speeds(U)
        diag = {"a_cmd": tuple(a), "att_err": err}
        x1d = (phi_d, theta_d, ref.yaw_rad)
        return ControlOutput(U, x1d, rates, speeds, saturated, False, diag)
