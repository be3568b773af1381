"""MAVLink 2 signing, offboard as a process: a signed lockstep flight against
the bundled (signing) vehicle, key files refused before anything starts, and
a vehicle that does not sign or signs with another key."""

from __future__ import annotations

import json
import os
import re
import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from quadcore.io.keyfile import key_from_text, write_key_file
from tests.helpers import SimBridge, free_udp_port
from tests.integration.offboard_run import run_offboard, short_scenario

os.environ["MAVLINK20"] = "1"

HOVER_START = ("--lockstep", "--start", "hover", "--start-mode", "offboard", "--end", "hold")


def tlog_frames(path) -> list[bytes]:
    data = path.read_bytes()
    out, i = [], 0
    while i + 8 < len(data):
        i += 8  # unix time [us], big-endian
        magic, plen, incompat = data[i], data[i + 1], data[i + 2]
        assert magic == 0xFD
        n = 12 + plen + (13 if incompat & 1 else 0)
        out.append(data[i : i + n])
        i += n
    return out


def verifier(key: bytes) -> mavlink2.MAVLink:
    m = mavlink2.MAVLink(None, 255, 190)
    m.robust_parsing = True
    m.signing.secret_key = key  # no allow-unsigned callback: unsigned frames fail
    return m


def test_signed_lockstep_flight_against_the_bundled_vehicle(tmp_path):
    key_file = write_key_file(tmp_path / "mav.key", "correct horse battery staple")
    sc = short_scenario(tmp_path, 4.0)
    r = run_offboard(
        "--scenario", str(sc), *HOVER_START, "--no-figures", "--signing-key-file", str(key_file),
        log_dir=tmp_path / "runs",
    )  # fmt: skip
    assert r.rc == 0, r
    s = r.summary
    assert s["flight_ticks"] == 1000 and s["tracking_max_error_m"] < 0.4
    sg = s["link"]["codec"]["signing"]
    # everything offboard used was signed by the vehicle; nothing was rejected
    assert sg["signed_ok"] == s["link"]["codec"]["decoded"] > 1000, sg
    assert sg["rejected"] == 0 and sg["unsigned_allowed"] == 0, sg
    # the vehicle got the key too, and accepted offboard's frames as signed
    vlog = (r.run_dir / "vehicle.log").read_text()
    assert "--signing-key-file" in r.events
    m = re.search(r'"signing": (\{[^}]*\})', vlog)
    assert m, vlog[-2000:]
    vstats = json.loads(m.group(1))
    assert vstats["signed_ok"] > 1000 and vstats["bad_signature"] == 0, vstats
    assert vstats["unsigned_rejected"] == 0 and vstats["replayed"] == 0, vstats
    # every frame offboard sent (and received) is signed and verifies with the key,
    # and with no other key
    frames = tlog_frames(r.run_dir / "offboard.tlog")
    ours = [f for f in frames if f[5] == 245]
    assert len(ours) > 1000 and all(f[2] & 1 for f in ours)
    good, wrong = verifier(key_from_text("correct horse battery staple")), verifier(b"\x01" * 32)
    ok = sum(1 for f in ours for x in (good.parse_buffer(f) or []) if x.get_type() != "BAD_DATA")
    bad = sum(1 for f in ours for x in (wrong.parse_buffer(f) or []) if x.get_type() != "BAD_DATA")
    assert ok == len(ours) and bad == 0
    lo, hi = struct.unpack("<IH", ours[0][-12:-6])
    assert lo + (hi << 32) > 3e12 * 10  # a wall-clock timestamp (10 us since 2015)


def test_key_file_readable_by_others_is_refused_before_anything_starts(tmp_path):
    key_file = write_key_file(tmp_path / "mav.key", "00" * 32)
    os.chmod(key_file, 0o644)
    r = run_offboard("--signing-key-file", str(key_file), log_dir=tmp_path / "runs")
    assert r.rc == 2, r
    assert str(key_file) in r.stderr and "accessible by others" in r.stderr
    assert f"chmod 600 {key_file}" in r.stderr
    assert r.run_dir is None  # no run folder, no bundled vehicle
    r = run_offboard("--signing-key-file", str(tmp_path / "missing.key"), log_dir=tmp_path / "r2")
    assert r.rc == 2 and "missing.key" in r.stderr and r.run_dir is None, r


def _against_external(tmp_path, offboard_key: str, vehicle_key: str | None):
    port = free_udp_port()
    extra = ()
    if vehicle_key is not None:
        extra = ("--signing-key-file", str(write_key_file(tmp_path / "veh.key", vehicle_key)))
    sim = SimBridge(*extra, api_port=port)
    try:
        key = write_key_file(tmp_path / "off.key", offboard_key)
        return run_offboard(
            "--vehicle", "external", "--heartbeat-timeout-s", "1.5", "--signing-key-file",
            str(key), port=port, log_dir=tmp_path / "runs",
        )  # fmt: skip
    finally:
        sim.stop(9)


def test_unsigned_vehicle_is_not_believed_exit_3_with_a_hint(tmp_path):
    r = _against_external(tmp_path, "our secret", None)
    assert r.rc == 3, r
    assert "Signing is on and" in r.stderr and "unsigned" in r.stderr
    sg = r.summary["link"]["codec"]["signing"]
    assert sg["unsigned_rejected"] > 0 and sg["signed_ok"] == 0
    assert r.summary["autopilot"] == "unknown"  # not even its HEARTBEAT was taken


def test_vehicle_with_another_key_is_not_believed_exit_3(tmp_path):
    r = _against_external(tmp_path, "our secret", "their secret")
    assert r.rc == 3, r
    sg = r.summary["link"]["codec"]["signing"]
    assert sg["bad_signature"] > 0 and sg["signed_ok"] == 0, sg
