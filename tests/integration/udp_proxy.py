"""A loopback UDP relay between a vehicle and offboard that can cut the link
for a window in either direction (link-loss tests).

    vehicle (sim_bridge --udp A) --> proxy socket on A --> offboard port O
    offboard (replies to its peer = the proxy) --> proxy --> vehicle bind port V

It can also drop the frames of some message ids vehicle -> offboard
(``drop_down_ids``: e.g. PARAM_VALUE, a vehicle that never answers a parameter).
One thread, one socket, bounded: it stops when :meth:`close` is called.
"""

from __future__ import annotations

import select
import socket
import threading
import time

from quadcore.wire.datagram import frame_msgid, split_frames


class UdpProxy:
    def __init__(
        self, offboard_port: int, vehicle_port: int, drop_down_ids: frozenset[int] = frozenset()
    ) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.offboard = ("127.0.0.1", offboard_port)
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.cut_until = {"down": 0.0, "up": 0.0}  # down: vehicle -> offboard
        self.dropped = {"down": 0, "up": 0}
        self.forwarded = {"down": 0, "up": 0}
        self.drop_down_ids = drop_down_ids
        self.dropped_frames = 0  # frames of drop_down_ids removed
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def cut(self, direction: str, seconds: float) -> float:
        """Drop everything in ``direction`` for ``seconds`` from now; returns the
        monotonic time the window starts."""
        t = time.monotonic()
        self.cut_until[direction] = t + seconds
        return t

    def _run(self) -> None:
        while not self._stop:
            r, _, _ = select.select([self.sock], [], [], 0.05)
            if not r:
                continue
            try:
                data, addr = self.sock.recvfrom(65535)
            except OSError:
                continue
            direction = "up" if addr == self.offboard else "down"
            if time.monotonic() < self.cut_until[direction]:
                self.dropped[direction] += 1
                continue
            if direction == "down" and self.drop_down_ids:
                frames = split_frames(data)
                if frames is not None:
                    kept = [f for f in frames if frame_msgid(f) not in self.drop_down_ids]
                    self.dropped_frames += len(frames) - len(kept)
                    if not kept:
                        continue
                    data = b"".join(kept)
            dest = self.vehicle if direction == "up" else self.offboard
            try:
                self.sock.sendto(data, dest)
                self.forwarded[direction] += 1
            except OSError:
                pass

    def close(self) -> None:
        self._stop = True
        self._thread.join(2.0)
        self.sock.close()
