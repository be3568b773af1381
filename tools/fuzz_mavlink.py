"""Seeded MAVLink fuzzing: a pure frame generator and a harness against sim_bridge.

Generator API (stable: the offboard tests import it)
----------------------------------------------------

``generate_frames(seed, n, target_system=1, target_component=1, *, message_types=None,
src_system=66, src_component=1) -> Iterator[bytes]``
    ``n`` datagram payloads, a pure function of the arguments (same arguments, same
    bytes, on any machine). Each item is one UDP datagram's payload: usually one frame,
    sometimes several. ``message_types`` are pymavlink message names (e.g.
    ``"SET_ATTITUDE_TARGET"``) the valid-looking frames are built from; None means
    ``VEHICLE_INBOUND + VEHICLE_TELEMETRY``. Pass ``VEHICLE_TELEMETRY`` with
    ``src_system=1, src_component=1`` to impersonate the vehicle towards a client.

``generate_labelled(...)`` (same arguments) yields ``(kind, payload)``; kinds are
``KINDS``:

- ``garbage``: random bytes (1..300), sometimes starting with a MAVLink magic byte
- ``truncated``: a valid frame cut short
- ``oversized``: a valid frame with its length byte raised / bytes appended / a
  255-byte payload with a wrong CRC
- ``bitflip``: a valid frame with 1..4 bits flipped (header, payload or CRC)
- ``mutated``: a *valid* frame (correct CRC) whose fields carry extreme values: NaN,
  +-inf, +-3.4e38, denormals, -0.0, integer min/max, out-of-range enums, handled
  command ids with extreme params, known parameter names, wrong target ids
- ``random_payload``: a valid frame (correct CRC) around random payload bytes
- ``mavlink1``: a MAVLink 1 frame (valid or corrupted)
- ``signed_junk``: a frame with the signed flag: either set after the CRC with a
  random signature block, or properly signed with a random key (good CRC, wrong
  signature)
- ``multi``: 2..5 of the above in one datagram

``VEHICLE_INBOUND`` — every message type sim_bridge handles; ``VEHICLE_TELEMETRY`` —
every type it sends (what a client's receive path parses).

Harness
-------

``python -m tools.fuzz_mavlink --target vehicle --frames 100000 [--seed 1]`` starts a
sim_bridge process (airborne, logging) on free loopback ports, sends the frames at
``--rate`` datagrams/s from one socket, and from a second socket (sysid 255) probes
every 0.25 s with COMMAND_LONG REQUEST_MESSAGE(AUTOPILOT_VERSION) and watches the
vehicle's HEARTBEATs and state. It checks: the process is alive and exits 0 on
SIGINT, nothing on stderr but the stats line, no handler errors, every probe ACKed,
heartbeat gaps <= 1.5 s of vehicle time (the newest state stamp before each; the
wall-clock gap, which also holds how far a loaded machine let the vehicle fall
behind real time, is reported as ``heartbeat_gap_wall_max_s``), one heartbeat per
second of vehicle time, published and logged (truth.csv) state finite. It prints a
JSON summary and exits 0 if all checks passed, else 1. ``run_vehicle_fuzz()`` is the
same as a function (the test suite uses it with a few thousand frames).
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import random  # noqa: E402
import select  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import struct  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterator, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

from pymavlink.dialects.v10 import common as mavlink1  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

M = mavlink
REPO = Path(__file__).resolve().parent.parent

VEHICLE_INBOUND: tuple[str, ...] = (
    "HEARTBEAT",
    "COMMAND_LONG",
    "COMMAND_INT",
    "TIMESYNC",
    "PING",
    "PARAM_REQUEST_LIST",
    "PARAM_REQUEST_READ",
    "PARAM_SET",
    "HIL_ACTUATOR_CONTROLS",
    "SET_ACTUATOR_CONTROL_TARGET",
    "SET_ATTITUDE_TARGET",
    "SET_POSITION_TARGET_LOCAL_NED",
)
VEHICLE_TELEMETRY: tuple[str, ...] = (
    "HEARTBEAT",
    "ATTITUDE",
    "ATTITUDE_QUATERNION",
    "LOCAL_POSITION_NED",
    "ODOMETRY",
    "GLOBAL_POSITION_INT",
    "GPS_RAW_INT",
    "HIGHRES_IMU",
    "TIMESYNC",
    "SYS_STATUS",
    "EXTENDED_SYS_STATE",
    "ALTITUDE",
    "HOME_POSITION",
    "BATTERY_STATUS",
    "ACTUATOR_OUTPUT_STATUS",
    "COMMAND_ACK",
    "STATUSTEXT",
    "PARAM_VALUE",
    "AUTOPILOT_VERSION",
    "MESSAGE_INTERVAL",
    "PING",
)
KINDS = (
    "garbage",
    "truncated",
    "oversized",
    "bitflip",
    "mutated",
    "random_payload",
    "mavlink1",
    "signed_junk",
    "multi",
)
_WEIGHTS = (8, 10, 8, 14, 36, 8, 5, 5, 6)

HANDLED_COMMANDS = (400, 176, 22, 21, 512, 511, 510, 520, 410)
PARAM_NAMES = (
    b"COM_OF_LOSS_T",
    b"COM_OBL_RC_ACT",
    b"COM_DISARM_LAND",
    b"COM_DISARM_PRFLT",
    b"MIS_TAKEOFF_ALT",
    b"MPC_TKO_SPEED",
    b"MPC_LAND_SPEED",
    b"MPC_THR_HOVER",
    b"MAV_SYS_ID",
)
F32_MAX = 3.4028234663852886e38
FLOAT_EXTREMES = (
    math.nan,
    math.inf,
    -math.inf,
    F32_MAX,
    -F32_MAX,
    1e30,
    -1e30,
    1e-45,
    -0.0,
    0.0,
    1.0,
    -1.0,
    21196.0,
    4e9,
)
_INT_RANGES = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}
_TARGET_FIELDS = ("target_system", "target_component")


def _classes(message_types: Sequence[str]) -> list[type]:
    out = []
    for name in message_types:
        cls = getattr(M, f"MAVLink_{name.lower()}_message", None)
        if cls is None:
            raise ValueError(f"unknown MAVLink message type {name!r}")
        out.append(cls)
    return out


def _scalar(rng: random.Random, ftype: str, name: str, tgt: tuple[int, int]) -> object:
    if ftype in ("float", "double"):
        r = rng.random()
        if r < 0.5:
            return rng.choice(FLOAT_EXTREMES)
        if r < 0.8:
            return rng.uniform(-2.0, 2.0)
        return rng.uniform(-1e6, 1e6)
    lo, hi = _INT_RANGES.get(ftype, (0, 255))
    if name in _TARGET_FIELDS:
        r = rng.random()
        if r < 0.6:
            return tgt[_TARGET_FIELDS.index(name)]
        return rng.choice((0, 0, 2, 255, rng.randint(lo, hi)))
    if name == "command":
        return rng.choice(HANDLED_COMMANDS) if rng.random() < 0.8 else rng.randint(lo, hi)
    r = rng.random()
    if r < 0.3:
        return rng.choice((lo, hi, 0, 1))
    if r < 0.6:
        return rng.randint(0, min(hi, 16))
    return rng.randint(lo, hi)


def _fields(rng: random.Random, cls: type, tgt: tuple[int, int]) -> list:
    vals = []
    for name, ftype, alen in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths, strict=True):
        if ftype == "char":
            if name == "param_id" and rng.random() < 0.7:
                v = rng.choice(PARAM_NAMES)
            else:
                v = bytes(rng.randrange(256) for _ in range(rng.randrange(max(alen, 1) + 1)))
            vals.append(v[: max(alen, 1)])
        elif alen:
            vals.append([_scalar(rng, ftype, name, tgt) for _ in range(alen)])
        else:
            vals.append(_scalar(rng, ftype, name, tgt))
    return vals


def _valid_frame(rng: random.Random, mav: M.MAVLink, classes: list[type], tgt) -> bytes:  # noqa: ANN001
    cls = rng.choice(classes)
    for _ in range(8):
        try:
            return bytes(cls(*_fields(rng, cls, tgt)).pack(mav))
        except (struct.error, OverflowError, ValueError, TypeError):
            continue
    return bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav))


def _random_payload_frame(rng: random.Random, mav: M.MAVLink, classes: list[type]) -> bytes:
    cls = rng.choice(classes)
    payload = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 256)))
    hdr = struct.pack(
        "<BBBBBBBHB", 0xFD, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
        cls.id & 0xFFFF, cls.id >> 16,
    )  # fmt: skip
    mav.seq = (mav.seq + 1) % 256
    crc = M.x25crc(hdr[1:] + payload)
    crc.accumulate(struct.pack("B", cls.crc_extra))
    return hdr + payload + struct.pack("<H", crc.crc)


def _one(rng: random.Random, kind: str, mav, mav1, classes, tgt) -> bytes:  # noqa: ANN001
    if kind == "garbage":
        body = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
        return (bytes([rng.choice((0xFD, 0xFE))]) + body) if rng.random() < 0.5 else body
    if kind == "random_payload":
        return _random_payload_frame(rng, mav, classes)
    if kind == "mavlink1":
        cls = rng.choice(
            [getattr(mavlink1, c.__name__) for c in classes if hasattr(mavlink1, c.__name__)]
            or [mavlink1.MAVLink_heartbeat_message]
        )
        try:
            f = bytearray(cls(*_fields(rng, cls, tgt)).pack(mav1))
        except (struct.error, OverflowError, ValueError, TypeError):
            f = bytearray(mavlink1.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav1))
        if rng.random() < 0.5:
            f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)
        return bytes(f)
    f = bytearray(_valid_frame(rng, mav, classes, tgt))
    if kind == "mutated":
        return bytes(f)
    if kind == "truncated":
        return bytes(f[: rng.randrange(1, len(f))])
    if kind == "oversized":
        r = rng.random()
        if r < 0.4:
            f[1] = min(255, f[1] + rng.randint(1, 255))
            return bytes(f)
        if r < 0.7:
            return bytes(f) + bytes(rng.randrange(256) for _ in range(rng.randint(1, 600)))
        f[1] = 255
        return bytes(f[:10]) + bytes(rng.randrange(256) for _ in range(257))
    if kind == "bitflip":
        for _ in range(rng.randint(1, 4)):
            i = rng.randrange(len(f))
            f[i] ^= 1 << rng.randrange(8)
        return bytes(f)
    if kind == "signed_junk":
        if rng.random() < 0.5:  # flag set after the CRC, random signature block
            f[2] |= M.MAVLINK_IFLAG_SIGNED
            return bytes(f) + bytes(rng.randrange(256) for _ in range(13))
        # a well-formed frame signed with a random key (good CRC, wrong signature)
        signer = M.MAVLink(None, srcSystem=mav.srcSystem, srcComponent=mav.srcComponent)
        sg = signer.signing
        sg.secret_key = bytes(rng.randrange(256) for _ in range(32))
        sg.sign_outgoing, sg.link_id = True, rng.randrange(256)
        sg.timestamp = rng.randrange(2**48 - 1)
        signer.seq = mav.seq
        return _valid_frame(rng, signer, classes, tgt)
    raise ValueError(kind)


def generate_labelled(
    seed: int,
    n: int,
    target_system: int = 1,
    target_component: int = 1,
    *,
    message_types: Sequence[str] | None = None,
    src_system: int = 66,
    src_component: int = 1,
) -> Iterator[tuple[str, bytes]]:
    """``(kind, datagram)`` pairs; see the module docstring. Pure function of the args."""
    rng = random.Random(seed)
    classes = _classes(message_types or VEHICLE_INBOUND + VEHICLE_TELEMETRY)
    mav = M.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    mav1 = mavlink1.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    tgt = (target_system, target_component)
    plain = KINDS[:-1]
    for _ in range(n):
        kind = rng.choices(KINDS, _WEIGHTS)[0]
        if kind == "multi":
            parts = [_one(rng, rng.choice(plain), mav, mav1, classes, tgt)
                     for _ in range(rng.randint(2, 5))]  # fmt: skip
            yield kind, b"".join(parts)[:65000]
        else:
            yield kind, _one(rng, kind, mav, mav1, classes, tgt)


def generate_frames(
    seed: int,
    n: int,
    target_system: int = 1,
    target_component: int = 1,
    *,
    message_types: Sequence[str] | None = None,
    src_system: int = 66,
    src_component: int = 1,
) -> Iterator[bytes]:
    """``n`` fuzz datagrams; a pure function of the arguments (see the module docstring)."""
    for _kind, data in generate_labelled(
        seed, n, target_system, target_component, message_types=message_types,
        src_system=src_system, src_component=src_component,
    ):  # fmt: skip
        yield data


# ------------------------------------------------------------------ harness
def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _finite_state(m: M.MAVLink_message) -> bool:
    t = m.get_type()
    if t == "LOCAL_POSITION_NED":
        vals = (m.x, m.y, m.z, m.vx, m.vy, m.vz)
    elif t == "ODOMETRY":
        vals = (m.x, m.y, m.z, *m.q, m.vx, m.vy, m.vz)
    elif t == "ATTITUDE":
        vals = (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
    else:
        return True
    return all(math.isfinite(v) for v in vals)


# state streams stamped with the vehicle's boot time (field, to seconds): the monitor's
# view of the vehicle clock (several, as the fuzz may turn single streams off)
VEHICLE_CLOCK = {
    "ATTITUDE": ("time_boot_ms", 1e-3),  # 100 Hz by default
    "ATTITUDE_QUATERNION": ("time_boot_ms", 1e-3),
    "LOCAL_POSITION_NED": ("time_boot_ms", 1e-3),
    "GLOBAL_POSITION_INT": ("time_boot_ms", 1e-3),
    "ODOMETRY": ("time_usec", 1e-6),
}


def run_vehicle_fuzz(
    frames: int,
    seed: int = 1,
    rate_hz: float = 10_000.0,
    extra_args: Sequence[str] = (),
    log_dir: str | None = None,
    signing_key_file: str | None = None,
) -> dict:
    """Fuzz a fresh sim_bridge process; returns a summary with ``ok`` and ``failures``.
    With ``signing_key_file`` the vehicle runs with signing and the probes are signed
    (the fuzz frames are not, apart from the ``signed_junk`` kind)."""
    api, vport = _free_port(), _free_port()
    while vport == api:
        vport = _free_port()
    tmp = None
    if log_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="fuzz_vehicle_")
        log_dir = tmp.name
    cmd = [
        sys.executable, "-m", "sim_bridge.cli", "--udp", str(api), "--bind-port", str(vport),
        "--gcs-port", "0", "--start", "hover", "--log", log_dir, *extra_args,
    ]  # fmt: skip
    if signing_key_file:
        cmd += ["--signing-key-file", signing_key_file]
    proc = subprocess.Popen(
        cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    mon = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mon.bind(("127.0.0.1", api))
    fz = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fz.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # the vehicle answers it too
    fz.bind(("127.0.0.1", 0))
    target = ("127.0.0.1", vport)
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True  # keyless: parses signed frames without judging them
    probe_mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    if signing_key_file:
        from quadcore.io.keyfile import load_signing_key

        sg = probe_mav.signing
        sg.secret_key, sg.sign_outgoing, sg.link_id = load_signing_key(signing_key_file), True, 5
        sg.timestamp = int((time.time() - 1420070400) * 100_000)
    res: dict = {"frames": frames, "seed": seed, "failures": []}
    fail = res["failures"].append
    hb_times: list[float] = []  # wall clock (monotonic) at arrival
    hb_vehicle_s: list[float] = []  # vehicle time: the newest ATTITUDE time before it
    vehicle_s: float | None = None
    probes_sent, probe_ack_lat = 0, []
    probe_pending: float | None = None
    nonfinite = 0
    kinds: dict[str, int] = {}

    def poll(timeout: float) -> None:
        nonlocal probe_pending, nonfinite, vehicle_s
        end = time.monotonic() + timeout
        while True:
            r, _, _ = select.select([mon], [], [], max(0.0, end - time.monotonic()))
            if not r:
                return
            while True:
                try:
                    data = mon.recv(65535, socket.MSG_DONTWAIT)
                except BlockingIOError:
                    break
                now = time.monotonic()
                for m in mav.parse_buffer(data) or []:
                    t = m.get_type()
                    if m.get_srcSystem() != 1:
                        continue
                    if t == "HEARTBEAT":
                        hb_times.append(now)
                        if vehicle_s is not None:
                            hb_vehicle_s.append(vehicle_s)
                        continue
                    if t in VEHICLE_CLOCK:  # the newest vehicle time seen
                        field, scale = VEHICLE_CLOCK[t]
                        stamp = getattr(m, field) * scale
                        vehicle_s = stamp if vehicle_s is None else max(vehicle_s, stamp)
                    if t == "COMMAND_ACK" and m.command == 512 and m.target_system == 255:
                        if probe_pending is not None:
                            probe_ack_lat.append(now - probe_pending)
                            probe_pending = None
                    elif not _finite_state(m):
                        nonfinite += 1
            if time.monotonic() >= end:
                return

    def probe() -> None:
        nonlocal probes_sent, probe_pending
        if probe_pending is not None and time.monotonic() - probe_pending > 2.0:
            fail(f"probe {probes_sent} not answered within 2 s")
            probe_pending = None
        if probe_pending is None:
            mon.sendto(
                M.MAVLink_command_long_message(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(probe_mav),
                target,
            )
            probes_sent += 1
            probe_pending = time.monotonic()

    try:
        banner = proc.stdout.readline()
        if not banner:
            fail(f"vehicle did not start: {proc.stderr.read()}")
            return res
        probe()
        poll(1.0)  # first heartbeat and probe answer
        if not hb_times:
            fail("no heartbeat before fuzzing")
        t0 = time.monotonic()
        next_probe = t0 + 0.25
        batch = max(1, int(rate_hz / 1000))
        sent = 0
        for kind, data in generate_labelled(seed, frames):
            kinds[kind] = kinds.get(kind, 0) + 1
            try:
                fz.sendto(data, target)
            except OSError:
                pass
            sent += 1
            if sent % batch == 0:
                now = time.monotonic()
                ahead = t0 + sent / rate_hz - now
                poll(max(0.0, ahead))
                if now >= next_probe:
                    probe()
                    next_probe = now + 0.25
                try:  # the vehicle also answers the fuzz socket: discard
                    while fz.recv(65535, socket.MSG_DONTWAIT):
                        pass
                except BlockingIOError:
                    pass
            if proc.poll() is not None:
                fail(f"vehicle exited during fuzzing (rc {proc.returncode})")
                break
        res["send_s"] = round(time.monotonic() - t0, 2)
        t_end = time.monotonic()
        while time.monotonic() - t_end < 1.5:  # heartbeats and probes after the storm
            probe()
            poll(0.25)
        if probe_pending is not None:
            poll(2.0)
            if probe_pending is not None:
                fail("last probe not answered within 2 s")
        if not hb_times:
            hb_times.append(t0)  # none at all: the gap runs from the start of the storm
        # Heartbeats are due every second of vehicle time: the gap is judged in the
        # vehicle's time (a frame that stopped them would show there), not on the
        # wall clock, where it also holds how far a loaded machine let the vehicle
        # fall behind real time (reported, and the lateness; a benchmark matter).
        gaps = [b - a for a, b in zip(hb_times, hb_times[1:], strict=False)]
        gaps.append(time.monotonic() - hb_times[-1])
        res["heartbeats"] = len(hb_times)
        res["heartbeat_gap_wall_max_s"] = round(max(gaps), 3)
        if vehicle_s is not None:
            hb_vehicle_s.append(vehicle_s)  # up to the newest state: no heartbeat since?
        vgaps = [b - a for a, b in zip(hb_vehicle_s, hb_vehicle_s[1:], strict=False)]
        res["heartbeat_gap_max_s"] = round(max(vgaps), 3) if vgaps else None
        if not vgaps or max(vgaps) > 1.5:
            fail(f"heartbeat gap {res['heartbeat_gap_max_s']} s (vehicle time) > 1.5 s")
        res["probes"] = probes_sent
        res["probes_answered"] = len(probe_ack_lat)
        res["probe_ack_latency_max_ms"] = (
            round(max(probe_ack_lat) * 1e3, 2) if probe_ack_lat else None
        )
        if len(probe_ack_lat) < probes_sent:
            fail(f"{probes_sent - len(probe_ack_lat)} of {probes_sent} probes unanswered")
        res["nonfinite_state_messages"] = nonfinite
        if nonfinite:
            fail(f"{nonfinite} non-finite state messages")
        res["kinds"] = kinds
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            _out, err = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            _out, err = proc.communicate()
            fail("vehicle did not stop on SIGINT")
        mon.close()
        fz.close()
    res["returncode"] = proc.returncode
    if proc.returncode != 0:
        fail(f"vehicle exit code {proc.returncode}")
    other = [ln for ln in err.splitlines() if ln and not ln.startswith("sim_bridge: stats ")]
    if other:
        fail(f"unexpected stderr: {other[:5]}")
    stats_lines = [ln for ln in err.splitlines() if ln.startswith("sim_bridge: stats ")]
    if stats_lines:
        st = json.loads(stats_lines[-1].split("sim_bridge: stats ", 1)[1])
        res["vehicle"] = {
            "rx_datagrams": st["link"]["rx_datagrams"],
            "codec": st["codec"],
            "handler_errors": st["server"]["handler_errors"],
            "setpoints": st["setpoints"],
            "signing": st.get("signing"),
            "lateness_p99_ms": st["lateness_p99_ms"],
            "lateness_max_ms": st["lateness_max_ms"],
            "sim_time_s": st["sim_time_s"],
        }
        if st["server"]["handler_errors"]:
            fail(f"{st['server']['handler_errors']} handler errors")
        if st["sim_time_s"] - len(hb_times) > 2.0:  # 1 Hz of vehicle time, whatever was seen
            fail(f"{len(hb_times)} heartbeats in {st['sim_time_s']:.1f} s of vehicle time")
    else:
        fail("no stats line")
    truth = Path(log_dir) / "truth.csv"
    rows = 0
    with open(truth) as f:
        reader = csv.reader(f)
        next(reader)
        for row in reader:
            rows += 1
            if not all(math.isfinite(float(v)) for v in row[4:]):
                fail(f"non-finite truth row at t={row[0]}")
                break
    res["truth_rows"] = rows
    if tmp is not None:
        tmp.cleanup()
    res["ok"] = not res["failures"]
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--target", choices=("vehicle",), default="vehicle")
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rate", type=float, default=10_000.0, help="datagrams per second")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    res = run_vehicle_fuzz(args.frames, args.seed, args.rate)
    res["wall_s"] = round(time.monotonic() - t0, 1)
    print(json.dumps(res, indent=1))
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
