"""What both ends of the MAVLink wire must agree on, pure (bytes and numbers in and out).

- :mod:`quadcore.wire.datagram`: the MAVLink frames of a UDP datagram (found from their
  headers) and the one decode pipeline both codecs use;
- :mod:`quadcore.wire.signing`: the MAVLink 2 signature verifier (one implementation,
  one bound on streams);
- :mod:`quadcore.wire.scales`: the actuator setpoint scales (motor, thrust/torque,
  collective thrust normalisation) of the output levels.
"""
