"""A signal ends a wait for a datagram at once (quadcore.io.sockets.signal_wakeup): the
lockstep vehicle then stops on SIGINT without waiting out its wait's timeout."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time

import pytest

from quadcore.io import sockets
from quadcore.io.sockets import signal_wakeup, wait_readable

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGUSR1"), reason="POSIX signals")


@pytest.fixture
def udp():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s
    s.close()


def test_a_signal_ends_the_wait_and_a_datagram_still_wakes_it(udp):
    got = []
    old = signal.signal(signal.SIGUSR1, lambda n, _f: got.append(n))
    wake = signal_wakeup()
    try:
        timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGUSR1))
        timer.start()
        t0 = time.monotonic()
        # without the wake socket Python retries the interrupted select: 30 s
        assert wait_readable(udp, 30.0, wake=wake) is False
        assert time.monotonic() - t0 < 10.0 and got == [signal.SIGUSR1]
        timer.join()
        # the wake socket is drained: the next wait is a normal one again
        assert wait_readable(udp, 0.05, wake=wake) is False
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.sendto(b"x", udp.getsockname())
        tx.close()
        assert wait_readable(udp, 30.0, wake=wake) is True
    finally:
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGUSR1, old)
        wake.close()
        for w in sockets._WAKEUP_WRITERS:
            w.close()
        sockets._WAKEUP_WRITERS.clear()
