"""MAVLink 2 signing on the vehicle (``--signing-key-file``), pymavlink as the peer:
a signed client is accepted and arms; the vehicle signs all it sends; an unsigned
client's commands are ignored (its HEARTBEAT is allowed); a wrong key is dropped; a
replayed captured signed frame is dropped; each kind is counted exactly; a key file
readable by others stops the start with exit code 2."""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
import time

from quadcore.io.keyfile import write_key_file
from quadcore.wire.signing import signing_timestamp
from tests.helpers import REPO, Client, SimBridge, mavutil

M = mavutil.mavlink
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM
PASSPHRASE = "correct horse battery staple"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()  # MAVProxy's passphrase -> key


def _mav(key: bytes | None, sysid: int, link_id: int = 7) -> M.MAVLink:
    mav = M.MAVLink(None, sysid, 190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.link_id, mav.signing.timestamp = link_id, signing_timestamp(time.time())
    return mav


def _arm(value: int) -> M.MAVLink_message:
    return M.MAVLink_command_long_message(1, 1, ARM, 0, value, 0, 0, 0, 0, 0, 0)


def _raw_ack(raw: socket.socket, timeout: float = 2.0):  # noqa: ANN202
    """The next COMMAND_ACK sent to ``raw``: the vehicle answers a command to the
    address it came from only (a client on another socket never sees it)."""
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    raw.settimeout(0.1)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            data = raw.recv(65535)
        except TimeoutError:
            continue
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "COMMAND_ACK":
                return m
    return None


def _armed(c: Client) -> bool:
    hb = c.wait_heartbeat(2.0)
    assert hb is not None
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def test_signed_link_accepts_signed_and_drops_unsigned_wrong_key_and_replayed(tmp_path):
    keyfile = write_key_file(tmp_path / "key", PASSPHRASE + "\n")
    sim = SimBridge("--signing-key-file", str(keyfile))
    c = Client(sim.api_port)
    try:
        c.conn.setup_signing(KEY, sign_outgoing=True, link_id=1)  # verifies the vehicle too
        hb = c.wait_heartbeat(5.0)
        assert hb is not None and hb.get_msgbuf()[2] & M.MAVLINK_IFLAG_SIGNED
        assert c.conn.mav.signing.badsig_count == 0 and c.conn.mav.signing.goodsig_count > 0
        good_sent = 0
        # 1. a signed client: its command is answered and acted on
        ack = c.command_long(ARM, 1)
        good_sent += 1
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert ack.get_msgbuf()[2] & M.MAVLINK_IFLAG_SIGNED
        assert _armed(c)
        assert c.command_long(ARM, 0).result == M.MAV_RESULT_ACCEPTED  # disarm again
        good_sent += 1
        target = ("127.0.0.1", sim.bind_port)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            # 2. an unsigned client (sysid 66): HEARTBEAT allowed, commands ignored
            unsigned = _mav(None, 66)
            for _ in range(2):
                raw.sendto(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 4).pack(unsigned), target)
            for _ in range(3):
                raw.sendto(_arm(1).pack(unsigned), target)
            # ... and a MAVLink 1 frame, unsigned by definition
            from pymavlink.dialects.v10 import common as mavlink1

            raw.sendto(_arm(1).pack(mavlink1.MAVLink(None, 66, 190)), target)
            # 3. a wrong key (sysid 67)
            wrong = _mav(hashlib.sha256(b"wrong").digest(), 67)
            for _ in range(4):
                raw.sendto(_arm(1).pack(wrong), target)
            # the vehicle answers a command on the socket that sent it (step 4 shows
            # an ACK arriving there), never on c's: no answer here, and no arming
            assert _raw_ack(raw, 0.5) is None
            c.drain()
            assert not _armed(c)
            # 4. replay: a signed ARM is captured on the wire (here: made by a key holder,
            #    sysid 68), delivered once (accepted), then replayed after a DISARM
            holder = _mav(KEY, 68)
            captured = _arm(1).pack(holder)
            raw.sendto(captured, target)
            good_sent += 1
            ack = _raw_ack(raw)
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
            assert ack.target_system == 68
            assert _armed(c)
            raw.sendto(_arm(0).pack(holder), target)
            good_sent += 1
            assert _raw_ack(raw) is not None
            c.drain()
            raw.sendto(captured, target)  # the replay
            assert _raw_ack(raw, 0.5) is None
            assert not _armed(c)
        assert c.conn.mav.signing.badsig_count == 0  # everything the vehicle sent verified
        assert sim.stop() == 0
    finally:
        c.close()
        sim.stop()
    st = json.loads(sim.stats_line.split("sim_bridge: stats ", 1)[1])["signing"]
    assert st == {
        "signed_ok": good_sent, "unsigned_allowed": 2, "unsigned_rejected": 4,
        "bad_signature": 4, "replayed": 1, "streams_full": 0, "rejected": 9,
    }, st  # fmt: skip


def test_signing_key_readable_by_others_is_refused_at_start(tmp_path):
    keyfile = write_key_file(tmp_path / "key", "00" * 32)
    os.chmod(keyfile, 0o644)
    cmd = [sys.executable, "-m", "sim_bridge.cli", "--bind-port", "0", "--gcs-port", "0",
           "--signing-key-file", str(keyfile)]  # fmt: skip
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=30)
    assert p.returncode == 2
    assert p.stdout == ""  # nothing started (no banner)
    assert str(keyfile) in p.stderr and "accessible by others" in p.stderr
    assert "chmod 600" in p.stderr
