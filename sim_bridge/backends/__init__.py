"""Simulator backends: more fronts on the one vehicle (plant, ESC, disturbances, noise).

``backend: mavlink`` (the default) is the PX4-like MAVLink vehicle of
sim_bridge/runner.py. The two here put a real autopilot in the loop instead of
the flight-controller emulation, as Gazebo or jMAVSim do:

- ``px4-sitl`` (px4_hil.py codec, px4_sitl.py shell): PX4's simulator_mavlink
  connects over TCP; HIL_SENSOR / HIL_GPS / HIL_STATE_QUATERNION out,
  HIL_ACTUATOR_CONTROLS in, lockstep;
- ``ardupilot-json`` (ardupilot_json.py codec, ardupilot_sitl.py shell): ArduPilot
  SITL ``--model JSON`` sends binary servo packets over UDP, answered by JSON
  state lines, lockstep on frame_count.

Both step :class:`sim_bridge.vehicle.Vehicle` with :meth:`Vehicle.step_rotors`
(the same plant as the MAVLink vehicle, without its FC emulation) and measure
it with sensors.py. docs/autopilots.md says how to run real firmware against them
and what was verified here.
"""

from __future__ import annotations

from sim_bridge.config import SimBridgeConfig


def make_runner(cfg: SimBridgeConfig):  # noqa: ANN201 - one of the two runner classes
    """The runner of ``cfg.backend`` (px4-sitl or ardupilot-json)."""
    if cfg.backend == "px4-sitl":
        from sim_bridge.backends.px4_sitl import Px4SitlRunner

        return Px4SitlRunner(cfg)
    if cfg.backend == "ardupilot-json":
        from sim_bridge.backends.ardupilot_sitl import ArduPilotJsonRunner

        return ArduPilotJsonRunner(cfg)
    raise ValueError(f"not a simulator backend: {cfg.backend!r}")
