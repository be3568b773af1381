"""MAVLink 2 message signing for offboard (sans-I/O, on pymavlink).

With a key (``--signing-key-file``, loaded by :func:`quadcore.io.keyfile.load_signing_key`)
offboard signs every frame it sends and verifies every frame it receives:

- **signed, good**: the SHA-256 signature over key + frame matches and the
  timestamp of its stream (link id, sysid, compid) increases: accepted;
- **bad signature**: the signature does not match (wrong key, altered frame):
  dropped, counted. A frame that claims a signature and fails is never
  accepted, even when its message id is in the unsigned allowlist;
- **replayed**: good signature, but the timestamp does not increase on its
  stream, or a new stream starts more than 60 s behind our own timestamp
  (a recording of an earlier session): dropped, counted;
- **unsigned** (MAVLink 2 without signature, and every MAVLink 1 frame):
  dropped and counted, unless its message id is in the allowlist
  (``link.signing_unsigned_ids``, default RADIO_STATUS 109 only, the frame a
  SiK radio injects unsigned - as ArduPilot accepts it); allowed ones are
  counted too. HEARTBEAT is deliberately *not* on offboard's default list: a
  heartbeat decides offboard's view of mode and arming, and a vehicle with
  signing on signs its heartbeats.

Differences from pymavlink's own ``MAVLink.check_signature`` (same wire rules):
the signature is checked *before* the stream timestamp is stored, so a forged
frame with a bad signature and a huge timestamp cannot poison the replay
window and lock the genuine stream out (pymavlink 2.4.50 stores the timestamp
first); and the three kinds of rejection are counted separately.

Timestamps (10 us units since 2015-01-01, the MAVLink definition) start from
the wall clock at start-up (as MAVProxy does), so that they keep increasing
across restarts of offboard; pymavlink adds one per signed frame.
"""

from __future__ import annotations

import hashlib
import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

MAVLINK_EPOCH_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z
NEW_STREAM_WINDOW = 6000 * 1000  # 60 s in 10 us units (pymavlink, MAVLink C library)
MSG_ID_RADIO_STATUS = 109
DEFAULT_UNSIGNED_IDS = (MSG_ID_RADIO_STATUS,)

_SIG_UNPACK = struct.Struct("<IH")


def signing_timestamp(unix_time_s: float) -> int:
    """MAVLink signing timestamp (10 us since 2015) of a unix time."""
    return max(0, int((unix_time_s - MAVLINK_EPOCH_UNIX_S) * 100_000))


class SigningStats:
    __slots__ = ("signed_ok", "bad_signature", "replayed", "unsigned_rejected", "unsigned_allowed")

    def __init__(self) -> None:
        self.signed_ok = 0
        self.bad_signature = 0
        self.replayed = 0
        self.unsigned_rejected = 0
        self.unsigned_allowed = 0

    @property
    def rejected(self) -> int:
        return self.bad_signature + self.replayed + self.unsigned_rejected

    def as_dict(self) -> dict[str, int]:
        d = {k: getattr(self, k) for k in self.__slots__}
        d["rejected"] = self.rejected
        return d


class VerifyingMAVLink(mavlink2.MAVLink):
    """pymavlink's MAVLink (dialect ardupilotmega) that signs what it packs and
    verifies what it parses, with the checks in a safe order (module doc)."""

    def __init__(
        self,
        sysid: int,
        compid: int,
        key: bytes,
        unix_time_s: float,
        link_id: int = 0,
        unsigned_ids: tuple[int, ...] = DEFAULT_UNSIGNED_IDS,
    ) -> None:
        if len(key) != 32:
            raise ValueError("a MAVLink signing key has 32 bytes")
        super().__init__(None, srcSystem=sysid, srcComponent=compid)
        self.unsigned_ids = frozenset(unsigned_ids)
        self.signing_stats = SigningStats()
        self._verdict: str | None = None
        sg = self.signing  # as pymavlink's mavutil setup_signing does
        sg.secret_key = bytes(key)
        sg.sign_outgoing = True
        sg.allow_unsigned_callback = self._allow_unsigned
        sg.link_id = link_id
        sg.timestamp = signing_timestamp(unix_time_s)

    def decode(self, msgbuf: bytearray) -> mavlink2.MAVLink_message:
        self._verdict = None  # set by check_signature for a signed frame
        m = super().decode(msgbuf)
        if self._verdict == "ok":
            self.signing_stats.signed_ok += 1
        return m

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:  # noqa: N803 (pymavlink's names)
        sg = self.signing
        key = sg.secret_key
        assert key is not None
        if len(msgbuf) < 13 + 12:
            self._reject("bad_signature")
            return False
        # 1. the signature (over everything before it, link id and timestamp included)
        if hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6] != bytes(msgbuf[-6:]):
            self._reject("bad_signature")
            return False
        # 2. the replay window of the stream
        tlow, thigh = _SIG_UNPACK.unpack(bytes(msgbuf[-12:-6]))
        timestamp = tlow + (thigh << 32)
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = sg.stream_timestamps.get(stream)
        if (last is not None and timestamp <= last) or (
            last is None and timestamp + NEW_STREAM_WINDOW < sg.timestamp
        ):
            self._reject("replayed")
            return False
        sg.stream_timestamps[stream] = timestamp
        sg.timestamp = max(sg.timestamp, timestamp)
        self._verdict = "ok"
        return True

    def _reject(self, kind: str) -> None:
        self._verdict = kind
        if kind == "bad_signature":
            self.signing_stats.bad_signature += 1
        else:
            self.signing_stats.replayed += 1

    def _allow_unsigned(self, _mav: object, msg_id: int) -> bool:
        if self._verdict is not None:  # signed but failed: never accepted
            return False
        if msg_id in self.unsigned_ids:
            self.signing_stats.unsigned_allowed += 1
            return True
        self.signing_stats.unsigned_rejected += 1
        return False


__all__ = [
    "DEFAULT_UNSIGNED_IDS",
    "SigningStats",
    "VerifyingMAVLink",
    "signing_timestamp",
]
