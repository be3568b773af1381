"""ArduCopter's flight modes, arming and GUIDED rules as a pure state machine.

Driven by the vehicle time ``t`` [s] like the PX4 commander (fc/commander.py) and
read by the same onboard loops (fc/onboard.py) through the same fields: ``mode``
is the loops' behaviour (Hold: position hold at ``hold_pos_ned_m``, Land, Takeoff,
Offboard: follow the setpoint), ``override_setpoint`` replaces the client's
setpoint where ArduCopter flies its own (ALT_HOLD, STABILIZE, a GUIDED angle
timeout). ``ap_mode`` is the ArduCopter mode number the HEARTBEAT carries.

Sources (ArduPilot/ardupilot as stored in the code index, 2025 master unless
named): ArduCopter/mode.h (commit 00639057: mode numbers, ``allows_arming``,
``requires_GPS``), ArduCopter/mode.cpp (``Copter::set_mode``, ``mode_change_failed``:
"Mode change to %s failed: %s"), ArduCopter/mode_guided.cpp (commit 00132531:
submodes, ``get_timeout_ms`` = max(GUID_TIMEOUT, 0.1) s, ``angle_control_run``
levels the vehicle and holds its altitude after the timeout, ``init(true)`` stops
it), ArduCopter/AP_Arming_Copter.cpp (commit 0139b953: "%s mode not armable",
"Arming motors"/"Disarming motors" in SITL, no disarm in the air from a GCS),
libraries/AP_Arming/AP_Arming.cpp (``check_failed``: "PreArm: " / "Arm: " prefix,
severity CRITICAL), ArduCopter/mode_land.cpp (LAND disarms on touchdown),
ArduCopter/Parameters.cpp (commit 00356e0e: DISARM_DELAY, LAND_*, WPNAV/PILOT
speeds, GUID_*, FS_GCS_*, RTL_*).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from sim_bridge.fc.commander import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_FAILED,
    SEVERITY_CRITICAL,
    SEVERITY_INFO,
    SEVERITY_WARNING,
    Outcome,
)
from sim_bridge.fc.modes import Mode
from sim_bridge.fc.setpoints import (
    AttitudeClimbSetpoint,
    AttitudeSetpoint,
    GuidedStop,
    PositionSetpoint,
    RatesSetpoint,
    Setpoint,
)

Vec3 = tuple[float, float, float]


class ApMode(enum.IntEnum):
    """ArduCopter ``Mode::Number`` (ArduCopter/mode.h)."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    CIRCLE = 7
    LAND = 9
    DRIFT = 11
    SPORT = 13
    FLIP = 14
    AUTOTUNE = 15
    POSHOLD = 16
    BRAKE = 17
    THROW = 18
    AVOID_ADSB = 19
    GUIDED_NOGPS = 20
    SMART_RTL = 21
    FLOWHOLD = 22
    FOLLOW = 23
    ZIGZAG = 24
    SYSTEMID = 25
    AUTOROTATE = 26
    AUTO_RTL = 27
    TURTLE = 28


# Mode::name() of each mode (the texts of "Mode change to %s failed")
MODE_NAMES: dict[ApMode, str] = {m: m.name for m in ApMode}
MODE_NAMES[ApMode.SMART_RTL] = "SMARTRTL"
MODE_NAMES[ApMode.AUTO_RTL] = "AUTO RTL"
# the modes this emulation flies (AUTO: entered only disarmed, it has no mission)
EMULATED = frozenset(
    {
        ApMode.STABILIZE,
        ApMode.ALT_HOLD,
        ApMode.AUTO,
        ApMode.GUIDED,
        ApMode.LOITER,
        ApMode.RTL,
        ApMode.LAND,
        ApMode.BRAKE,
    }
)
# allows_arming(GCS) in mode.h: AUTO only with AUTO_OPTIONS bit 0 (not emulated)
ARMABLE = frozenset({ApMode.STABILIZE, ApMode.ALT_HOLD, ApMode.GUIDED, ApMode.LOITER})
# has_user_takeoff(must_navigate): GUIDED always, ALT_HOLD only without navigation
# (a NAV_TAKEOFF with param3 = 0 must navigate), LOITER always
USER_TAKEOFF = {ApMode.GUIDED: True, ApMode.LOITER: True, ApMode.ALT_HOLD: False}
LEVEL = (1.0, 0.0, 0.0, 0.0)


class Guided(enum.Enum):
    """ModeGuided::SubMode."""

    TAKEOFF = "takeoff"
    POS = "pos"
    VELACCEL = "velaccel"
    ACCEL = "accel"
    POSVELACCEL = "posvelaccel"
    ANGLE = "angle"


@dataclass
class ApParams:
    """The ArduCopter parameters the emulation uses, in ArduPilot's units (the
    names in docs/sim_bridge.md); PARAM_SET changes them at run time."""

    GUID_TIMEOUT: float = 3.0  # s
    GUID_OPTIONS: int = 0  # bit 3 (8): SET_ATTITUDE_TARGET thrust is thrust
    WPNAV_SPEED: float = 1000.0  # cm/s
    WPNAV_SPEED_UP: float = 250.0  # cm/s
    WPNAV_SPEED_DN: float = 150.0  # cm/s
    PILOT_SPEED_UP: float = 250.0  # cm/s
    PILOT_SPEED_DN: float = 0.0  # cm/s, 0: PILOT_SPEED_UP
    LAND_SPEED: float = 50.0  # cm/s
    LAND_SPEED_HIGH: float = 0.0  # cm/s, 0: WPNAV_SPEED_DN
    LAND_ALT_LOW: float = 1000.0  # cm
    RTL_ALT: float = 1500.0  # cm
    RTL_ALT_FINAL: float = 0.0  # cm, 0: land
    DISARM_DELAY: float = 10.0  # s, 0: off
    FS_GCS_ENABLE: int = 0  # 0 off, 1 RTL, 5 Land (others refused here)
    FS_GCS_TIMEOUT: float = 5.0  # s
    SYSID_MYGCS: int = 255


class _SpeedView:
    """What the shared loops read as ``cmd.params``: the land and takeoff speeds
    [m/s] in effect (ArduCopter's LAND_SPEED_HIGH above LAND_ALT_LOW, LAND_SPEED
    below; WPNAV_SPEED_UP for GUIDED takeoffs, PILOT_SPEED_UP otherwise)."""

    def __init__(self) -> None:
        self.land_speed_m_s = 0.5
        self.takeoff_speed_m_s = 2.5


class ArduCopterCommander:
    def __init__(
        self,
        params: ApParams,
        pos_ned_m: Vec3,
        yaw_rad: float,
        home_ned_m: Vec3,
        *,
        armed: bool = False,
        ap_mode: ApMode = ApMode.STABILIZE,
        t: float = 0.0,
        airborne: bool = False,
        hover_thrust_norm: float = 0.5,
    ) -> None:
        self.ap = params
        self.params = _SpeedView()
        self.home_ned_m = home_ned_m
        self.hover_thrust_norm = hover_thrust_norm
        self.armed = armed
        self.ap_mode = ap_mode
        self.mode = Mode.HOLD
        self.failsafe = False  # a GCS failsafe is on (system_status CRITICAL)
        self.hold_pos_ned_m: Vec3 = pos_ned_m
        self.hold_yaw_rad = yaw_rad
        self.takeoff_z_ned_m = pos_ned_m[2]
        self.override_setpoint: Setpoint | None = None
        self.guided: Guided = Guided.VELACCEL
        self.guided_update_t = t  # the last target of the current GUIDED submode
        self.guided_timed_out = False
        self.last_setpoint_t: float | None = None
        self.taking_off = False  # a user takeoff (NAV_TAKEOFF) is climbing
        self.rtl_phase: str | None = None  # climb, return, land
        self.landed_since_t: float | None = None if airborne else t
        self.armed_at_t = t
        self.gcs_seen_t: float | None = None  # the last HEARTBEAT of SYSID_MYGCS
        self.events: list[tuple[int, str]] = []
        self._enter(ap_mode, pos_ned_m, yaw_rad, t)

    # ------------------------------------------------------------ queries
    @property
    def custom_mode(self) -> int:
        return int(self.ap_mode)

    @property
    def mode_label(self) -> str:
        return MODE_NAMES[self.ap_mode]

    @property
    def in_offboard(self) -> bool:
        """GUIDED: the mode in which offboard setpoints are followed."""
        return self.ap_mode is ApMode.GUIDED

    @property
    def use_thrust(self) -> bool:
        """GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is thrust, not climb rate."""
        return bool(int(self.ap.GUID_OPTIONS) & 8)

    def guided_timeout_s(self) -> float:
        return max(self.ap.GUID_TIMEOUT, 0.1)  # ModeGuided::get_timeout_ms

    def arming_denial(self, t: float, landed: bool) -> str | None:
        """The "Arm: ..." text arming would fail with now, or None."""
        if self.ap_mode not in ARMABLE:
            return f"Arm: {MODE_NAMES[self.ap_mode]} mode not armable"
        return None

    def is_taking_off(self) -> bool:
        return self.taking_off

    def is_landing(self) -> bool:
        return self.ap_mode is ApMode.LAND or self.rtl_phase == "land"

    # ----------------------------------------------------------- requests
    def on_setpoint(self, t: float, sp: Setpoint | None = None) -> None:
        """A setpoint accepted in GUIDED (the persona only passes those)."""
        self.last_setpoint_t = t
        if self.ap_mode is not ApMode.GUIDED or sp is None:
            return
        self.override_setpoint = None
        self.guided_timed_out = False
        self.guided_update_t = t
        if isinstance(sp, GuidedStop):
            self._guided_stop(None)
            return
        self.taking_off = False
        if isinstance(sp, (AttitudeSetpoint, RatesSetpoint, AttitudeClimbSetpoint)):
            self.guided = Guided.ANGLE
        elif isinstance(sp, PositionSetpoint):
            has_pos = sp.pos_ned_m[0] is not None
            has_vel = sp.vel_ned_m_s[0] is not None
            if has_pos and has_vel:
                self.guided = Guided.POSVELACCEL
            elif has_pos:
                self.guided = Guided.POS
            else:
                self.guided = Guided.VELACCEL
        self.mode = Mode.OFFBOARD

    def on_gcs_heartbeat(self, t: float, sysid: int) -> None:
        if sysid == int(self.ap.SYSID_MYGCS):
            self.gcs_seen_t = t

    def arm(self, t: float, landed: bool, force: bool = False) -> Outcome:
        """MAV_CMD_COMPONENT_ARM_DISARM 1 (GCS_Common.cpp): ACCEPTED or FAILED."""
        if self.armed:
            return Outcome(MAV_RESULT_ACCEPTED)
        reason = None if force else self.arming_denial(t, landed)
        if reason:
            return Outcome(MAV_RESULT_FAILED, (SEVERITY_CRITICAL, reason))
        self.armed = True
        self.armed_at_t = t
        return Outcome(MAV_RESULT_ACCEPTED, (SEVERITY_INFO, "Arming motors"))

    def disarm(self, t: float, landed: bool, force: bool = False) -> Outcome:
        """From a GCS: refused (FAILED, no text) in the air unless forced."""
        if not self.armed:
            return Outcome(MAV_RESULT_ACCEPTED)
        if not landed and not force:
            return Outcome(MAV_RESULT_FAILED)
        self._disarm()
        return Outcome(MAV_RESULT_ACCEPTED, (SEVERITY_INFO, "Disarming motors"))

    def set_mode(self, t: float, number: int, pos_ned_m: Vec3, yaw_rad: float) -> Outcome:
        """Copter::set_mode from a GCS: ACCEPTED, or FAILED with ArduCopter's text."""
        try:
            mode = ApMode(number)
        except ValueError:
            return Outcome(MAV_RESULT_FAILED, (SEVERITY_WARNING, f"No such mode {number}"))
        if mode is self.ap_mode:
            return Outcome(MAV_RESULT_ACCEPTED)
        name = MODE_NAMES[mode]
        if mode not in EMULATED:
            text = f"Mode change to {name} failed: not emulated"
            return Outcome(MAV_RESULT_FAILED, (SEVERITY_WARNING, text))
        if mode is ApMode.AUTO and self.armed:  # ModeAuto::init: no mission here
            self.events.append((SEVERITY_CRITICAL, "Auto: Missing Takeoff Cmd"))
            text = "Mode change to AUTO failed: init failed"
            return Outcome(MAV_RESULT_FAILED, (SEVERITY_WARNING, text))
        self._enter(mode, pos_ned_m, yaw_rad, t)
        self.failsafe = False
        return Outcome(MAV_RESULT_ACCEPTED)

    def takeoff(self, t: float, alt_above_home_m: float, pos_ned_m: Vec3, landed: bool,
                must_navigate: bool) -> Outcome:  # fmt: skip
        """MAV_CMD_NAV_TAKEOFF (Mode::do_user_takeoff): armed, landed, a mode with a
        user takeoff, a target above the current height; else FAILED."""
        height = self.home_ned_m[2] - pos_ned_m[2]
        allowed = USER_TAKEOFF.get(self.ap_mode)
        if (
            not self.armed
            or not landed
            or allowed is None
            or (must_navigate and not allowed)
            or not math.isfinite(alt_above_home_m)
            or alt_above_home_m <= height
        ):
            return Outcome(MAV_RESULT_FAILED)
        self.override_setpoint = None
        self.taking_off = True
        if self.ap_mode is ApMode.GUIDED:
            self.guided = Guided.TAKEOFF
            self.params.takeoff_speed_m_s = self.ap.WPNAV_SPEED_UP * 0.01
        else:
            self.params.takeoff_speed_m_s = self.ap.PILOT_SPEED_UP * 0.01
        self.hold_pos_ned_m = pos_ned_m
        self.takeoff_z_ned_m = self.home_ned_m[2] - alt_above_home_m
        self.mode = Mode.TAKEOFF
        return Outcome(MAV_RESULT_ACCEPTED)

    # ------------------------------------------------------------ update
    def update(self, t: float, landed: bool, pos_ned_m: Vec3, yaw_rad: float) -> None:
        """Advance the rules to time t; STATUSTEXTs accumulate in ``events``."""
        ap = self.ap
        height_m = self.home_ned_m[2] - pos_ned_m[2]
        fast = ap.LAND_SPEED_HIGH if ap.LAND_SPEED_HIGH > 0 else ap.WPNAV_SPEED_DN
        self.params.land_speed_m_s = (ap.LAND_SPEED if height_m < ap.LAND_ALT_LOW * 0.01
                                      else fast) * 0.01  # fmt: skip
        if self.mode is Mode.TAKEOFF and pos_ned_m[2] <= self.takeoff_z_ned_m + 0.1:
            self._takeoff_done(pos_ned_m, yaw_rad)
        if self.ap_mode is ApMode.GUIDED and self.armed:
            self._guided_timeout(t, pos_ned_m, yaw_rad)
        if self.ap_mode is ApMode.RTL and self.armed:
            self._rtl(pos_ned_m, yaw_rad)
        gcs = self.gcs_seen_t
        if self.armed and not landed and ap.FS_GCS_ENABLE and not self.failsafe and gcs is not None:
            # Copter::failsafe_gcs_check (events.cpp): only once SYSID_MYGCS was seen
            if t - gcs > ap.FS_GCS_TIMEOUT:
                action = ApMode.LAND if int(ap.FS_GCS_ENABLE) == 5 else ApMode.RTL
                self._enter(action, pos_ned_m, yaw_rad, t)
                self.failsafe = True
                self.events.append((SEVERITY_WARNING, "GCS Failsafe"))
        if landed:
            if self.landed_since_t is None:
                self.landed_since_t = t
        else:
            self.landed_since_t = None
        if self.armed and landed:
            since = max(self.landed_since_t, self.armed_at_t)
            if self.is_landing() and not self.taking_off:
                self._disarm()  # ModeLand: disarm once the land detector says landed
                self.events.append((SEVERITY_INFO, "Disarming motors"))
            elif ap.DISARM_DELAY > 0 and t - since >= ap.DISARM_DELAY and not self.taking_off:
                self._disarm()  # auto_disarm_check
                self.events.append((SEVERITY_INFO, "Disarming motors"))

    def drain_events(self) -> list[tuple[int, str]]:
        out, self.events = self.events, []
        return out

    # ------------------------------------------------------------ helpers
    def _disarm(self) -> None:
        self.armed = False
        self.taking_off = False
        self.failsafe = False
        if self.rtl_phase is not None:
            self.rtl_phase = None
        if self.mode is Mode.TAKEOFF:
            self.mode = Mode.HOLD

    def _enter(self, mode: ApMode, pos_ned_m: Vec3, yaw_rad: float, t: float) -> None:
        """Mode::init of each emulated mode."""
        self.ap_mode = mode
        self.override_setpoint = None
        self.taking_off = False
        self.rtl_phase = None
        self.guided_timed_out = False
        self.hold_pos_ned_m = pos_ned_m
        self.hold_yaw_rad = yaw_rad
        if mode is ApMode.GUIDED:
            self._guided_stop(t)  # init: velaccel with zero targets
        elif mode is ApMode.LAND:
            self.mode = Mode.LAND
        elif mode is ApMode.RTL:
            self.rtl_phase = "climb"
            rtl_z = self.home_ned_m[2] - self.ap.RTL_ALT * 0.01
            self.takeoff_z_ned_m = min(pos_ned_m[2], rtl_z)
            self.params.takeoff_speed_m_s = self.ap.WPNAV_SPEED_UP * 0.01
            self.mode = Mode.TAKEOFF
        elif mode is ApMode.ALT_HOLD:  # no RC: sticks centred -> level, climb 0
            self.mode = Mode.OFFBOARD
            self.override_setpoint = AttitudeClimbSetpoint(_yaw_q(yaw_rad), (0.0, 0.0, 0.0), 0.0)
        elif mode is ApMode.STABILIZE:  # no RC: throttle stick at zero
            self.mode = Mode.OFFBOARD
            self.override_setpoint = AttitudeSetpoint(_yaw_q(yaw_rad), 0.0, 0.0)
        else:  # LOITER, BRAKE, AUTO (no mission: it only sits disarmed)
            self.mode = Mode.HOLD

    def _guided_stop(self, t: float | None) -> None:
        self.guided = Guided.VELACCEL
        self.mode = Mode.HOLD
        self.override_setpoint = None

    def _guided_timeout(self, t: float, pos_ned_m: Vec3, yaw_rad: float) -> None:
        """No target for GUID_TIMEOUT: angle control levels the vehicle and holds its
        altitude (climb rate 0); velocity/acceleration control stops; a position
        target is held (no timeout)."""
        if self.guided_timed_out or t - self.guided_update_t <= self.guided_timeout_s():
            return
        if self.guided is Guided.ANGLE:
            self.guided_timed_out = True
            self.override_setpoint = AttitudeClimbSetpoint(_yaw_q(yaw_rad), (0.0, 0.0, 0.0), 0.0)
        elif self.guided in (Guided.VELACCEL, Guided.ACCEL, Guided.POSVELACCEL) and (
            self.mode is Mode.OFFBOARD
        ):
            self.guided_timed_out = True
            self.hold_pos_ned_m, self.hold_yaw_rad = pos_ned_m, yaw_rad
            self.mode = Mode.HOLD

    def _takeoff_done(self, pos_ned_m: Vec3, yaw_rad: float) -> None:
        hold = (pos_ned_m[0], pos_ned_m[1], self.takeoff_z_ned_m)
        self.taking_off = False
        if self.ap_mode is ApMode.RTL:
            return  # the RTL phases go on (_rtl)
        if self.ap_mode is ApMode.ALT_HOLD:
            self.mode = Mode.OFFBOARD
            self.override_setpoint = AttitudeClimbSetpoint(_yaw_q(yaw_rad), (0.0, 0.0, 0.0), 0.0)
            return
        self.hold_pos_ned_m = hold  # GUIDED (TakeOff holds there), LOITER
        self.mode = Mode.HOLD

    def _rtl(self, pos_ned_m: Vec3, yaw_rad: float) -> None:
        """RTL: climb to RTL_ALT (if lower), return above home, land (RTL_ALT_FINAL 0)."""
        hx, hy, _hz = self.home_ned_m
        if self.rtl_phase == "climb" and pos_ned_m[2] <= self.takeoff_z_ned_m + 0.1:
            self.rtl_phase = "return"
            self.hold_pos_ned_m = (hx, hy, self.takeoff_z_ned_m)
            self.mode = Mode.HOLD
        elif self.rtl_phase == "return" and math.hypot(pos_ned_m[0] - hx, pos_ned_m[1] - hy) < 0.5:
            if self.ap.RTL_ALT_FINAL > 0:
                self.hold_pos_ned_m = (hx, hy, self.home_ned_m[2] - self.ap.RTL_ALT_FINAL * 0.01)
                self.rtl_phase = "final"
            else:
                self.rtl_phase = "land"
                self.hold_pos_ned_m = (hx, hy, pos_ned_m[2])
                self.mode = Mode.LAND


def _yaw_q(yaw_rad: float) -> tuple[float, float, float, float]:
    """Level attitude with this yaw (q_ned_frd)."""
    return (math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad))
