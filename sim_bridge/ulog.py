"""ULog, PX4's log format: a pure encoder and a queued file sink.

Format (PX4-Autopilot docs/en/dev_log/ulog_file_format.md, commit ccd186d9), all
little endian:

- header, 16 bytes: magic ``ULog`` 0x01 0x12 0x35, version 1, uint64 start time [us];
- every message: uint16 ``msg_size`` (without this 3-byte header), uint8 ``msg_type``;
- definitions: 'B' flag bits first (8 compat + 8 incompat flag bytes, 3 uint64
  appended offsets; all zero here), then 'I' information (``uint8 key_len``, key
  ``"<type> <name>"``, value bytes), 'F' formats (``"name:type field;type field;"``),
  'P' parameters (as 'I'; type ``int32_t`` or ``float``);
- data: 'A' subscriptions (uint8 multi_id, uint16 msg_id, name), then 'D' data
  (uint16 msg_id, the fields packed in format order, no padding) and 'L' logged
  strings (uint8 level '0'..'7', uint64 timestamp [us], text); 'P' for a parameter
  changed while running.

Every topic's first field is ``uint64_t timestamp`` [us], monotonic per topic.

:class:`ULogWriter` queues a data message as (topic index, values) and packs and
writes in :meth:`ULogWriter.drain`, off the control path, as quadcore/io/tlog.py does;
:meth:`ULogWriter.flush` and :meth:`ULogWriter.close` drain first, so a log closed
on any exit path holds whole messages.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

FILE_MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
_CODES = {
    "int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i",
    "uint32_t": "I", "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d",
    "bool": "?", "char": "c",
}  # fmt: skip
_FIELD = re.compile(r"^([a-z0-9_]+)(?:\[(\d+)\])?$")
_HDR = struct.Struct("<HB")


@dataclass(frozen=True)
class Topic:
    """A logged topic: its name and fields ``(type, name)``, ``type`` a ULog basic
    type, optionally an array ``float[4]``. The first field must be the uint64_t
    timestamp. ``pack(values)`` takes one value per scalar, arrays flattened."""

    name: str
    fields: tuple[tuple[str, str], ...]
    _struct: struct.Struct = field(init=False, repr=False, compare=False)
    _data: struct.Struct = field(init=False, repr=False, compare=False)  # 'D' + header

    def __post_init__(self) -> None:
        if self.fields[:1] != (("uint64_t", "timestamp"),):
            raise ValueError(f"topic {self.name}: the first field must be uint64_t timestamp")
        codes = []
        for ftype, _name in self.fields:
            m = _FIELD.match(ftype)
            if m is None or m.group(1) not in _CODES:
                raise ValueError(f"topic {self.name}: unknown type {ftype!r}")
            codes.append(_CODES[m.group(1)] * int(m.group(2) or 1))
        object.__setattr__(self, "_struct", struct.Struct("<" + "".join(codes)))
        object.__setattr__(self, "_data", struct.Struct("<HBH" + "".join(codes)))

    @property
    def format(self) -> str:
        return f"{self.name}:" + "".join(f"{t} {n};" for t, n in self.fields)

    def pack(self, values: tuple) -> bytes:
        return self._struct.pack(*values)

    def data_message(self, msg_id: int, values: tuple) -> bytes:
        """The whole 'D' message of one sample (one struct call: what drain costs)."""
        return self._data.pack(self._struct.size + 2, 68, msg_id, *values)  # 68 = 'D'


def message(msg_type: str, payload: bytes) -> bytes:
    """One ULog message: the 3-byte header and ``payload``."""
    return _HDR.pack(len(payload), ord(msg_type)) + payload


def file_header(start_us: int = 0) -> bytes:
    return FILE_MAGIC + bytes([VERSION]) + struct.pack("<Q", start_us)


def flag_bits() -> bytes:
    """'B': no compatible or incompatible flags, no appended data."""
    return message("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))


def format_message(topic: Topic) -> bytes:
    return message("F", topic.format.encode())


def _key_value(key: str, value: bytes) -> bytes:
    k = key.encode()
    return bytes([len(k)]) + k + value


def info(name: str, value: str | int) -> bytes:
    """'I': a string (``char[len] name``) or a uint32_t value."""
    if isinstance(value, str):
        v = value.encode()
        return message("I", _key_value(f"char[{len(v)}] {name}", v))
    return message("I", _key_value(f"uint32_t {name}", struct.pack("<I", value)))


def parameter(name: str, value: float, is_int: bool) -> bytes:
    """'P': an int32_t or float parameter."""
    if is_int:
        return message("P", _key_value(f"int32_t {name}", struct.pack("<i", int(value))))
    return message("P", _key_value(f"float {name}", struct.pack("<f", value)))


def add_logged(msg_id: int, topic_name: str, multi_id: int = 0) -> bytes:
    return message("A", struct.pack("<BH", multi_id, msg_id) + topic_name.encode())


def data(msg_id: int, packed: bytes) -> bytes:
    return message("D", struct.pack("<H", msg_id) + packed)


def logged_string(level: int, timestamp_us: int, text: str) -> bytes:
    """'L': ``level`` 0 (emergency) .. 7 (debug), the MAVLink severities."""
    return message("L", struct.pack("<BQ", ord("0") + level, timestamp_us) + text.encode())


class ULogWriter:
    """A ULog file: the definitions at once, then queued data (see module doc)."""

    def __init__(self, path: Path, topics: tuple[Topic, ...], infos: dict[str, str | int]) -> None:
        self.topics = topics
        self.f: IO[bytes] = open(path, "wb")  # noqa: SIM115 - closed in close()
        head = [file_header(0), flag_bits()]
        head += [info(k, v) for k, v in infos.items()]
        head += [format_message(t) for t in topics]
        self.f.write(b"".join(head))
        self._subscribed = False
        self._queued: list[tuple] = []  # (topic index, values) | (None, bytes)
        self.messages = 0

    def parameters(self, params: list[tuple[str, float, bool]]) -> None:
        """Initial parameter values (name, value, is_int): before any data, so that
        they belong to the definitions section."""
        if self._subscribed:
            raise RuntimeError("ULog parameters after the first data")
        self.f.write(b"".join(parameter(*p) for p in params))

    def write(self, topic_index: int, values: tuple) -> None:
        """Queue one sample of ``topics[topic_index]`` (a tuple append)."""
        self._queued.append((topic_index, values))

    def write_raw(self, msg: bytes) -> None:
        """Queue a ready data-section message ('L', or 'P' for a changed parameter)."""
        self._queued.append((None, msg))

    def drain(self, batch: int = 64) -> None:
        """Pack and write the queued messages (to the file's buffer) once at least
        ``batch`` are queued (fewer, larger writes; :meth:`flush` writes all)."""
        q = self._queued
        if len(q) < batch or not q:
            return
        out = []
        if not self._subscribed:
            out += [add_logged(i, t.name) for i, t in enumerate(self.topics)]
            self._subscribed = True
        topics = self.topics
        for i, v in q:
            out.append(v if i is None else topics[i].data_message(i, v))
        self.messages += len(q)
        q.clear()
        self.f.write(b"".join(out))

    def flush(self) -> None:
        self.drain(batch=1)
        self.f.flush()

    def close(self) -> None:
        if not self.f.closed:
            self.flush()
            self.f.close()
