"""Setpoint ownership: who may steer the vehicle while it is in OFFBOARD (pure).

The rule (docs/sim_bridge.md, docs/safety.md):

- A source is a MAVLink (sysid, compid). The source whose DO_SET_MODE OFFBOARD is
  accepted becomes the **owner** (if the vehicle starts in OFFBOARD, the first source
  whose setpoint arrives is).
- While the vehicle is in OFFBOARD with an owner, from any other source:
  setpoints are ignored (not applied, and they do not refresh the offboard signal, so
  they cannot hold off the loss failsafe) and counted; mode changes other than Hold
  and Land (OFFBOARD, Takeoff), arming and SET_MESSAGE_INTERVAL are DENIED and
  counted. Hold, Land (DO_SET_MODE or NAV_LAND) and disarm (under the usual rules:
  on the ground, or forced) stay open to everyone, as a GCS can always take over
  on a real vehicle.
- Ownership ends when the vehicle leaves OFFBOARD for any reason: the owner or a GCS
  switched to Hold/Land, or the offboard-loss failsafe fired because the owner's
  setpoints stopped for COM_OF_LOSS_T ("lost"). Then anyone may claim it again.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.fc.modes import Mode

Source = tuple[int, int]
ALWAYS_ALLOWED_MODES = frozenset({Mode.HOLD, Mode.LAND})
# ``mode`` below: the PX4 Mode, or a bool "the vehicle is in its offboard mode"
# (PX4 OFFBOARD, ArduCopter GUIDED); ``new_mode``: a Mode, or a bool "a mode that stays
# open to everyone" (PX4 Hold/Land, ArduCopter LOITER/BRAKE/LAND/RTL)


def _offboard(mode: Mode | bool) -> bool:
    return mode if isinstance(mode, bool) else mode is Mode.OFFBOARD


@dataclass
class OwnershipStats:
    claims: int = 0
    releases: int = 0
    setpoints_refused: int = 0
    commands_refused: int = 0  # mode changes, arming, stream-rate changes


class SetpointOwnership:
    def __init__(self) -> None:
        self.owner: Source | None = None
        self.stats = OwnershipStats()

    def sync(self, mode: Mode | bool) -> None:
        """Release the owner once the vehicle is no longer in OFFBOARD."""
        if self.owner is not None and not _offboard(mode):
            self.owner = None
            self.stats.releases += 1

    def claim(self, src: Source) -> None:
        if self.owner != src:
            self.owner = src
            self.stats.claims += 1

    def foreign(self, src: Source, mode: Mode | bool) -> bool:
        """True if ``src`` is not the owner of an owned OFFBOARD (no counting)."""
        self.sync(mode)
        return self.owner is not None and src != self.owner

    def allows_setpoint(self, src: Source, mode: Mode | bool) -> bool:
        if _offboard(mode) and self.owner is None:
            self.claim(src)  # started in OFFBOARD: the first to send a setpoint
        if self.foreign(src, mode):
            self.stats.setpoints_refused += 1
            return False
        return True

    def allows_command(
        self, src: Source, mode: Mode | bool, new_mode: Mode | bool | None = None
    ) -> bool:
        """Arming, stream changes (``new_mode`` None) or a mode change to ``new_mode``."""
        always = new_mode is True or (
            isinstance(new_mode, Mode) and new_mode in ALWAYS_ALLOWED_MODES
        )
        if always or not self.foreign(src, mode):
            return True
        self.stats.commands_refused += 1
        return False
