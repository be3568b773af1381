"""ArduCopter parameter names for what the emulation has (units and ranges from the
``@Units`` / ``@Range`` of ArduPilot/ardupilot ArduCopter/Parameters.cpp, commit
00356e0e, libraries/AC_AttitudeControl/AC_AttitudeControl*.cpp,
libraries/AC_WPNav/AC_WPNav.cpp, libraries/AP_Motors/AP_MotorsMulticopter.cpp,
libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp; ArduCopter 4.5/4.6 names, the
SRn_ stream rates included).

ArduPilot sends integers as C-cast floats (no PARAM_ENCODE_BYTEWISE), answers a
PARAM_SET with a PARAM_VALUE on every link (param_index -1), silently ignores a NaN
or infinite value and answers a read-only parameter with "Param write denied
(NAME)" and the old value. It stores values outside a parameter's @Range; this
emulation refuses them the same way as read-only ones (a deviation, so that no
parameter can make the loops meaningless).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from sim_bridge.link.params import (
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT16,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParamDef,
    ParamTable,
)

if TYPE_CHECKING:
    from sim_bridge.fc.ardupilot_commander import ApParams
    from sim_bridge.vehicle import Vehicle

I8, I16, I32, F = (
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT16,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
)
# GCS_MAVLink_Parameters.cpp: the stream groups of SRn_ (index = GCS_MAVLINK::streams)
STREAM_GROUPS = ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1",
                 "EXTRA2", "EXTRA3", "PARAMS", "ADSB")  # fmt: skip
N_CHANNELS = 4  # SR0_ (GCS link) .. SR3_ here; ArduCopter has SR0_ .. SR6_


class ArduPilotParamTable(ParamTable):
    def set(self, name: str, wire_value: float) -> tuple[ParamDef | None, str | None]:
        d = self.by_name.get(name)
        if d is None or not math.isfinite(wire_value):
            return None, None  # GCS_Param.cpp handle_param_set: no answer
        d2, refusal = super().set(name, wire_value)
        if refusal:
            return d2, f"Param write denied ({name})"
        return d2, None


def build_table(
    ap: ApParams,
    vehicle: Vehicle,
    stream_rates: list[list[int]],
    extra: dict[str, float],
    sysid: int,
) -> ArduPilotParamTable:
    """The table, each entry bound to the live value it names. ``stream_rates``:
    SRn_ values per channel (changed by REQUEST_DATA_STREAM; a PARAM_SET takes effect
    at the next boot, as ArduPilot's @RebootRequired); ``extra``: the persona's own
    settings (ATC_*, ANGLE_MAX, ...), applied by the persona's apply_params."""

    def field(name: str) -> tuple[Callable[[], float], Callable[[float], None]]:
        return (lambda: getattr(ap, name)), (lambda v: setattr(ap, name, float(v)))

    def ext(name: str) -> tuple[Callable[[], float], Callable[[float], None]]:
        return (lambda: extra[name]), (lambda v: extra.__setitem__(name, float(v)))

    defs: list[ParamDef] = []

    def add(name: str, ptype: int, gs: tuple, lo: float, hi: float, choices=()) -> None:  # noqa: ANN001
        defs.append(ParamDef(name, ptype, gs[0], gs[1], lo, hi, tuple(choices)))

    # ATC_ (AC_AttitudeControl): angle P [1/s], rate limits [deg/s] (0: none), boost
    add("ATC_ANG_RLL_P", F, ext("ATC_ANG_RLL_P"), 3.0, 12.0)
    add("ATC_ANG_PIT_P", F, ext("ATC_ANG_PIT_P"), 3.0, 12.0)
    add("ATC_ANG_YAW_P", F, ext("ATC_ANG_YAW_P"), 3.0, 12.0)
    add("ATC_RATE_R_MAX", F, ext("ATC_RATE_R_MAX"), 0.0, 1080.0)
    add("ATC_RATE_P_MAX", F, ext("ATC_RATE_P_MAX"), 0.0, 1080.0)
    add("ATC_RATE_Y_MAX", F, ext("ATC_RATE_Y_MAX"), 0.0, 1080.0)
    add("ATC_ANGLE_BOOST", I8, ext("ATC_ANGLE_BOOST"), 0, 1, (0, 1))
    add("ANGLE_MAX", I16, ext("ANGLE_MAX"), 1000, 8000)  # cdeg
    # WPNAV_ (AC_WPNav) [cm/s]: GUIDED / LOITER / RTL speeds, the climb-rate scale
    add("WPNAV_SPEED", F, field("WPNAV_SPEED"), 20.0, 2000.0)
    add("WPNAV_SPEED_UP", F, field("WPNAV_SPEED_UP"), 10.0, 1000.0)
    add("WPNAV_SPEED_DN", F, field("WPNAV_SPEED_DN"), 10.0, 500.0)
    # PILOT_ [cm/s]: user takeoffs outside GUIDED
    add("PILOT_SPEED_UP", I16, field("PILOT_SPEED_UP"), 50, 500)
    add("PILOT_SPEED_DN", I16, field("PILOT_SPEED_DN"), 0, 500)
    # GUID_ (ModeGuided)
    add("GUID_TIMEOUT", F, field("GUID_TIMEOUT"), 0.1, 5.0)  # s
    add("GUID_OPTIONS", I32, field("GUID_OPTIONS"), 0, 255)  # bitmask; bit 3 emulated
    # LAND_ [cm/s, cm], RTL_ [cm], DISARM_DELAY [s]
    add("LAND_SPEED", I16, field("LAND_SPEED"), 30, 200)
    add("LAND_SPEED_HIGH", I16, field("LAND_SPEED_HIGH"), 0, 500)
    add("LAND_ALT_LOW", I16, field("LAND_ALT_LOW"), 100, 10000)
    add("RTL_ALT", I32, field("RTL_ALT"), 200, 300000)
    add("RTL_ALT_FINAL", I16, field("RTL_ALT_FINAL"), 0, 1000)
    add("DISARM_DELAY", I8, field("DISARM_DELAY"), 0, 127)
    # FS_GCS_ (events.cpp): 0 off, 1 RTL, 5 Land (the other actions are not emulated)
    add("FS_GCS_ENABLE", I8, field("FS_GCS_ENABLE"), 0, 5, (0, 1, 5))
    add("FS_GCS_TIMEOUT", F, field("FS_GCS_TIMEOUT"), 2.0, 120.0)  # s
    add("SYSID_MYGCS", I16, field("SYSID_MYGCS"), 1, 255)
    defs += _read_only_defs(vehicle, sysid)
    defs += _stream_rate_defs(stream_rates)
    return ArduPilotParamTable.from_defs(defs, bytewise=False, read_only_text="denied")


def _read_only_defs(vehicle: Vehicle, sysid: int) -> list[ParamDef]:
    """The read-only parameters (a PARAM_SET is denied)."""
    defs: list[ParamDef] = []

    def ro(name: str, ptype: int, get: Callable[[], float]) -> None:
        defs.append(ParamDef(name, ptype, get, None, -math.inf, math.inf))

    # read-only here: what the airframe is (ArduPilot learns MOT_THST_HOVER in flight
    # with MOT_HOVER_LEARN; here it is the exact m g / thrust_max of the vehicle)
    ro("MOT_THST_HOVER", F, lambda: vehicle.onboard.hover_thrust_norm)
    ro("SYSID_THISMAV", I16, lambda: sysid)
    ro("FRAME_CLASS", I8, lambda: 1)  # Quad
    ro("FRAME_TYPE", I8, lambda: 1)  # X
    ro("SCHED_LOOP_RATE", I16, lambda: 400)  # Hz: caps stream rates (GCS_Common.cpp)
    ro("ARMING_CHECK", I32, lambda: 1)  # all (MAVProxy warns when 0)
    return defs


def _stream_rate_defs(stream_rates: list[list[int]]) -> list[ParamDef]:
    """SRn_<group> [Hz] of each channel, bound to ``stream_rates``."""
    defs = []
    for ch in range(N_CHANNELS):
        for gi, group in enumerate(STREAM_GROUPS):
            row = stream_rates[ch]
            defs.append(ParamDef(
                f"SR{ch}_{group}", I16, (lambda r=row, i=gi: r[i]),
                (lambda v, r=row, i=gi: r.__setitem__(i, int(v))), 0, 50,
            ))  # fmt: skip
    return defs


def default_extra() -> dict[str, float]:
    """ArduCopter's defaults (AC_AttitudeControl_Multi.cpp, Parameters.cpp)."""
    return {
        "ATC_ANG_RLL_P": 4.5,
        "ATC_ANG_PIT_P": 4.5,
        "ATC_ANG_YAW_P": 4.5,
        "ATC_RATE_R_MAX": 0.0,
        "ATC_RATE_P_MAX": 0.0,
        "ATC_RATE_Y_MAX": 0.0,
        "ATC_ANGLE_BOOST": 1.0,
        "ANGLE_MAX": 3000.0,
    }


def apply_to_loops(ap: ApParams, extra: dict[str, float], vehicle: Vehicle) -> None:
    """Bring the shared loops up to date with the ArduCopter parameters: the angle P
    gains and rate limits (AttitudeControl), the tilt limit and the speed limits of
    the position and vertical controllers."""
    on = vehicle.onboard
    on.att_ctl.k = (extra["ATC_ANG_RLL_P"], extra["ATC_ANG_PIT_P"], extra["ATC_ANG_YAW_P"])
    lims = []
    for key, emul in zip(("ATC_RATE_R_MAX", "ATC_RATE_P_MAX", "ATC_RATE_Y_MAX"),
                         vehicle.max_rate_rad_s, strict=True):  # fmt: skip
        deg = extra[key]
        # 0: no limit in ArduCopter; the emulation keeps its own rate limits
        lims.append(min(math.radians(deg), emul) if deg > 0 else emul)
    on.att_ctl.max_rate = tuple(lims)
    g = dataclasses.replace(
        on.pos_ctl.g,
        max_tilt_rad=math.radians(extra["ANGLE_MAX"] * 0.01),
        max_speed_xy_m_s=ap.WPNAV_SPEED * 0.01,
        max_speed_up_m_s=ap.WPNAV_SPEED_UP * 0.01,
        max_speed_down_m_s=ap.WPNAV_SPEED_DN * 0.01,
    )
    on.pos_ctl.g = g
    on.vert_ctl.g = g
