"""Sans-I/O MAVLink 2 codec through pymavlink (bytes <-> pymavlink messages).

The vehicle speaks as sysid 1 / compid 1 (PX4 autopilot). Every peer link has its
own sequence number, advanced per frame sent on it and wrapping at 256, as PX4 keeps
one per MAVLink channel: receivers (MAVProxy, QGroundControl, pymavlink's mavutil)
count a gap in it as lost frames. Decoding is robust:
garbage, bad CRCs, truncated frames and MAVLink 1 frames never raise; they
are counted in :class:`CodecStats`. With a signing key, every frame sent is
signed and received frames are judged by :mod:`quadcore.wire.signing`.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402

# ardupilotmega: common plus ArduPilot's own messages (EKF_STATUS_REPORT,
# ESC_TELEMETRY_1_TO_4, MEMINFO, ...) that the ArduPilot persona sends
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from quadcore.wire.datagram import DatagramDecoder  # noqa: E402
from quadcore.wire.fastpath import FastEncoder  # noqa: E402
from quadcore.wire.signing import MSG_ID_HEARTBEAT, MSG_ID_RADIO_STATUS, SigningVerifier  # noqa: E402

SYSID, COMPID = 1, 1
# unsigned frames the vehicle accepts with signing on: HEARTBEAT, as ArduPilot lets a GCS
# be seen before it signs, and RADIO_STATUS, which SiK radios inject unsigned
UNSIGNED_ALLOWED = frozenset({MSG_ID_HEARTBEAT, MSG_ID_RADIO_STATUS})


@dataclass
class CodecStats:
    """What the codec sent and received (``statistics()["codec"]`` of the runner)."""

    rx_messages: int = 0
    rx_bad: int = 0  # bad CRC, unknown id, garbage bytes
    rx_mavlink1: int = 0  # MAVLink 1 frames (accepted)
    tx_messages: int = 0
    tx_encode_errors: int = 0  # a message that could not be packed (a bug; never sent)
    rx_fast_dropped: int = 0  # valid frames dropped unparsed by the caller's ``drop`` rule


class _Sink:
    """pymavlink wants a file; the codec never writes through it."""

    def write(self, _data: bytes) -> None:  # pragma: no cover - unused
        pass


class Codec:
    """``signing_key``: sign every frame sent and judge received frames with
    :class:`quadcore.wire.signing.SigningVerifier` (rejected ones are dropped and counted
    there); None: no signing (signatures on received frames are ignored)."""

    def __init__(
        self,
        sysid: int = SYSID,
        compid: int = COMPID,
        signing_key: bytes | None = None,
        unix_time_s: float = 0.0,
        unsigned_allowed: frozenset[int] | None = None,
    ) -> None:
        self.mav = mavlink.MAVLink(_Sink(), srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self._unsigned_allowed = UNSIGNED_ALLOWED if unsigned_allowed is None else unsigned_allowed
        self.signing: SigningVerifier | None = None
        if signing_key is not None:
            self.signing = SigningVerifier(
                signing_key, self.mav.signing, unix_time_s, self._unsigned_allowed
            )
        # keyless: decodes signed frames, the verifier judges them
        rx = mavlink.MAVLink(_Sink(), srcSystem=sysid, srcComponent=compid)
        self.decoder = DatagramDecoder(mavlink, rx, self.signing)
        self.tx_messages = 0
        self.tx_encode_errors = 0
        self._tx_seq: dict[object, int] = {}  # link -> sequence number of its next frame
        self._fast = FastEncoder(mavlink)  # the hot messages, byte-equal to pymavlink's

    @property
    def stats(self) -> CodecStats:
        d = self.decoder.stats
        return CodecStats(
            d.messages, d.bad_frames + d.unknown_ids, d.mavlink1, self.tx_messages,
            self.tx_encode_errors, d.fast_dropped,
        )  # fmt: skip

    @property
    def fast_dropped(self) -> list[tuple[bytes, int, int, int]]:
        """(frame, msgid, sysid, compid) of each frame the last decode() dropped unparsed."""
        return self.decoder.dropped

    def set_signing_key(self, key: bytes, initial_timestamp: int, unix_time_s: float) -> None:
        """SETUP_SIGNING (ArduPilot GCS_Signing.cpp): sign with ``key`` from now on, the
        timestamp at least ``initial_timestamp``; an all-zero key and timestamp turn
        signing off."""
        if initial_timestamp == 0 and not any(key):
            self.signing = None
            self.mav.signing.sign_outgoing = False
        else:
            self.signing = SigningVerifier(key, self.mav.signing, unix_time_s,
                                           self._unsigned_allowed)  # fmt: skip
            self.signing.tx.timestamp = max(self.signing.tx.timestamp, initial_timestamp)
        self.decoder.verifier = self.signing

    def encode(self, msg: mavlink.MAVLink_message, link: object = None) -> bytes | None:
        """One MAVLink 2 frame of ``msg`` for ``link`` (any hashable naming the peer
        link, e.g. its address; None: one default link). The link's sequence number is
        written into the frame and then advanced modulo 256: pymavlink's ``pack()``
        uses ``mav.seq`` but never advances it (only ``MAVLink.send`` does). The hot
        messages of a lockstep period are packed by :class:`quadcore.wire.fastpath.FastEncoder`
        (the same bytes, a third of the time; anything it does not take, pymavlink). None
        (counted, no sequence number used) if the message cannot be packed, so that
        one bad field never stops the vehicle."""
        seq = self._tx_seq.get(link, 0)
        self.mav.seq = seq
        try:
            frame = self._fast.pack(msg, self.mav) or msg.pack(self.mav)
        except Exception:  # struct.error / OverflowError on an out-of-range field
            self.tx_encode_errors += 1
            return None
        self._tx_seq[link] = (seq + 1) & 0xFF
        self.tx_messages += 1
        return frame

    def decode(
        self, data: bytes, drop: Callable[[int, int, int], bool] | None = None
    ) -> list[mavlink.MAVLink_message]:
        """All valid MAVLink messages in ``data``; everything else is counted
        (:class:`quadcore.wire.datagram.DatagramDecoder`). A frame that ``drop`` (a pure
        predicate on msgid, sysid, compid) says the caller would ignore is CRC-checked
        and judged by the signing verifier but not parsed (a few us instead of ~30 us
        under load): counted, kept in :attr:`fast_dropped` and not returned."""
        return self.decoder.decode(data, drop)
