"""Hostile datagrams over UDP at a live offboard process in real-time flight
(the in-process fuzz is tests/unit/test_offboard_fuzz.py).

The shared generator (tools/fuzz_mavlink.py) sends ~1,500 datagrams/s to
offboard's port from a third socket while it flies against sim_bridge:

- from a stranger (sysid 66): offboard keeps flying and completes (exit 0),
  its setpoints keep going to the vehicle (the stranger cannot redirect them);
- impersonating the vehicle (sysid 1, its telemetry types), no signing: a
  forged frame may end the flight, but only with a documented exit code, by
  itself, with complete logs and no internal error;
- the same impostor with signing on both sides: nothing is accepted, offboard
  completes the flight (exit 0).
"""

from __future__ import annotations

import socket
import time

import pytest

from offboard.link.session import ExitCode
from quadcore.io.keyfile import write_key_file
from tests.integration.offboard_faults_common import Flight, wait_for_event
from tests.integration.offboard_run import short_scenario
from tools.fuzz_mavlink import VEHICLE_TELEMETRY, generate_frames

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

RATE = 1500  # datagrams/s
DURATION_S = 2.5


def _blast(port: int, frames) -> int:
    """Send the frames at RATE for DURATION_S (bounded); returns how many."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n = 0
    t0 = time.monotonic()
    try:
        for data in frames:
            due = t0 + n / RATE
            if due > t0 + DURATION_S:
                break
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            try:
                s.sendto(data, ("127.0.0.1", port))
            except OSError:
                pass
            n += 1
    finally:
        s.close()
    return n


def _fuzzed_flight(tmp_path, frames, signing: bool):
    args, vargs = ("--end", "hold"), ()
    if signing:
        key = str(write_key_file(tmp_path / "mav.key", "fuzz test key"))
        args += ("--signing-key-file", key)
        vargs = ("--signing-key-file", key)
    f = Flight(tmp_path, short_scenario(tmp_path, 5.0), *args, vehicle_args=vargs)
    try:
        wait_for_event(f.log_dir, "-> fly", 30)
        sent = _blast(f.port, frames)
        r = f.wait(40)
    finally:
        f.close()
    return r, sent


def test_stranger_cannot_disturb_the_flight(tmp_path):
    r, sent = _fuzzed_flight(tmp_path, generate_frames(21, 10_000), signing=False)
    assert sent > 1000
    assert r.rc == 0, r
    s = r.summary
    assert s["flight_time_s"] > 4.9 and s["tracking_max_error_m"] < 0.6
    assert s["link"]["transport"]["peer_changes"] == 1  # always the vehicle
    assert s["link"]["codec"]["bad_frames"] > 0  # the garbage reached the parser


def test_impostor_without_signing_ends_at_most_with_a_documented_code(tmp_path):
    frames = generate_frames(22, 10_000, 245, 191, message_types=VEHICLE_TELEMETRY,
                             src_system=1, src_component=1)  # fmt: skip
    r, sent = _fuzzed_flight(tmp_path, frames, signing=False)
    assert sent > 100
    assert r.rc in {int(c) for c in ExitCode} - {int(ExitCode.INTERNAL_ERROR)}, r
    assert "Traceback" not in r.stderr and "internal error" not in r.events
    assert r.summary["exit_code"] == r.rc
    assert r.events.rstrip().endswith("-> done")


@pytest.mark.parametrize("seed", [23])
def test_impostor_with_signing_is_ignored_and_the_flight_completes(tmp_path, seed):
    frames = generate_frames(seed, 10_000, 245, 191, message_types=VEHICLE_TELEMETRY,
                             src_system=1, src_component=1)  # fmt: skip
    r, sent = _fuzzed_flight(tmp_path, frames, signing=True)
    assert sent > 1000
    assert r.rc == 0, r
    s = r.summary
    sg = s["link"]["codec"]["signing"]
    assert sg["rejected"] > 500 and sg["signed_ok"] > 1000, sg
    assert s["flight_time_s"] > 4.9 and s["tracking_max_error_m"] < 0.6
    assert s["link"]["transport"]["peer_changes"] == 1
