"""The MAVLink side of offboard: codec (sans-I/O), transports, telemetry
decoding, setpoint encoding and the session state machine."""
