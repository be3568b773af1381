"""UDP transport: one socket bound to the vehicle port, a set of peers.

Datagrams go to the configured peers (API link 127.0.0.1:14540, GCS link
127.0.0.1:14550 unless disabled) and to every address the runner ``learn``s:
one that sent a datagram holding an accepted MAVLink frame ("reply to whoever
talks"; garbage and frames rejected by signing do not count), at most
``max_peers`` of them.
"""

from __future__ import annotations

import socket

from quadcore.io.sockets import wait_readable

Address = tuple[str, int]


class AnswerRateLimit:
    """Token buckets (pure: time passed in) on the requests the vehicle answers, per
    source and in total, each one second deep, so that a flood of them cannot make
    the vehicle spend its time answering: ``allow(src, t)`` is False (counted in
    ``limited``) when either bucket is empty."""

    def __init__(self, per_source_hz: float, total_hz: float, max_sources: int = 1024) -> None:
        self.per_source_hz, self.total_hz, self.max_sources = per_source_hz, total_hz, max_sources
        self._src: dict[object, tuple[float, float]] = {}  # source -> (tokens, t)
        self._total: tuple[float, float] | None = None
        self.limited = 0

    @staticmethod
    def _refill(state: tuple[float, float] | None, rate: float, t: float) -> float:
        if state is None:
            return rate
        tokens, last = state
        return min(rate, tokens + max(0.0, t - last) * rate)

    def allow(self, src: object, t: float) -> bool:
        if src not in self._src and len(self._src) >= self.max_sources:
            self._src.clear()
        s = self._refill(self._src.get(src), self.per_source_hz, t)
        g = self._refill(self._total, self.total_hz, t)
        ok = s >= 1.0 and g >= 1.0
        if ok:
            s, g = s - 1.0, g - 1.0
        else:
            self.limited += 1
        self._src[src], self._total = (s, t), (g, t)
        return ok


class UdpTransport:
    def __init__(
        self, bind: Address, peers: list[Address], max_peers: int = 8, rcvbuf: int = 1 << 20
    ) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.bound: Address = self.sock.getsockname()
        self.peers: list[Address] = list(dict.fromkeys(peers))
        self.max_peers = max_peers
        self.mtu = 1400
        self.rx_datagrams = 0
        self.tx_datagrams = 0
        self.tx_errors = 0

    def learn(self, addr: Address) -> None:
        if addr not in self.peers and len(self.peers) < self.max_peers:
            self.peers.append(addr)

    def recv_all(self, limit: int = 256) -> list[tuple[bytes, Address]]:
        out = []
        for _ in range(limit):
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                break
            except OSError:  # e.g. ICMP port unreachable reported on Linux
                continue
            self.rx_datagrams += 1
            out.append((data, addr))
        return out

    def wait_readable(
        self, timeout_s: float, spin_s: float = 0.0, wake: socket.socket | None = None
    ) -> bool:
        """quadcore.io.sockets.wait_readable on this socket."""
        return wait_readable(self.sock, timeout_s, spin_s, wake)

    def send(self, data: bytes, to: Address | None = None) -> None:
        """To every peer, or only to ``to``."""
        for addr in self.peers if to is None else (to,):
            try:
                self.sock.sendto(data, addr)
                self.tx_datagrams += 1
            except OSError:  # nobody listening (ECONNREFUSED), buffer full: UDP drops
                self.tx_errors += 1

    def send_frames(self, frames: list[bytes], to: Address | None = None) -> None:
        """Send whole MAVLink frames, packed into datagrams of at most ``mtu`` bytes
        (as PX4 does; MAVLink parsers accept several frames per datagram), to every
        peer or only to ``to``."""
        buf = b""
        for f in frames:
            if buf and len(buf) + len(f) > self.mtu:
                self.send(buf, to)
                buf = b""
            buf += f
        if buf:
            self.send(buf, to)

    def close(self) -> None:
        self.sock.close()
