"""A minimal client of sim_bridge's lockstep handshake (reference implementation).

Used by the tests and tools/bench_sim_bridge.py (not part of the vehicle, so it lives
with the tools); docs/sim_bridge.md describes the protocol. Datagrams are decoded by
the pipeline both processes use (:class:`quadcore.wire.datagram.DatagramDecoder`).
Each call to :meth:`LockstepClient.step` waits for the ODOMETRY of the next control
period and answers it with one setpoint.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import socket  # noqa: E402
import time  # noqa: E402
from collections import deque  # noqa: E402
from collections.abc import Callable  # noqa: E402

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quadcore.io.sockets import wait_readable  # noqa: E402
from quadcore.wire.datagram import DatagramDecoder  # noqa: E402

M = mavlink


class LockstepClient:
    def __init__(
        self,
        port: int,
        sysid: int = 255,
        compid: int = 190,
        decode_ids: frozenset[int] | None = None,
        spin_s: float = 0.0,
    ) -> None:
        """``decode_ids``: decode only these message ids (None: all); skipping the
        vehicle's other streams without decoding them keeps the handshake fast.
        ``spin_s``: poll this long for a datagram before sleeping (only for a
        client with a CPU of its own)."""
        self.spin_s = spin_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(5.0)
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        # the other streams are skipped by their headers, neither checked nor parsed
        rx = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.decoder = DatagramDecoder(M, rx, check_dropped=False)
        self.peer: tuple[str, int] | None = None
        self.decode_ids = decode_ids
        self._drop = None if decode_ids is None else (lambda i, _s, _c: i not in decode_ids)
        self.inbox: deque[M.MAVLink_message] = deque()  # received, not yet consumed

    def send(self, msg: M.MAVLink_message) -> None:
        assert self.peer is not None, "no vehicle heard yet"
        self.sock.sendto(msg.pack(self.mav), self.peer)

    def recv_until(
        self, pred: Callable[[M.MAVLink_message], bool], timeout_s: float = 10.0
    ) -> M.MAVLink_message:
        """The first message (queued or new) matching ``pred``; others stay queued."""
        for m in self.inbox:
            if pred(m):
                self.inbox.remove(m)
                return m
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.spin_s > 0.0:
                wait_readable(self.sock, self.spin_s, self.spin_s)  # poll, then recvfrom
            data, addr = self.sock.recvfrom(65535)
            self.peer = addr
            found = None
            for m in self.decoder.decode(data, self._drop):
                if found is None and pred(m):
                    found = m
                else:
                    self.inbox.append(m)
            if found is not None:
                return found
        raise TimeoutError("no matching message from the vehicle")

    def wait_odometry(self) -> M.MAVLink_message:
        """The next step's state; older queued non-state messages are dropped."""
        m = self.recv_until(lambda m: m.get_type() == "ODOMETRY")
        while len(self.inbox) > 1000:
            self.inbox.popleft()
        return m

    def attitude_target(self, odom: M.MAVLink_message, q: list[float], thrust: float) -> None:
        """Answer one step: SET_ATTITUDE_TARGET (mask 0x07) stamped with the state's time."""
        self.send(
            M.MAVLink_set_attitude_target_message(
                odom.time_usec // 1000, 1, 1, 0x07, q, 0.0, 0.0, 0.0, thrust
            )
        )

    def command(self, command: int, *params: float) -> M.MAVLink_message:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
        return self.recv_until(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command)

    def close(self) -> None:
        self.sock.close()
