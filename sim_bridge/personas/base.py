"""The persona interface (sim_bridge/personas/__init__.py explains the split)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim_bridge.fc.commander import MAV_RESULT_UNSUPPORTED
from sim_bridge.link.codec import mavlink

if TYPE_CHECKING:
    from sim_bridge.fc import setpoints as sp
    from sim_bridge.link.params import ParamDef, ParamTable
    from sim_bridge.link.server import VehicleServer
    from sim_bridge.link.telemetry import Status, TelemetryBuilder, TelemetryScheduler

M = mavlink


class Persona:
    """What a persona declares; the shared server calls these."""

    name = "base"
    # the messages that steer the vehicle (answer a lockstep step) and their ids
    setpoint_types: frozenset[str] = frozenset()
    setpoint_ids: frozenset[int] = frozenset()
    # ids the server acts on at all (others are ignored, and may be fast-dropped)
    handled_ids: frozenset[int] = frozenset()
    # lockstep: the messages of every period, in this order (docs/sim_bridge.md)
    handshake_ids: tuple[int, ...] = ()
    # with signing: unsigned message ids still accepted
    unsigned_allowed_ids: frozenset[int] = frozenset()

    def __init__(self, server: VehicleServer) -> None:
        self.server = server

    # identity, status, streams, parameters
    builder: TelemetryBuilder
    params: ParamTable

    def status(self) -> Status:
        raise NotImplementedError

    def link_schedule(self, gcs: bool) -> TelemetryScheduler:
        raise NotImplementedError

    def link_created(self, addr: object, sched: TelemetryScheduler) -> None:
        """A new peer link (its schedule made by link_schedule)."""

    # inbound
    def read_setpoint(self, msg: M.MAVLink_message, mtype: str) -> sp.Setpoint | None:
        """The validated setpoint of a setpoint message (None: ignored or dropped)."""
        raise NotImplementedError

    def command(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        """Answer a COMMAND_LONG/INT addressed to the vehicle (ACK + texts): the
        persona's handler for it (``_commands``), or, for a command it does not
        answer, MAV_RESULT_UNSUPPORTED (counted in the server's statistics)."""
        handler = self._commands.get(command)
        if handler is None:
            self.server.stats.unsupported_commands += 1
            self.server.ack(msg, command, MAV_RESULT_UNSUPPORTED)
        else:
            handler(msg, command, p, t)

    @property
    def _commands(self) -> dict:
        """Command id -> handler(msg, command, params, t): one method per command."""
        raise NotImplementedError

    def handle_other(self, msg: M.MAVLink_message, mtype: str, t: float) -> None:
        """Messages only this persona acts on (none by default)."""

    def param_set_reply(self, d: ParamDef) -> None:
        """The PARAM_VALUE answering a PARAM_SET (changed or not)."""
        raise NotImplementedError

    def is_lockstep_tick(self, msg: M.MAVLink_message) -> bool:
        """Lockstep: does ``msg`` answer the step although it is no setpoint?"""
        return False

    def apply_params(self) -> None:
        """A parameter changed: bring the vehicle's live settings up to date."""
