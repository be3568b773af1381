"""Waiting for a datagram, shared by offboard's and sim_bridge's transports."""

from __future__ import annotations

import select
import socket
import time


def wait_readable(sock: socket.socket, timeout_s: float, spin_s: float = 0.0) -> bool:
    """True when a datagram is waiting on ``sock``, False after ``timeout_s`` (or
    when a signal interrupts the wait). With ``spin_s`` > 0 it first polls for up
    to ``spin_s`` without sleeping: an answer that comes within a few hundred us
    is then seen at once instead of after the tens of us a sleeping process
    takes to wake. Only for a process with a CPU of its own (lockstep with
    pinned CPUs): a polling process delays whatever shares its CPU."""
    socks = [sock]
    if spin_s > 0.0:
        end = time.perf_counter() + min(spin_s, timeout_s)
        while time.perf_counter() < end:
            if select.select(socks, [], [], 0.0)[0]:
                return True
    try:
        r, _, _ = select.select(socks, [], [], max(timeout_s, 0.0))
    except InterruptedError:
        return False
    return bool(r)
