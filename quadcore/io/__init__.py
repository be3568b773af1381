"""The I/O helpers both processes share (the rest of quadcore is pure).

- :mod:`quadcore.io.sockets`: wait for a datagram (select, optionally polling first);
- :mod:`quadcore.io.tlog`: the MAVLink .tlog writer (queued records, written when idle);
- :mod:`quadcore.io.keyfile`: MAVLink 2 signing key files (read, permission check, write);
- :mod:`quadcore.io.realtime`: the Linux timer slack of the calling thread.
"""
