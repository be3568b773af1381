"""Commander: arming, modes, offboard entry and loss failsafe, auto-disarm.

A pure state machine driven by the vehicle time ``t`` [s] that callers pass
in (no clock inside). Each request returns an :class:`Outcome` with the
MAV_RESULT and, for every denial and failsafe, the STATUSTEXT to send.
PX4 rules (Commander.cpp, offboardCheck.cpp):

- OFFBOARD is entered (and armed in) only while the newest offboard setpoint
  is younger than COM_OF_LOSS_T; otherwise TEMPORARILY_REJECTED.
- In OFFBOARD, no setpoint for COM_OF_LOSS_T -> failsafe: Hold or Land
  (COM_OBL_RC_ACT 5 / 4), STATUSTEXT, system_status CRITICAL until the next
  mode change.
- Auto-disarm: landed for COM_DISARM_LAND after a flight, or armed on the
  ground without taking off for COM_DISARM_PRFLT (0 disables either).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.fc.modes import Mode

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_NOTICE = 5
SEVERITY_INFO = 6

Vec3 = tuple[float, float, float]


@dataclass
class FcParams:
    """The FC parameters that PARAM_SET changes at run time."""

    offboard_loss_timeout_s: float
    offboard_loss_action: str  # "hold" | "land"
    disarm_after_land_s: float
    disarm_preflight_s: float
    takeoff_altitude_m: float
    takeoff_speed_m_s: float
    land_speed_m_s: float


@dataclass(frozen=True)
class Outcome:
    result: int
    text: tuple[int, str] | None = None  # (severity, STATUSTEXT)

    @property
    def accepted(self) -> bool:
        return self.result == MAV_RESULT_ACCEPTED


class Commander:
    override_setpoint = None  # PX4 flies the client's setpoint only (fc/onboard.py)

    def __init__(
        self,
        params: FcParams,
        pos_ned_m: Vec3,
        yaw_rad: float,
        *,
        armed: bool = False,
        mode: Mode = Mode.HOLD,
        t: float = 0.0,
        airborne: bool = False,
    ) -> None:
        self.params = params
        self.armed = armed
        self.mode = mode
        self.failsafe = False
        self.hold_pos_ned_m: Vec3 = pos_ned_m
        self.hold_yaw_rad = yaw_rad
        self.takeoff_z_ned_m = pos_ned_m[2]
        self.last_setpoint_t: float | None = None
        self.armed_at_t = t
        self.landed_since_t: float | None = None if airborne else t
        self.has_flown = airborne
        self.events: list[tuple[int, str]] = []

    # ----------------------------------------------------------- queries
    @property
    def custom_mode(self) -> int:
        return self.mode.custom_mode

    @property
    def mode_label(self) -> str:
        return self.mode.label

    @property
    def in_offboard(self) -> bool:
        return self.mode is Mode.OFFBOARD

    def is_taking_off(self) -> bool:
        return self.mode is Mode.TAKEOFF

    def is_landing(self) -> bool:
        return self.mode is Mode.LAND

    def offboard_signal_ok(self, t: float) -> bool:
        return (
            self.last_setpoint_t is not None
            and t - self.last_setpoint_t < self.params.offboard_loss_timeout_s
        )

    def arming_denial(self, t: float, landed: bool) -> str | None:
        """Why arming would be refused now, or None."""
        if not landed:
            return "Arming denied: vehicle not landed"
        if self.mode is Mode.LAND:
            return "Arming denied: not in an armable mode (Land)"
        if self.mode is Mode.OFFBOARD and not self.offboard_signal_ok(t):
            return "Arming denied: no offboard signal"
        return None

    # ---------------------------------------------------------- requests
    def on_setpoint(self, t: float, sp: object = None) -> None:
        self.last_setpoint_t = t

    def arm(self, t: float, landed: bool, force: bool = False) -> Outcome:
        if self.armed:
            return Outcome(MAV_RESULT_ACCEPTED)
        reason = None if force else self.arming_denial(t, landed)
        if reason:
            return Outcome(MAV_RESULT_TEMPORARILY_REJECTED, (SEVERITY_CRITICAL, reason))
        self.armed = True
        self.armed_at_t = t
        self.has_flown = not landed
        return Outcome(MAV_RESULT_ACCEPTED, (SEVERITY_INFO, "Armed"))

    def disarm(self, t: float, landed: bool, force: bool = False) -> Outcome:
        if not self.armed:
            return Outcome(MAV_RESULT_ACCEPTED)
        if not landed and not force:
            return Outcome(
                MAV_RESULT_TEMPORARILY_REJECTED,
                (SEVERITY_CRITICAL, "Disarming denied: not landed"),
            )
        self.armed = False
        return Outcome(MAV_RESULT_ACCEPTED, (SEVERITY_INFO, "Disarmed"))

    def set_mode(self, t: float, mode: Mode, pos_ned_m: Vec3, yaw_rad: float) -> Outcome:
        if mode is Mode.OFFBOARD and not self.offboard_signal_ok(t):
            return Outcome(
                MAV_RESULT_TEMPORARILY_REJECTED,
                (SEVERITY_CRITICAL, "Switching to Offboard denied: no offboard signal"),
            )
        if mode is Mode.TAKEOFF:
            return self.takeoff(t, None, pos_ned_m, yaw_rad)
        self._enter(mode, pos_ned_m, yaw_rad)
        return Outcome(MAV_RESULT_ACCEPTED)

    def takeoff(
        self, t: float, altitude_rel_m: float | None, pos_ned_m: Vec3, yaw_rad: float
    ) -> Outcome:
        if not self.armed:
            return Outcome(
                MAV_RESULT_TEMPORARILY_REJECTED, (SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            )
        alt = self.params.takeoff_altitude_m if altitude_rel_m is None else altitude_rel_m
        self._enter(Mode.TAKEOFF, pos_ned_m, yaw_rad)
        self.takeoff_z_ned_m = pos_ned_m[2] - alt
        return Outcome(MAV_RESULT_ACCEPTED)

    def _enter(self, mode: Mode, pos_ned_m: Vec3, yaw_rad: float) -> None:
        if mode is not Mode.OFFBOARD or self.mode is not Mode.OFFBOARD:
            self.hold_pos_ned_m = pos_ned_m
            self.hold_yaw_rad = yaw_rad
        self.mode = mode
        self.failsafe = False

    # ------------------------------------------------------------ update
    def update(self, t: float, landed: bool, pos_ned_m: Vec3, yaw_rad: float) -> None:
        """Advance the rules to time t; STATUSTEXTs accumulate in ``events``."""
        p = self.params
        if self.mode is Mode.OFFBOARD and not self.offboard_signal_ok(t):
            action = Mode.LAND if p.offboard_loss_action == "land" else Mode.HOLD
            self._enter(action, pos_ned_m, yaw_rad)
            self.failsafe = True
            self.events.append(
                (SEVERITY_CRITICAL, f"Failsafe: offboard signal lost, switching to {action.label}")
            )
        if self.mode is Mode.TAKEOFF and pos_ned_m[2] <= self.takeoff_z_ned_m + 0.1:
            self._enter(Mode.HOLD, (pos_ned_m[0], pos_ned_m[1], self.takeoff_z_ned_m), yaw_rad)
        if landed:
            if self.landed_since_t is None:
                self.landed_since_t = t
        else:
            self.landed_since_t = None
            if self.armed:
                self.has_flown = True
        if self.armed and landed:
            since = max(self.landed_since_t, self.armed_at_t)
            if self.has_flown and p.disarm_after_land_s > 0 and t - since >= p.disarm_after_land_s:
                self.armed = False
                self.events.append((SEVERITY_INFO, "Disarmed: landed"))
            elif (
                not self.has_flown
                and p.disarm_preflight_s > 0
                and t - since >= p.disarm_preflight_s
            ):
                self.armed = False
                self.events.append((SEVERITY_INFO, "Disarmed: no takeoff"))
        if not self.armed and self.mode is Mode.TAKEOFF:
            self._enter(Mode.HOLD, pos_ned_m, yaw_rad)

    def drain_events(self) -> list[tuple[int, str]]:
        out, self.events = self.events, []
        return out
