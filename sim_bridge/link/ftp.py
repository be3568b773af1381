"""MAVLink FTP (FILE_TRANSFER_PROTOCOL) as PX4 answers it, with no files (pure).

The vehicle has no file system to offer, so every request is answered at once as
PX4's single-session server (src/modules/mavlink/mavlink_ftp.cpp, PX4-Autopilot commit
85e60904, ``MavlinkFTP::_process_request``) answers it when the file or directory
does not exist: a NAK carrying the error code, instead of silence. Silence costs a
GCS its FTP timeouts (MAVProxy 1.8.75 waited ~11 s before falling back to
PARAM_REQUEST_LIST); a NAK lets it fall back at once.

The reply is the request's payload with ``seq_number + 1``, ``req_opcode`` = the
request's opcode, opcode ACK (128) or NAK (129), size 1 and data[0] = the error code
(size 2 with errno in data[1] for FailErrno). A request repeated with the same
sequence number (its reply was lost) is answered with the same reply, as PX4 does.

- None (0), ResetSessions (2): ACK;
- TerminateSession (1), ReadFile (5), BurstReadFile (15), WriteFile (7): NAK
  InvalidSession (4): no session is ever open;
- ListDirectory (3), OpenFileRO (4), RemoveFile (8), RemoveDirectory (10),
  TruncateFile (12), Rename (13), CalcFileCRC32 (14): NAK FileNotFound (10) (PX4:
  stat/open fails with ENOENT);
- CreateFile (6), OpenFileWO (11), CreateDirectory (9): NAK FailErrno (2) with errno
  EROFS (30): nothing can be written;
- size > 239: NAK InvalidDataSize (3); any other opcode: NAK UnknownCommand (7).

PX4's main branch serves ``@PARAM/param.pck`` since 2026 (mavlink_ftp_param.cpp,
commit 2c182b74); the file server read here (commit 85e60904) answers it
FileNotFound, as this one does (not checked against a PX4 release tag).
"""

from __future__ import annotations

import struct

# opcodes and error codes (MAVLink FTP; PX4 mavlink_ftp.h, MAVProxy mavproxy_ftp.py)
OP_NONE, OP_TERMINATE, OP_RESET, OP_LIST, OP_OPEN_RO, OP_READ = 0, 1, 2, 3, 4, 5
OP_CREATE, OP_WRITE, OP_REMOVE_FILE, OP_CREATE_DIR, OP_REMOVE_DIR = 6, 7, 8, 9, 10
OP_OPEN_WO, OP_TRUNCATE, OP_RENAME, OP_CRC32, OP_BURST_READ = 11, 12, 13, 14, 15
RSP_ACK, RSP_NAK = 128, 129
ERR_FAIL_ERRNO, ERR_INVALID_DATA_SIZE, ERR_INVALID_SESSION = 2, 3, 4
ERR_UNKNOWN_COMMAND, ERR_FILE_NOT_FOUND = 7, 10
EROFS = 30
MAX_DATA = 239  # 251-byte payload - 12-byte header

_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, ofs
_ACKED = frozenset({OP_NONE, OP_RESET})
_NO_SESSION = frozenset({OP_TERMINATE, OP_READ, OP_BURST_READ, OP_WRITE})
_NOT_FOUND = frozenset(
    {OP_LIST, OP_OPEN_RO, OP_REMOVE_FILE, OP_REMOVE_DIR, OP_TRUNCATE, OP_RENAME, OP_CRC32}
)
_READ_ONLY = frozenset({OP_CREATE, OP_OPEN_WO, OP_CREATE_DIR})


def error_of(opcode: int, size: int) -> tuple[int, ...]:
    """The NAK data (error code[, errno]) for a request, or () for an ACK."""
    if size > MAX_DATA:
        return (ERR_INVALID_DATA_SIZE,)
    if opcode in _ACKED:
        return ()
    if opcode in _NO_SESSION:
        return (ERR_INVALID_SESSION,)
    if opcode in _NOT_FOUND:
        return (ERR_FILE_NOT_FOUND,)
    if opcode in _READ_ONLY:
        return (ERR_FAIL_ERRNO, EROFS)
    return (ERR_UNKNOWN_COMMAND,)


class FtpServer:
    """Answers FTP payloads; keeps the last reply per requester for repeats."""

    def __init__(self) -> None:
        self._last: dict[tuple[int, int], tuple[int, bytes]] = {}  # src -> (req seq, reply)

    def reply(self, payload: bytes | list[int], src: tuple[int, int]) -> bytes | None:
        """The reply payload (251 bytes) to a request payload from ``src``; None if
        the payload is too short to hold a header."""
        data = bytes(payload)
        if len(data) < _HEADER.size:
            return None
        seq, session, opcode, size, _req, _burst, _pad, offset = _HEADER.unpack_from(data)
        last = self._last.get(src)
        if last is not None and last[0] == seq:
            return last[1]  # the same request again: its reply was lost
        err = error_of(opcode, size)
        out = _HEADER.pack(
            (seq + 1) & 0xFFFF, session, RSP_NAK if err else RSP_ACK, len(err), opcode, 0, 0,
            offset,
        )  # fmt: skip
        out = (out + bytes(err)).ljust(251, b"\x00")
        if len(self._last) > 64:
            self._last.clear()
        self._last[src] = (seq, out)
        return out
