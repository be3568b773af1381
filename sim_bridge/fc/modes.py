"""PX4 flight modes and their custom_mode encoding (px4_custom_mode.h)."""

from __future__ import annotations

import enum

MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO = 1, 2, 3, 4
MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = 5, 6, 7
AUTO_READY, AUTO_TAKEOFF, AUTO_LOITER, AUTO_MISSION, AUTO_RTL, AUTO_LAND = 1, 2, 3, 4, 5, 6


class Mode(enum.Enum):
    """Modes the vehicle flies; value = (main_mode, sub_mode)."""

    HOLD = (MAIN_AUTO, AUTO_LOITER)
    LAND = (MAIN_AUTO, AUTO_LAND)
    TAKEOFF = (MAIN_AUTO, AUTO_TAKEOFF)
    OFFBOARD = (MAIN_OFFBOARD, 0)

    @property
    def custom_mode(self) -> int:
        return _CUSTOM_MODE[self._name_]  # a dict lookup: read for every HEARTBEAT check

    @property
    def label(self) -> str:
        return _LABEL[self._name_]  # a dict lookup: read for every truth row


def _px4_custom_mode(main: int, sub: int) -> int:
    """px4_custom_mode.h: main mode in byte 2, sub mode in byte 3."""
    return (main << 16) | (sub << 24)


_CUSTOM_MODE = {m.name: _px4_custom_mode(*m.value) for m in Mode}
_LABEL = {"HOLD": "Hold", "LAND": "Land", "TAKEOFF": "Takeoff", "OFFBOARD": "Offboard"}


def mode_from_px4(main_mode: int, sub_mode: int) -> Mode | None:
    """DO_SET_MODE p2/p3 -> Mode, or None for a PX4 mode this vehicle does not fly."""
    if main_mode == MAIN_OFFBOARD:
        return Mode.OFFBOARD
    if main_mode == MAIN_AUTO:
        return {AUTO_LOITER: Mode.HOLD, AUTO_LAND: Mode.LAND, AUTO_TAKEOFF: Mode.TAKEOFF}.get(
            sub_mode
        )
    return None


def mode_from_custom_mode(custom_mode: int) -> Mode | None:
    return mode_from_px4((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
