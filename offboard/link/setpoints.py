"""Setpoint encoding (pure): a controller output -> the MAVLink message of an
output level. ENU/FLU -> NED/FRD conversion happens here and nowhere else.

- motors: HIL_ACTUATOR_CONTROLS (93), controls[0..3] = motors 1..4 (airframe
  order), u = (w - w_min) / (w_max - w_min) in [0, 1]; mode = SAFETY_ARMED;
  flags bit 0 = lockstep.
- thrust_torque: SET_ACTUATOR_CONTROL_TARGET (139) group 0, controls[0..2] =
  (U2, -U3, -U4) / (TQ_RP, TQ_RP, TQ_Y) in [-1, 1] (FRD), controls[3] =
  U1 / thrust_max in [0, 1].
- rates: SET_ATTITUDE_TARGET (82), type_mask 0x80: body rates FRD; q = [1, 0,
  0, 0] (ignored); thrust = U1 / (m g) * hover_thrust in [0, 1].
- attitude: SET_ATTITUDE_TARGET (82), type_mask 0x07: q = q_ned_frd of x1d;
  rates 0 (ignored); thrust as for rates.

TQ_RP = b l_a w_max^2 and TQ_Y = 2 d w_max^2 (nominal vehicle). ``hover_thrust``
is the vehicle's MPC_THR_HOVER, read over MAVLink: this is what makes the
thrust right on a real PX4 (whose thrust is normalised by its own hover
value). The time field of each message is the vehicle time of the state it
answers (time_usec; time_boot_ms for SET_ATTITUDE_TARGET).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from offboard.controllers import ControlOutput
from offboard.link.autopilot import LOCKSTEP_TICK_NAME, ardupilot_thrust_sent, cos_tilt
from quadcore.airframe import VehicleParams
from quadcore.rotations import flu_to_frd, q_enu_flu_to_ned_frd, quat_from_euler

Vec3 = tuple[float, float, float]
ATT_MASK_ATTITUDE = 0x07  # ignore the three body rates: attitude + thrust
ATT_MASK_RATES = 0x80  # ignore the attitude: body rates + thrust
MAV_MODE_FLAG_SAFETY_ARMED = 128
HIL_FLAG_LOCKSTEP = 1
SETPOINT_TYPES = (
    "HIL_ACTUATOR_CONTROLS",
    "SET_ACTUATOR_CONTROL_TARGET",
    "SET_ATTITUDE_TARGET",
)


def _clamp(v: float, lo: float, hi: float) -> float:
    if not math.isfinite(v):
        return lo if lo >= 0.0 else 0.0
    return lo if v < lo else hi if v > hi else v


@dataclass(frozen=True)
class Normalisation:
    """The vehicle's setpoint scales (from the nominal vehicle + MPC_THR_HOVER)."""

    w_min_rad_s: float
    w_max_rad_s: float
    thrust_max_N: float
    torque_rp_max_N_m: float  # TQ_RP
    torque_yaw_max_N_m: float  # TQ_Y
    weight_N: float  # m g
    hover_thrust_norm: float  # MPC_THR_HOVER

    @classmethod
    def from_vehicle(cls, v: VehicleParams, hover_thrust_norm: float | None = None):
        w2 = v.rotor_speed_max_rad_s**2
        weight = v.mass_kg * v.gravity_m_s2
        return cls(
            v.rotor_speed_min_rad_s,
            v.rotor_speed_max_rad_s,
            v.thrust_max_N,
            v.thrust_coeff_N_s2 * v.arm_length_m * w2,
            2.0 * v.drag_coeff_N_m_s2 * w2,
            weight,
            weight / v.thrust_max_N if hover_thrust_norm is None else hover_thrust_norm,
        )


# ------------------------------------------------------------ pure conversions
def motor_commands_norm(w_rad_s: tuple[float, ...], n: Normalisation) -> tuple[float, ...]:
    """Rotor speeds -> u in [0, 1], linear in speed."""
    span = n.w_max_rad_s - n.w_min_rad_s
    return tuple(_clamp((w - n.w_min_rad_s) / span, 0.0, 1.0) for w in w_rad_s)


def thrust_torque_norm(U: tuple[float, ...], n: Normalisation) -> tuple[float, float, float, float]:
    """(U1 N, U2..U4 N m FLU) -> (roll, pitch, yaw torque FRD in [-1, 1], thrust in [0, 1])."""
    tx, ty, tz = flu_to_frd((U[1], U[2], U[3]))
    return (
        _clamp(tx / n.torque_rp_max_N_m, -1.0, 1.0),
        _clamp(ty / n.torque_rp_max_N_m, -1.0, 1.0),
        _clamp(tz / n.torque_yaw_max_N_m, -1.0, 1.0),
        _clamp(U[0] / n.thrust_max_N, 0.0, 1.0),
    )


def collective_thrust_norm(U1_N: float, n: Normalisation) -> float:
    """PX4 SET_ATTITUDE_TARGET thrust: U1 / (m g) * hover thrust, in [0, 1]."""
    return _clamp(U1_N / n.weight_N * n.hover_thrust_norm, 0.0, 1.0)


def attitude_q_ned_frd(x1d_rad: Vec3) -> tuple[float, float, float, float]:
    """Desired Euler (ENU/FLU, Z-Y-X) -> q of body FRD relative to NED."""
    return q_enu_flu_to_ned_frd(quat_from_euler(*x1d_rad))


# ------------------------------------------------------------------ messages
class SetpointEncoder:
    """Builds the message of one output level through pymavlink (never packs)."""

    def __init__(self, mav, level: str, norm: Normalisation, target: tuple[int, int]) -> None:
        self.mav = mav
        self.level = level
        self.norm = norm
        self.target_system, self.target_component = target
        self.lockstep = False
        # ArduCopter (GUID_OPTIONS bit 3): it divides the thrust by cos(target tilt),
        # so the thrust sent is multiplied by it; for body rates the target tilt is the
        # current one (``cos_tilt_now``, set per tick from the state)
        self.ardupilot = False
        self.cos_tilt_now = 1.0

    def encode(self, out: ControlOutput, vehicle_time_usec: int):
        lvl = self.level
        if lvl == "motors":
            u = motor_commands_norm(out.rotor_speeds_rad_s, self.norm)
            controls = [*u, *([0.0] * (16 - len(u)))]
            flags = HIL_FLAG_LOCKSTEP if self.lockstep else 0
            return self.mav.hil_actuator_controls_encode(
                vehicle_time_usec, controls, MAV_MODE_FLAG_SAFETY_ARMED, flags
            )
        if lvl == "thrust_torque":
            c = thrust_torque_norm(out.U, self.norm)
            return self.mav.set_actuator_control_target_encode(
                vehicle_time_usec,
                0,
                self.target_system,
                self.target_component,
                [*c, 0.0, 0.0, 0.0, 0.0],
            )
        thrust = collective_thrust_norm(out.U[0], self.norm)
        time_boot_ms = (vehicle_time_usec // 1000) & 0xFFFFFFFF
        if lvl == "rates":
            if self.ardupilot:
                thrust = ardupilot_thrust_sent(thrust, self.cos_tilt_now)
            r = flu_to_frd(out.rates_cmd_flu)
            return self.mav.set_attitude_target_encode(
                time_boot_ms,
                self.target_system,
                self.target_component,
                ATT_MASK_RATES,
                [1.0, 0.0, 0.0, 0.0],
                r[0],
                r[1],
                r[2],
                thrust,
            )
        if lvl == "attitude":
            q = attitude_q_ned_frd(out.x1d_rad)
            if self.ardupilot:
                thrust = ardupilot_thrust_sent(thrust, cos_tilt(q))
            return self.mav.set_attitude_target_encode(
                time_boot_ms,
                self.target_system,
                self.target_component,
                ATT_MASK_ATTITUDE,
                list(q),
                0.0,
                0.0,
                0.0,
                thrust,
            )
        raise ValueError(f"unknown output level {lvl!r}")

    def lockstep_tick(self, vehicle_time_usec: int):
        """A lockstep answer without a setpoint (ArduCopter while its own takeoff
        flies): NAMED_VALUE_FLOAT "LOCKSTEP" = the state's time [s]."""
        t_ms = (vehicle_time_usec // 1000) & 0xFFFFFFFF
        return self.mav.named_value_float_encode(t_ms, LOCKSTEP_TICK_NAME, t_ms * 1e-3)

    def idle(self, vehicle_time_usec: int, yaw_rad: float = 0.0):
        """Setpoint for 'rotors at minimum / level, zero thrust' (before arming)."""
        zero = ControlOutput(
            (0.0, 0.0, 0.0, 0.0),
            (0.0, 0.0, yaw_rad),
            (0.0, 0.0, 0.0),
            (self.norm.w_min_rad_s,) * 4,
            False,
            False,
            {},
        )
        return self.encode(zero, vehicle_time_usec)
