"""MAVLink telemetry log (.tlog) writer, shared by offboard and sim_bridge.

Format (as pymavlink's ``mavutil`` writes and reads it, and MAVProxy,
mavlogdump and QGroundControl replay it): each record is the frame's time as
an 8-byte big-endian unsigned integer [us since the Unix epoch] followed by
the raw MAVLink frame.

:meth:`TlogWriter.write` only queues the record (a tuple append); the
formatting and the file write happen in :meth:`drain`, which the loops call
when they are idle (after a setpoint or a state is sent, while waiting for the
other side), so logging costs nothing on the control path. :meth:`flush` and
:meth:`close` drain first, so a log closed on any exit path is complete.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import IO

_STAMP = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: Path) -> None:
        self.f: IO[bytes] = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._queued: list[tuple[float, bytes]] = []

    def write(self, unix_time_s: float, frame: bytes) -> None:
        """Queue one frame stamped ``unix_time_s`` [s since the Unix epoch]."""
        self._queued.append((unix_time_s, frame))

    def drain(self) -> None:
        """Write the queued records (to the file's buffer)."""
        q = self._queued
        if q:
            pack = _STAMP.pack
            self.f.write(b"".join([pack(int(t * 1e6)) + frame for t, frame in q]))
            q.clear()

    def flush(self) -> None:
        self.drain()
        self.f.flush()

    def close(self) -> None:
        if not self.f.closed:
            self.flush()
            self.f.close()
