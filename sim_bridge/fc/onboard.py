"""Onboard control: mode + setpoint + state -> commanded rotor speeds.

Runs the PX4-shaped loops of fc/loops.py, each decimated from the physics
step to its configured rate (position, attitude, rate), then the mixer
(quadcore.airframe.Mixer, saturating). Pure: driven by the physics step index.

Setpoint -> actuator semantics (docs/sim_bridge.md):
- MotorsSetpoint: w_cmd_i = w_min + u_i (w_max - w_min), no loops.
- ThrustTorqueSetpoint: tau_frd = (c0 TQ_RP, c1 TQ_RP, c2 TQ_Y), U1 = c3 thrust_max_N,
  TQ_RP = b l_a w_max^2, TQ_Y = 2 d w_max^2; mixed.
(The scales are quadcore.wire.scales, the definition offboard encodes with.)
- RatesSetpoint: rate loop -> mixer; AttitudeSetpoint: attitude -> rate -> mixer;
  PositionSetpoint: position/velocity -> attitude -> rate -> mixer.
- AttitudeClimbSetpoint (ArduCopter): attitude (or rates) -> rate -> mixer, the
  collective from the vertical controller on the climb rate, tilt-compensated as
  ArduCopter's angle boost; on the ground with no positive climb rate: idle.
- ``angle_boost`` on an attitude/rates setpoint (ArduCopter thrust as thrust): the
  collective divided by the cosine of the target tilt (loops.angle_boost).
- Disarmed: rotors at w_min. Armed on the ground in Hold/Land: idle (w_min).
"""

from __future__ import annotations

from quadcore.airframe import Mixer, VehicleParams
from quadcore.wire.scales import (
    WireScales,
    motor_speed_from_u,
    nominal_hover_thrust_norm,
    thrust_N_from_norm,
    torque_frd_from_controls,
)
from sim_bridge.config import FcSpec
from sim_bridge.fc.commander import Commander
from sim_bridge.fc.loops import (
    AttitudeControl,
    PositionControl,
    RateControl,
    StateNed,
    VerticalControl,
    angle_boost,
    cos_tilt_of,
    yaw_of,
)
from sim_bridge.fc.modes import Mode
from sim_bridge.fc.setpoints import (
    AttitudeClimbSetpoint,
    AttitudeSetpoint,
    MotorsSetpoint,
    PositionSetpoint,
    RatesSetpoint,
    Setpoint,
    ThrustTorqueSetpoint,
)

Vec3 = tuple[float, float, float]
# the modes as module constants: an Enum member lookup (Mode.X) costs more than
# the rest of a branch, and update() runs every physics step
_OFFBOARD, _HOLD, _LAND, _TAKEOFF = Mode.OFFBOARD, Mode.HOLD, Mode.LAND, Mode.TAKEOFF


def _divisor(physics_rate_hz: float, loop_rate_hz: float) -> int:
    return max(1, round(physics_rate_hz / loop_rate_hz))


class OnboardControl:
    def __init__(self, fc: FcSpec, params: VehicleParams, physics_rate_hz: float) -> None:
        self.params = params
        self.mixer = Mixer(params)
        self.dt = 1.0 / physics_rate_hz
        self.div_pos = _divisor(physics_rate_hz, fc.loops.position_hz)
        self.div_att = _divisor(physics_rate_hz, fc.loops.attitude_hz)
        self.div_rate = _divisor(physics_rate_hz, fc.loops.rate_hz)
        self.pos_ctl = PositionControl(fc.gains, params)
        self.att_ctl = AttitudeControl(fc.gains)
        self.rate_ctl = RateControl(fc.gains, params)
        self.vert_ctl = VerticalControl(fc.gains, params)
        r = fc.gains.max_rate_rad_s
        self.max_rate_rad_s = (r.x, r.y, r.z)
        # its own MPC_THR_HOVER is the physics value (offboard may fall back to it)
        self.scales = WireScales.from_vehicle(params, nominal_hover_thrust_norm(params))
        self.thrust_max_N = params.thrust_max_N
        self.hover_thrust_norm = self.scales.hover_thrust_norm  # MPC_THR_HOVER
        self.w_idle = (params.rotor_speed_min_rad_s,) * 4
        self._offboard = {
            MotorsSetpoint: self._sp_motors,
            ThrustTorqueSetpoint: self._sp_thrust_torque,
            RatesSetpoint: self._sp_rates,
            AttitudeSetpoint: self._sp_attitude,
            AttitudeClimbSetpoint: self._sp_attitude_climb,
            PositionSetpoint: self._sp_position,
        }
        self.reset()

    def reset(self) -> None:
        self.pos_ctl.reset()
        self.rate_ctl.reset()
        self.vert_ctl.reset(None)
        self.q_sp = None
        self.climb_rate = None  # an AttitudeClimbSetpoint's climb rate while one applies
        self.boost = False
        self.thrust_norm = 0.0
        self.yaw_ff = 0.0
        self.rate_sp: Vec3 = (0.0, 0.0, 0.0)
        self.torque_frd: Vec3 = (0.0, 0.0, 0.0)
        self.saturated = False  # the mixer could not give the last request exactly
        self.w_cmd: tuple[float, ...] = self.w_idle
        self._motors: tuple[MotorsSetpoint | None, tuple[float, ...]] = (None, self.w_idle)
        self._source: str | None = None

    def _chain(self, name: str) -> None:
        """Reset the inner state when the kind of control source changes."""
        if name != self._source:
            self.pos_ctl.reset()
            self.rate_ctl.reset()
            self.vert_ctl.reset(None)
            self.climb_rate = None
            self.boost = False
            self._source = name

    def update(
        self,
        k: int,
        state: StateNed,
        cmd: Commander,
        setpoint: Setpoint | None,
        landed: bool,
    ) -> tuple[float, ...]:
        """Commanded rotor speeds [rad/s] for physics step k."""
        if not cmd.armed:
            self.reset()
            return self.w_idle
        mode = cmd.mode
        if mode is _OFFBOARD and setpoint is not None:
            direct = self._offboard[type(setpoint)](k, state, cmd, setpoint, landed)
            if direct is not None:
                return direct  # motors, thrust_torque: no loops
        else:
            if landed and (mode is _HOLD or mode is _LAND):
                self.reset()
                return self.w_idle
            self._chain(mode.name)
            if k % self.div_pos == 0:
                self._auto_position(state, cmd, mode)
        return self._loops(k, state, landed)

    # OFFBOARD, one method per setpoint level (self._offboard); a direct level returns
    # the rotor speeds, the others set the loops' setpoints and return None
    def _sp_motors(self, _k, _state, _cmd, setpoint: MotorsSetpoint, _landed) -> tuple[float, ...]:
        self._chain("motors")
        self.saturated = False  # no mixer at this level
        if self._motors[0] is not setpoint:  # the same setpoint: the same speeds
            self._motors = (setpoint, motor_speed_from_u(setpoint.u_norm, self.scales))
        self.w_cmd = self._motors[1]
        return self.w_cmd

    def _sp_thrust_torque(self, _k, _state, _cmd, setpoint: ThrustTorqueSetpoint, _landed):
        self._chain("thrust_torque")
        self.torque_frd = torque_frd_from_controls(setpoint.torque_norm_frd, self.scales)
        self.thrust_norm = setpoint.thrust_norm
        return self._mix()

    def _sp_rates(self, _k, _state, _cmd, setpoint: RatesSetpoint, _landed) -> None:
        self._chain("rates")
        self.q_sp = None
        self.rate_sp = setpoint.omega_frd_rad_s
        self.thrust_norm = setpoint.thrust_norm
        self.boost = setpoint.angle_boost

    def _sp_attitude(self, _k, _state, _cmd, setpoint: AttitudeSetpoint, _landed) -> None:
        self._chain("attitude")
        self.q_sp = setpoint.q_ned_frd
        self.yaw_ff = setpoint.yaw_rate_ff_rad_s
        self.thrust_norm = setpoint.thrust_norm
        self.boost = setpoint.angle_boost

    def _sp_attitude_climb(self, k: int, state: StateNed, _cmd, setpoint: AttitudeClimbSetpoint,
                           landed: bool) -> tuple[float, ...] | None:  # fmt: skip
        """ArduCopter: attitude (or rates), the collective from the climb rate."""
        self._chain("attitude_climb")
        climb = setpoint.climb_rate_m_s
        if landed and climb <= 0.0:  # ArduCopter make_safe_ground_handling
            self.reset()
            self._source = "attitude_climb"
            return self.w_idle
        self.q_sp = setpoint.q_ned_frd
        if self.q_sp is None:
            self.rate_sp = setpoint.omega_frd_rad_s
        self.yaw_ff = 0.0
        if k % self.div_pos == 0 or self.climb_rate is None:
            self.climb_rate = climb
            hover_z = self.vert_ctl.update(state, climb, self.dt * self.div_pos)
            q_t = self.q_sp if self.q_sp is not None else state.q_ned_frd
            self.thrust_norm = angle_boost(hover_z, cos_tilt_of(state.q_ned_frd), cos_tilt_of(q_t))
        return None

    def _sp_position(
        self, k: int, state: StateNed, cmd: Commander, setpoint: PositionSetpoint, _landed
    ) -> None:
        self._chain("position")
        if k % self.div_pos == 0:
            yaw = setpoint.yaw_rad
            if yaw is None:
                yaw = yaw_of(state.q_ned_frd) if setpoint.yaw_rate_rad_s else cmd.hold_yaw_rad
            self.yaw_ff = setpoint.yaw_rate_rad_s or 0.0
            self.q_sp, self.thrust_norm = self.pos_ctl.update(
                state, setpoint.pos_ned_m, setpoint.vel_ned_m_s, yaw, self.dt * self.div_pos,
                setpoint.acc_ned_m_s2,
            )  # fmt: skip

    def _auto_position(self, state: StateNed, cmd: Commander, mode: Mode) -> None:
        """Hold, Land, Takeoff: the position loop's setpoint from the commander."""
        hx, hy, hz = cmd.hold_pos_ned_m
        if mode is _LAND:
            pos_sp, vel_ff = (hx, hy, None), (None, None, cmd.params.land_speed_m_s)
        elif mode is _TAKEOFF:
            if state.pos_ned_m[2] - cmd.takeoff_z_ned_m > 0.3:
                pos_sp, vel_ff = (hx, hy, None), (None, None, -cmd.params.takeoff_speed_m_s)
            else:
                pos_sp, vel_ff = (hx, hy, cmd.takeoff_z_ned_m), (None, None, None)
        else:
            pos_sp, vel_ff = (hx, hy, hz), (None, None, None)
        self.yaw_ff = 0.0
        self.q_sp, self.thrust_norm = self.pos_ctl.update(
            state, pos_sp, vel_ff, cmd.hold_yaw_rad, self.dt * self.div_pos
        )

    def _loops(self, k: int, state: StateNed, landed: bool) -> tuple[float, ...]:
        """The attitude and rate loops at their rates, then the mixer."""
        q_sp = self.q_sp
        if q_sp is not None and k % self.div_att == 0:
            self.rate_sp = self.att_ctl.update(state.q_ned_frd, q_sp, self.yaw_ff)
        div_rate = self.div_rate
        if k % div_rate == 0:
            self.torque_frd = self.rate_ctl.update(
                state.omega_frd_rad_s, self.rate_sp, self.dt * div_rate, self.saturated, landed
            )
            if self.boost:  # ArduCopter thrust as thrust: boosted at the output
                q_t = self.q_sp if self.q_sp is not None else state.q_ned_frd
                base = self.thrust_norm
                self.thrust_norm = angle_boost(base, cos_tilt_of(state.q_ned_frd), cos_tilt_of(q_t))
                w = self._mix()
                self.thrust_norm = base
                return w
            return self._mix()
        return self.w_cmd

    def direct_rotor_speeds(self, setpoint: Setpoint) -> tuple[float, ...] | None:
        """The rotor speeds [rad/s] a setpoint of a direct level (motors,
        thrust_torque) commands in OFFBOARD, as :meth:`update` computes them (pure);
        None for the levels that go through the loops (rates, attitude, position)."""
        if isinstance(setpoint, MotorsSetpoint):
            return motor_speed_from_u(setpoint.u_norm, self.scales)
        if isinstance(setpoint, ThrustTorqueSetpoint):
            tau_frd = torque_frd_from_controls(setpoint.torque_norm_frd, self.scales)
            return self.mixer.rotor_speeds(self._U_flu(setpoint.thrust_norm, tau_frd))[0]
        return None

    def _U_flu(self, thrust_norm: float, tau_frd: Vec3) -> tuple[float, float, float, float]:
        """(U1 [N], U2..U4 [N m] FLU) of a thrust control and FRD torques."""
        tx, ty, tz = tau_frd
        return (thrust_N_from_norm(thrust_norm, self.scales), tx, -ty, -tz)  # FRD -> FLU

    def _mix(self) -> tuple[float, ...]:
        """The inverse mixer (quadcore.airframe.Mixer.rotor_speeds): when rotors
        saturate, roll/pitch are kept, the collective is shifted to make room for them
        and yaw gives way (roll/pitch > thrust > yaw, as PX4's mixer without airmode)."""
        w_cmd, self.saturated = self.mixer.rotor_speeds(
            self._U_flu(self.thrust_norm, self.torque_frd)
        )
        self.w_cmd = w_cmd
        return w_cmd
