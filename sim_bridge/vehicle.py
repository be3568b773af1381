"""The vehicle core: plant + ground + disturbances + commander + onboard loops.

Pure and clock-free: time is the physics step index ``k`` (t = k / physics
rate). The I/O shell (link/server.py, runner.py) feeds setpoints and commands
stamped with ``t_s`` and calls :meth:`Vehicle.step`.
"""

from __future__ import annotations

import math
import random
from typing import NamedTuple

from quadcore.airframe import VehicleParams
from quadcore.rotations import flu_to_frd, quat_conj, quat_rotate
from quadcore.scenario import ScenarioSpec
from sim_bridge.config import FcSpec
from sim_bridge.disturbances import Disturbances
from sim_bridge.dynamics.ground import GroundedPlant
from sim_bridge.dynamics.plant import OMEGA, POS, QUAT, ROTORS, VEL, QuadrotorPlant
from sim_bridge.fc.commander import Commander, FcParams
from sim_bridge.fc.loops import StateNed, yaw_of
from sim_bridge.fc.modes import Mode
from sim_bridge.fc.setpoints import AttitudeSetpoint, Setpoint, SetpointStats

_SQRT_HALF = math.sqrt(0.5)
LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 0, 1, 2, 3, 4


def scenario_start_enu(scenario: ScenarioSpec) -> tuple[tuple[float, float, float], float]:
    """Where the reference starts (ENU) and its yaw."""
    ref = scenario.reference
    if ref.kind == "hover":
        return tuple(ref.hover.position_enu_m), ref.hover.yaw_rad
    if ref.kind == "helix":
        h = ref.helix
        return (h.center_enu_m[0] + h.radius_m, h.center_enu_m[1], h.z_start_m), h.yaw_rad
    p = ref.point_to_point
    return tuple(p.start_enu_m), p.yaw_rad


class Snapshot(NamedTuple):
    """One sampled state for telemetry, stamped with its sample time."""

    t_s: float
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    q_ned_frd: tuple[float, float, float, float]
    omega_frd_rad_s: tuple[float, float, float]
    accel_frd_m_s2: tuple[float, float, float]  # specific force
    rotor_rad_s: tuple[float, ...]


class Vehicle:
    def __init__(
        self,
        params: VehicleParams,
        scenario: ScenarioSpec,
        fc: FcSpec,
        start_condition: str,
        persona: str = "px4",
    ) -> None:
        self.params = params
        self.scenario = scenario
        self.physics_rate_hz = scenario.physics_rate_hz
        self.dt = 1.0 / scenario.physics_rate_hz
        self.plant = QuadrotorPlant(params)
        self.ground = GroundedPlant(self.plant)
        self.disturbances = Disturbances(scenario.disturbances, random.Random(scenario.seed))
        start_enu, yaw_enu = scenario_start_enu(scenario)
        airborne = start_condition == "hover" and start_enu[2] > 0.0
        if airborne:
            self.x = self.plant.hover_state(start_enu, yaw_enu)
        else:
            self.x = self.ground.landed_state(start_enu, yaw_enu)
        self.on_ground = not airborne
        self.k = 0
        self._state_k = -1
        self._state: StateNed | None = None
        self.home_ned_m = (start_enu[1], start_enu[0], 0.0)
        self.fc_params = FcParams(
            offboard_loss_timeout_s=fc.offboard_loss_timeout_s,
            offboard_loss_action=fc.offboard_loss_action,
            disarm_after_land_s=fc.disarm_after_land_s,
            disarm_preflight_s=fc.disarm_preflight_s,
            takeoff_altitude_m=fc.takeoff_altitude_m,
            takeoff_speed_m_s=fc.takeoff_speed_m_s,
            land_speed_m_s=fc.land_speed_m_s,
        )
        from sim_bridge.fc.onboard import OnboardControl  # local: avoids a cycle at import

        self.onboard = OnboardControl(fc, params, self.physics_rate_hz)
        self.persona = persona
        self.setpoint: Setpoint | None = None
        start_offboard = airborne and fc.start_mode == "offboard"
        if persona == "ardupilot":
            self._start_ardupilot(airborne, start_offboard)
        else:
            self._start_px4(airborne, start_offboard)
        self.setpoint_stats = SetpointStats()
        self.w_cmd: tuple[float, ...] = tuple(self.x[ROTORS])
        self.dist: tuple[float, ...] = (0.0,) * 6
        self._vel_prev = tuple(self.x[VEL])  # velocity one physics step ago (for accel)
        # the step last integrated, for apply_within_last_step: its start state (None:
        # no step yet) and, once a setpoint split it, its [(time into the step, rotor
        # command)] pieces (None: one piece, the held ``w_cmd``, over the whole step;
        # its disturbance is ``dist``). Kept as references: no allocation per step
        self._last_x0: list[float] | None = None
        self._last_pieces: list[tuple[float, tuple[float, ...]]] | None = None
        self._has_disturbances = bool(scenario.disturbances)
        self.max_rate_rad_s = self.onboard.max_rate_rad_s

    def _start_px4(self, airborne: bool, start_offboard: bool) -> None:
        """PX4's commander; airborne starts in Hold, or OFFBOARD flying a level
        hover-thrust target."""
        st = self.state_ned()
        start_mode = Mode.OFFBOARD if start_offboard else Mode.HOLD
        self.commander = Commander(
            self.fc_params, st.pos_ned_m, yaw_of(st.q_ned_frd), armed=airborne,
            mode=start_mode, airborne=airborne,
        )  # fmt: skip
        if start_offboard:
            self.setpoint = AttitudeSetpoint(st.q_ned_frd, self.onboard.hover_thrust_norm, 0.0)
            self.commander.on_setpoint(0.0)

    def _start_ardupilot(self, airborne: bool, start_offboard: bool) -> None:
        """ArduCopter boots in STABILIZE (INITIAL_MODE 0); airborne starts in LOITER
        (hold) or GUIDED (offboard: flying a level hover-thrust target)."""
        from sim_bridge.fc.ardupilot_commander import ApMode, ApParams, ArduCopterCommander

        st = self.state_ned()
        self.ap_params = ApParams()
        ap_mode = ApMode.GUIDED if start_offboard else ApMode.LOITER
        self.commander = ArduCopterCommander(
            self.ap_params, st.pos_ned_m, yaw_of(st.q_ned_frd), self.home_ned_m,
            armed=airborne, ap_mode=ap_mode if airborne else ApMode.STABILIZE,
            airborne=airborne, hover_thrust_norm=self.onboard.hover_thrust_norm,
        )  # fmt: skip
        if start_offboard:
            self.setpoint = AttitudeSetpoint(
                st.q_ned_frd, self.onboard.hover_thrust_norm, 0.0, angle_boost=True
            )
            self.commander.on_setpoint(0.0, self.setpoint)

    # ---------------------------------------------------------------- time
    @property
    def t_s(self) -> float:
        return self.k * self.dt

    # --------------------------------------------------------------- state
    def state_ned(self) -> StateNed:
        """The state in world NED / body FRD (cached per physics step)."""
        if self._state_k == self.k:
            return self._state
        x = self.x
        pos, vel, om = x[POS], x[VEL], x[OMEGA]
        w, qx, qy, qz = x[QUAT]
        s = _SQRT_HALF
        # q_ned_frd = Q_NED_ENU (x) q_enu_flu (x) Q_FLU_FRD, expanded (same as
        # quadcore.rotations.q_enu_flu_to_ned_frd up to the sign; unit as the plant keeps q)
        q = (s * (w + qz), s * (qx + qy), s * (qx - qy), s * (w - qz))
        if q[0] < 0.0:
            q = (-q[0], -q[1], -q[2], -q[3])
        self._state = StateNed(
            (pos[1], pos[0], -pos[2]), (vel[1], vel[0], -vel[2]), q, (om[0], -om[1], -om[2])
        )
        self._state_k = self.k
        return self._state

    def snapshot(self) -> Snapshot:
        s = self.state_ned()
        (vx, vy, vz), vp, inv_dt = self.x[VEL], self._vel_prev, 1.0 / self.dt
        a_enu = ((vx - vp[0]) * inv_dt, (vy - vp[1]) * inv_dt, (vz - vp[2]) * inv_dt)
        # specific force = R^T (a - g) in FLU, then FRD
        sf_enu = (a_enu[0], a_enu[1], a_enu[2] + self.params.gravity_m_s2)
        q_enu_flu = tuple(self.x[QUAT])
        sf_flu = quat_rotate(quat_conj(q_enu_flu), sf_enu)
        return Snapshot(
            self.t_s,
            s.pos_ned_m,
            s.vel_ned_m_s,
            s.q_ned_frd,
            s.omega_frd_rad_s,
            flu_to_frd(sf_flu),
            tuple(self.x[ROTORS]),
        )

    @property
    def landed(self) -> bool:
        return self.on_ground

    def landed_state(self) -> int:
        if self.on_ground:
            return LANDED_ON_GROUND
        if self.commander.is_taking_off():
            return LANDED_TAKEOFF
        if self.commander.is_landing():
            return LANDED_LANDING
        return LANDED_IN_AIR

    # ------------------------------------------------------------- inputs
    def submit_setpoint(self, sp: Setpoint) -> None:
        """A validated setpoint, applied now (the shell handles link latency)."""
        self.setpoint = sp
        self.commander.on_setpoint(self.t_s, sp)

    def apply_within_last_step(self, sp: Setpoint, elapsed_s: float) -> bool:
        """Real time: ``sp`` (already submitted) arrived ``elapsed_s`` into the
        physics step last integrated, whose end - the current state - the wall
        clock has not reached yet. A setpoint of a direct level (motors,
        thrust_torque) in OFFBOARD then takes effect at its arrival, as PX4's output
        drivers act on each new actuator setpoint: that step is integrated again,
        the earlier commands until the arrival and this one after it. False (the
        setpoint drives the next step) for the loop levels, outside OFFBOARD, or
        if the arrival is not inside the step."""
        cmd = self.commander
        if self._last_x0 is None or not (0.0 < elapsed_s < self.dt):
            return False
        if not (cmd.armed and cmd.mode is Mode.OFFBOARD):
            return False
        w_new = self.onboard.direct_rotor_speeds(sp)
        if w_new is None:
            return False
        x0, pieces, dist = self._last_x0, self._last_pieces, self.dist
        if pieces is None:
            pieces = [(0.0, self.w_cmd)]
        pieces = [p for p in pieces if p[0] < elapsed_s] + [(elapsed_s, w_new)]
        ends = [p[0] for p in pieces[1:]] + [self.dt]
        x, on_ground = x0, self.on_ground
        for (t_a, w), t_b in zip(pieces, ends, strict=True):
            x, on_ground = self.ground.step(x, w, t_b - t_a, dist)
        self._last_pieces = pieces
        self.x, self.on_ground, self.w_cmd = x, on_ground, w_new
        self._state_k = -1  # the cached NED state was of the replaced end state
        return True

    # --------------------------------------------------------------- step
    def step(self) -> None:
        """Integrate [t_k, t_k+1) and advance the FC rules to t_k+1."""
        cmd = self.commander
        sp = cmd.override_setpoint or self.setpoint  # ArduCopter's own targets first
        self.w_cmd = self.onboard.update(self.k, self.state_ned(), cmd, sp, self.on_ground)
        self._integrate()
        st = self.state_ned()  # of the new state: cached for the next step's loops
        cmd.update(self.k * self.dt, self.on_ground, st.pos_ned_m, yaw_of(st.q_ned_frd))

    def step_rotors(self, w_cmd: tuple[float, ...]) -> None:
        """Integrate [t_k, t_k+1) with rotor speed commands ``w_cmd`` [rad/s] (airframe
        order) from an external flight controller (the simulator backends: PX4 SITL,
        ArduPilot SITL). The same plant, ESC lag, ground contact and disturbances as
        :meth:`step`; the onboard emulation (commander, loops) is not run."""
        self.w_cmd = w_cmd
        self._integrate()

    def _integrate(self) -> None:
        """One physics step with the held command ``self.w_cmd``."""
        x = self.x
        if self._has_disturbances:
            self.dist = self.disturbances.sample(self.k * self.dt)
        self._last_x0, self._last_pieces = x, None
        x_next, self.on_ground = self.ground.step(x, self.w_cmd, self.dt, self.dist)
        if not math.isfinite(sum(x_next)):  # never happens with validated inputs
            raise FloatingPointError(f"non-finite plant state at t={self.t_s}")
        self._vel_prev = (x[3], x[4], x[5])  # x[VEL]
        self.x = x_next
        self.k += 1
