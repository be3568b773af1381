"""MAVLink edge of the vehicle: codec, transport, impairment, telemetry, params, server."""
