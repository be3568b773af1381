"""Autopilot personas: how the one vehicle core speaks MAVLink.

A persona is the layer between the shared vehicle (plant, ground, disturbances,
onboard loops: sim_bridge/vehicle.py, fc/onboard.py, fc/loops.py) and the shared
link machinery (sim_bridge/link/server.py: ownership, TIMESYNC, PING, parameter
protocol, FTP, telemetry scheduling, STATUSTEXT chunking). It declares what
differs between autopilots, each in a small table or strategy:

- identity: the HEARTBEAT (autopilot, base_mode, custom_mode, system_status),
  AUTOPILOT_VERSION;
- modes and commands: the mode numbers, what DO_SET_MODE / arming / takeoff
  answer and the texts that go with them (the rules themselves are a commander in
  sim_bridge/fc/: fc/commander.py for PX4, fc/ardupilot_commander.py for ArduCopter);
- parameters: names, types, units, ranges, the INT encoding;
- streams: which messages exist, their default rates per link, how a client
  changes them;
- setpoint reading: which messages steer the vehicle and how their fields are
  read;
- the lockstep handshake: which messages carry each period's state.

``make_persona(name, server)`` builds one (``persona`` config key, ``--persona``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sim_bridge.link.server import VehicleServer
    from sim_bridge.personas.base import Persona

PERSONAS = ("px4", "ardupilot")


def make_persona(name: str, server: VehicleServer) -> Persona:
    if name == "ardupilot":
        from sim_bridge.personas.ardupilot import ArduPilotPersona

        return ArduPilotPersona(server)
    if name == "px4":
        from sim_bridge.personas.px4 import Px4Persona

        return Px4Persona(server)
    raise ValueError(f"unknown persona {name!r} (expected one of {', '.join(PERSONAS)})")
