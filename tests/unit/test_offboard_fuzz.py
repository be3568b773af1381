"""Fuzzing offboard's receive path in process (tools/fuzz_offboard.py): the
shared generator's hostile datagrams plus mutated telemetry offboard parses,
mixed into a flight against a scripted vehicle.

Short runs here (about 10 s); the long run (>= 100,000 frames each, unsigned
and signed) with ``OFFBOARD_FUZZ_LONG=1``."""

from __future__ import annotations

import os

import pytest

from offboard.link.session import ExitCode
from tools.fuzz_offboard import run_inprocess_fuzz

pytestmark = pytest.mark.slow  # whole in-process flights under hostile traffic

LONG = os.environ.get("OFFBOARD_FUZZ_LONG") == "1"


def _assert_clean(r: dict, frames: int) -> None:
    assert r["ok"], r["failures"]
    assert r["frames"] == frames
    assert set(r["episodes"]) <= {c.name for c in ExitCode}, r["episodes"]
    # every generator kind and the own mutations were fed, from both sources
    kinds = {k.split(":")[-1] for k in r["kinds"]}
    assert {"garbage", "truncated", "oversized", "bitflip", "mutated", "random_payload",
            "mavlink1", "signed_junk", "multi"} <= kinds  # fmt: skip
    assert {k.split(":")[0] for k in r["kinds"]} == {"gen66", "gen1", "mutated"}


def test_unsigned_hostile_frames_never_crash_nan_or_corrupt_the_session():
    # Without signing a frame that claims to be the vehicle is believed: a forged
    # HEARTBEAT showing Hold or disarmed ends the flight (exit 5), which is a
    # documented, safe outcome; each ended session starts a new episode.
    n = 100_000 if LONG else 16_000
    r = run_inprocess_fuzz(seed=11, n_frames=n)
    _assert_clean(r, n)
    assert r["flight_ticks"] > 500  # the fuzz reached the controlled flight


def test_signed_link_accepts_no_injected_frame_and_the_flight_completes():
    n = 100_000 if LONG else 8_000
    r = run_inprocess_fuzz(seed=12, n_frames=n, signing=True)
    _assert_clean(r, n)
    # not one injected frame accepted (checked every step), every flight complete
    assert set(r["episodes"]) == {"OK"}, r["episodes"]
    assert r["signing_rejected"] > n // 2


@pytest.mark.skipif(not LONG, reason="long fuzz: OFFBOARD_FUZZ_LONG=1")
def test_long_unsigned_second_seed():
    r = run_inprocess_fuzz(seed=13, n_frames=100_000, frames_per_tick=8)
    _assert_clean(r, 100_000)
