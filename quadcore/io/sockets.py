"""Waiting for a datagram, shared by offboard's and sim_bridge's transports."""

from __future__ import annotations

import select
import socket
import time


def wait_readable(
    sock: socket.socket,
    timeout_s: float,
    spin_s: float = 0.0,
    wake: socket.socket | None = None,
) -> bool:
    """True when a datagram is waiting on ``sock``, False after ``timeout_s`` (or
    when a signal interrupts the wait). With ``spin_s`` > 0 it first polls for up
    to ``spin_s`` without sleeping: an answer that comes within a few hundred us
    is then seen at once instead of after the tens of us a sleeping process
    takes to wake. Only for a process with a CPU of its own (lockstep with
    pinned CPUs): a polling process delays whatever shares its CPU.

    ``wake``: the read end of :func:`signal_wakeup`: a signal then ends the wait at
    once (False; Python retries an interrupted select otherwise, so a stop flag set
    by a handler would be seen only at the timeout)."""
    socks = [sock] if wake is None else [sock, wake]
    if spin_s > 0.0:
        end = time.perf_counter() + min(spin_s, timeout_s)
        while time.perf_counter() < end:
            if select.select(socks, [], [], 0.0)[0]:
                return True
    try:
        r, _, _ = select.select(socks, [], [], max(timeout_s, 0.0))
    except InterruptedError:
        return False
    if wake is not None and wake in r:
        try:
            wake.recv(512)  # the signal numbers Python wrote; the caller checks its flag
        except BlockingIOError:
            pass
        return False
    return bool(r)


def signal_wakeup() -> socket.socket:
    """A socket that becomes readable whenever this process gets a signal whose
    handler Python runs (signal.set_wakeup_fd on the write end of a socket pair):
    pass it as ``wake`` to :func:`wait_readable`. Main thread only."""
    import signal

    r, w = socket.socketpair()
    r.setblocking(False)
    w.setblocking(False)
    signal.set_wakeup_fd(w.fileno(), warn_on_full_buffer=False)
    _WAKEUP_WRITERS.append(w)  # the write end stays open for the process's life
    return r


_WAKEUP_WRITERS: list[socket.socket] = []
