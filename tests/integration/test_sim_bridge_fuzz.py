"""Fuzzing the vehicle (tools/fuzz_mavlink.py): seeded malformed, truncated, oversized,
bit-flipped and mutated-valid frames never crash it or escape as exceptions; heartbeats
keep coming (gaps <= 1.5 s), probes are answered and the state stays finite.

The short runs are in the suite; ``FUZZ_FRAMES=100000`` runs the long one.
"""

from __future__ import annotations

import math
import os

import pytest

from sim_bridge.cli import build_parser, load
from sim_bridge.runner import Runner
from tools.fuzz_mavlink import KINDS, VEHICLE_TELEMETRY, generate_frames, generate_labelled

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test


def test_generator_is_a_pure_function_of_its_arguments():
    a = list(generate_frames(7, 500))
    assert a == list(generate_frames(7, 500))
    assert a != list(generate_frames(8, 500))
    assert len(a) == 500 and all(isinstance(d, bytes) and d for d in a)
    kinds = {k for k, _ in generate_labelled(7, 2000)}
    assert kinds == set(KINDS)
    tel = list(generate_frames(7, 50, message_types=VEHICLE_TELEMETRY, src_system=1))
    assert tel != a[:50]


def test_in_process_fuzz_through_the_whole_receive_path():
    """Sans sockets: every datagram through decode -> handle -> replies -> physics."""
    cfg = load(build_parser().parse_args(["--start", "hover", "--bind-port", "0"]))
    r = Runner(cfg)
    try:
        for i, data in enumerate(generate_frames(11, 8000)):
            r._deliver(data, r.vehicle.t_s)
            if i % 4 == 0:
                r.server.after_change()
                r.server.telemetry(r.vehicle.t_s)
                r._flush_outbox(0.0, r.vehicle.t_s)
                r.vehicle.step()
        assert r.server.stats.handler_errors == 0
        assert r.codec.stats.tx_encode_errors == 0
        assert r.codec.stats.rx_bad > 1000 and r.codec.stats.rx_messages > 1000
        assert all(math.isfinite(v) for v in r.vehicle.x)
    finally:
        r.close()


def _check(res: dict) -> None:
    assert res["ok"], res["failures"]
    assert res["probes_answered"] == res["probes"] >= 3
    assert res["heartbeat_gap_max_s"] <= 1.5
    assert res["vehicle"]["rx_datagrams"] >= 0.9 * res["frames"]  # loopback: nearly all
    assert res["vehicle"]["codec"]["rx_bad"] > 0.2 * res["frames"]


def test_fuzz_running_vehicle_short():
    from tools.fuzz_mavlink import run_vehicle_fuzz

    _check(run_vehicle_fuzz(6000, seed=1))


def test_fuzz_running_vehicle_with_signing(tmp_path):
    """With signing on, the fuzz frames are dropped by the signing policy (counted),
    while the signed probes are still answered."""
    from quadcore.io.keyfile import write_key_file
    from tools.fuzz_mavlink import run_vehicle_fuzz

    key = write_key_file(tmp_path / "key", "fuzz passphrase")
    res = run_vehicle_fuzz(3000, seed=3, signing_key_file=str(key))
    _check(res)
    sg = res["vehicle"]["signing"]
    assert sg["signed_ok"] >= res["probes"]
    assert sg["unsigned_rejected"] > 1000 and sg["bad_signature"] > 50


@pytest.mark.skipif(not os.environ.get("FUZZ_FRAMES"), reason="long fuzz: set FUZZ_FRAMES")
def test_fuzz_running_vehicle_long():
    from tools.fuzz_mavlink import run_vehicle_fuzz

    _check(run_vehicle_fuzz(int(os.environ["FUZZ_FRAMES"]), seed=2))
