"""The hot-message fast paths against pymavlink's generic ones, for tools/bench.py
(section ``codec_fastpath``): per message of a lockstep period, pymavlink's
``msg.pack(mav)`` and ``mav.decode(frame)`` beside quadcore.wire.fastpath's
``FastEncoder.pack`` and ``FastDecoder.decode`` of the same message and frame
(the same bytes and objects: tests/unit/test_wire_fastpath.py), alternating."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable


def _alternate(fns: dict[str, Callable[[], object]], repeats: int, inner: int) -> dict[str, float]:
    """Median us per call of each function, the functions alternating per repeat."""
    per: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(inner):
                fn()
            per[name].append((time.perf_counter() - t0) / inner * 1e6)
    return {k: statistics.median(v) for k, v in per.items()}


def hot_messages(M) -> dict:  # noqa: ANN001 (a pymavlink dialect module)
    """One message of each kind a lockstep period carries (PX4 persona, motors)."""
    nan21 = [math.nan] * 21
    return {
        "ODOMETRY": M.MAVLink_odometry_message(
            123456,
            1,
            12,
            1.0,
            2.0,
            -3.0,
            [1.0, 0.0, 0.0, 0.0],
            0.1,
            0.2,
            0.3,
            0.01,
            0.02,
            0.03,
            nan21,
            nan21,
            0,
            1,
            100,
        ),  # fmt: skip
        "ACTUATOR_OUTPUT_STATUS": M.MAVLink_actuator_output_status_message(
            123456, 0xF, [520.0, 530.0, 540.0, 550.0] + [0.0] * 28
        ),
        "HIL_ACTUATOR_CONTROLS": M.MAVLink_hil_actuator_controls_message(
            123456, [0.5, 0.51, 0.52, 0.53] + [0.0] * 12, 128, 1
        ),
        "SET_ATTITUDE_TARGET": M.MAVLink_set_attitude_target_message(
            1000, 1, 1, 0x07, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.34
        ),
    }


def bench_codec_fastpath(q: bool) -> dict:
    from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: N812

    from quadcore.wire.fastpath import FastDecoder, FastEncoder

    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    enc, dec = FastEncoder(M), FastDecoder(M)
    out: dict = {}
    inner, repeats = (300, 5) if q else (2000, 11)
    for name, msg in hot_messages(M).items():
        frame = bytes(msg.pack(mav))
        assert enc.pack(msg, mav) == frame  # the same bytes (the tests prove it generally)
        r = _alternate(
            {
                "pymavlink_encode": lambda m=msg: m.pack(mav),
                "fast_encode": lambda m=msg: enc.pack(m, mav),
                "pymavlink_decode": lambda f=frame: mav.decode(bytearray(f)),
                "fast_decode": lambda f=frame: dec.decode(f),
            },
            repeats,
            inner,
        )
        out[name] = {
            **{f"{k}_us": v for k, v in r.items()},
            "ratio encode fast / pymavlink": r["fast_encode"] / r["pymavlink_encode"],
            "ratio decode fast / pymavlink": r["fast_decode"] / r["pymavlink_decode"],
        }
    return out
