"""Datagram transports: UDP (the real link) and an in-memory pair (tests).

A transport moves whole datagrams and knows nothing of MAVLink. The UDP
transport binds ``bind_address:port`` and sends to its peer: the address the
application adopts with :meth:`set_peer` - offboard adopts the sender of a
datagram that held a (verified, with signing) message from the target system,
so a stranger's datagram cannot redirect the setpoint stream (a MAVSDK
``udpin://`` link replies to whoever spoke last). Before a peer is adopted
:meth:`send` drops (and counts) the datagram.
"""

from __future__ import annotations

import collections
import socket
from typing import Protocol

from quadcore.io.sockets import wait_readable


class Transport(Protocol):
    def send(self, data: bytes) -> bool: ...
    def recv_all(self, limit: int | None = None) -> list[tuple[bytes, object]]: ...
    def set_peer(self, addr: object) -> None: ...
    def wait_readable(self, timeout_s: float, spin_s: float = 0.0) -> bool: ...
    def statistics(self) -> dict[str, int]: ...
    def close(self) -> None: ...


class UdpTransport:
    def __init__(self, bind_address: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((bind_address, port))
        except OSError as exc:
            self.sock.close()
            raise OSError(f"cannot bind UDP {bind_address}:{port}: {exc.strerror}") from exc
        self.sock.setblocking(False)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.peer: tuple[str, int] | None = None
        self.sent = 0
        self.dropped_no_peer = 0
        self.send_errors = 0
        self.peer_changes = 0

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def send(self, data: bytes) -> bool:
        if self.peer is None:
            self.dropped_no_peer += 1
            return False
        try:
            self.sock.sendto(data, self.peer)
        except OSError:  # e.g. ECONNREFUSED after the peer died
            self.send_errors += 1
            return False
        self.sent += 1
        return True

    def recv_all(self, limit: int | None = None) -> list[tuple[bytes, object]]:
        """Every datagram waiting (at most ``limit``), with its sender's address."""
        out: list[tuple[bytes, object]] = []
        while limit is None or len(out) < limit:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable from a dead peer
                continue
            out.append((data, addr))
        return out

    def set_peer(self, addr: object) -> None:
        if addr != self.peer:
            self.peer_changes += 1
            self.peer = addr  # type: ignore[assignment]

    def wait_readable(self, timeout_s: float, spin_s: float = 0.0) -> bool:
        """quadcore.io.sockets.wait_readable on this socket."""
        return wait_readable(self.sock, timeout_s, spin_s)

    def statistics(self) -> dict[str, int]:
        return {
            "sent": self.sent,
            "dropped_no_peer": self.dropped_no_peer,
            "send_errors": self.send_errors,
            "peer_changes": self.peer_changes,
        }

    def close(self) -> None:
        self.sock.close()


class MemoryTransport:
    """One end of an in-memory datagram pair (see :func:`memory_pair`)."""

    def __init__(self) -> None:
        self.inbox: collections.deque[bytes] = collections.deque()
        self.other: MemoryTransport | None = None

    def send(self, data: bytes) -> bool:
        assert self.other is not None
        self.other.inbox.append(data)
        return True

    def recv_all(self, limit: int | None = None) -> list[tuple[bytes, object]]:
        n = len(self.inbox) if limit is None else min(limit, len(self.inbox))
        return [(self.inbox.popleft(), None) for _ in range(n)]

    def set_peer(self, addr: object) -> None:
        pass

    def wait_readable(self, timeout_s: float, spin_s: float = 0.0) -> bool:
        return bool(self.inbox)

    def statistics(self) -> dict[str, int]:
        return {}

    def close(self) -> None:
        pass


def memory_pair() -> tuple[MemoryTransport, MemoryTransport]:
    a, b = MemoryTransport(), MemoryTransport()
    a.other, b.other = b, a
    return a, b
