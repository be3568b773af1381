"""MAVLink 2 signature verification, one implementation for both processes (pure:
bytes and numbers in, verdicts out).

With a key (``--signing-key-file``, loaded by :func:`quadcore.io.keyfile.load_signing_key`)
a process signs every frame it sends (pymavlink's ``MAVLink.signing`` on the transmit
side, set up here) and gives each received frame one verdict, checked in this order:

1. **unsigned** (MAVLink 2 without the signed flag, and every MAVLink 1 frame):
   ``unsigned_allowed`` if its message id is in the allowlist, else
   ``unsigned_rejected``. The lists differ by side: the vehicle allows HEARTBEAT 0
   (as ArduPilot lets a GCS be seen before it signs) and RADIO_STATUS 109 (SiK radios
   inject it unsigned); offboard only RADIO_STATUS (``link.signing_unsigned_ids``): a
   heartbeat decides offboard's view of mode and arming, and a signing vehicle signs
   its own;
2. **bad signature**: the 6-byte SHA-256 signature over key + frame (up to and
   including link id and timestamp) does not match: ``bad_signature``. A frame that
   claims a signature and fails is never accepted, even if its id is allowlisted;
3. **replayed**: the signature is good but the 48-bit timestamp does not increase on
   its stream (link id, sysid, compid), or a new stream starts more than 60 s behind
   our own timestamp (a recording of an earlier session): ``replayed``;
4. a new stream when ``max_streams`` streams are known already: ``streams_full``
   (only key holders can create streams, so this is a bound on memory, not a defence);
5. otherwise ``signed_ok``; the stream's timestamp is stored and our own timestamp
   becomes max(own, received).

Unlike pymavlink 2.4.50's ``MAVLink.check_signature`` the signature is verified
*before* the stream timestamp is stored, so a forged frame with a huge timestamp
cannot poison the replay window and lock the genuine sender out; and each kind of
rejection is counted on its own. Timestamps are 10 us units since 2015-01-01 (the
MAVLink definition) and start from the wall clock (as MAVProxy does), so that they
keep increasing across restarts; pymavlink adds one per signed frame sent, and
:meth:`SigningVerifier.advance_clock` lets a long-running process follow the wall clock.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

MAVLINK_EPOCH_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z
NEW_STREAM_WINDOW = 60 * 100_000  # 60 s in 10 us units (pymavlink, MAVLink C library)
MAX_STREAMS = 64  # (link id, sysid, compid) streams remembered
MSG_ID_HEARTBEAT, MSG_ID_RADIO_STATUS = 0, 109
SIGNED_FLAG = 0x01  # incompat_flags bit of a signed MAVLink 2 frame
SIGNATURE_LEN = 13  # link id (1) + timestamp (6) + signature (6)
VERDICTS = ("signed_ok", "unsigned_allowed", "unsigned_rejected", "bad_signature", "replayed",
            "streams_full")  # fmt: skip
ACCEPTED = frozenset({"signed_ok", "unsigned_allowed"})


def signing_timestamp(unix_time_s: float) -> int:
    """The MAVLink signing timestamp (10 us since 2015-01-01) of a unix time."""
    return max(0, int((unix_time_s - MAVLINK_EPOCH_UNIX_S) * 100_000))


@dataclass
class SigningStats:
    """Received frames by verdict."""

    signed_ok: int = 0
    unsigned_allowed: int = 0
    unsigned_rejected: int = 0
    bad_signature: int = 0
    replayed: int = 0
    streams_full: int = 0

    @property
    def rejected(self) -> int:
        return self.unsigned_rejected + self.bad_signature + self.replayed + self.streams_full

    def as_dict(self) -> dict[str, int]:
        d = dict(vars(self))
        d["rejected"] = self.rejected
        return d


class SigningVerifier:
    """Verdicts on received frames (module docstring). ``tx_signing`` is the transmit
    side's pymavlink ``MAVLinkSigning``: it is set up to sign with ``key``, and its
    timestamp is our own."""

    def __init__(
        self,
        key: bytes,
        tx_signing: object,
        unix_time_s: float,
        unsigned_allowed: frozenset[int] | tuple[int, ...] = (MSG_ID_RADIO_STATUS,),
        link_id: int = 0,
        max_streams: int = MAX_STREAMS,
    ) -> None:
        if len(key) != 32:
            raise ValueError("a MAVLink signing key has 32 bytes")
        self.key = bytes(key)
        self.tx = tx_signing
        self.tx.secret_key = self.key  # as pymavlink's mavutil setup_signing does
        self.tx.sign_outgoing = True
        self.tx.link_id = link_id
        self.tx.timestamp = signing_timestamp(unix_time_s)
        self.unsigned_allowed = frozenset(unsigned_allowed)
        self.max_streams = max_streams
        self.streams: dict[tuple[int, int, int], int] = {}
        self.stats = SigningStats()

    def advance_clock(self, unix_time_s: float) -> None:
        """Our timestamp follows the wall clock (never goes back)."""
        ts = signing_timestamp(unix_time_s)
        if ts > self.tx.timestamp:
            self.tx.timestamp = ts

    def verdict(self, frame: bytes, msg_id: int, src_system: int, src_component: int) -> str:
        """One of ``VERDICTS`` for a whole received frame (counted)."""
        v = self._verdict(frame, msg_id, src_system, src_component)
        setattr(self.stats, v, getattr(self.stats, v) + 1)
        return v

    def _verdict(self, frame: bytes, msg_id: int, src_system: int, src_component: int) -> str:
        signed = len(frame) > 2 and frame[0] == 0xFD and frame[2] & SIGNED_FLAG
        if not signed:
            return "unsigned_allowed" if msg_id in self.unsigned_allowed else "unsigned_rejected"
        if len(frame) < 12 + SIGNATURE_LEN:
            return "bad_signature"
        body, sig = bytes(frame[:-6]), bytes(frame[-6:])
        if hashlib.sha256(self.key + body).digest()[:6] != sig:
            return "bad_signature"
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, src_system, src_component)
        last = self.streams.get(stream)
        if last is None:
            if ts + NEW_STREAM_WINDOW < self.tx.timestamp:
                return "replayed"
            if len(self.streams) >= self.max_streams:
                return "streams_full"
        elif ts <= last:
            return "replayed"
        self.streams[stream] = ts
        if ts > self.tx.timestamp:
            self.tx.timestamp = ts
        return "signed_ok"


__all__ = [
    "ACCEPTED",
    "MAX_STREAMS",
    "NEW_STREAM_WINDOW",
    "VERDICTS",
    "SigningStats",
    "SigningVerifier",
    "signing_timestamp",
]
