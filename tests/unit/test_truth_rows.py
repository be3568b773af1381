"""truth.csv rows (sim_bridge/logs.py TruthWriter): every float reads back exactly
(repr round trip, nan and -0.0 included), the flags as 0/1, the U columns the
mixer's forward map of the rotor speeds logged in the same row."""

from __future__ import annotations

import io
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import load_config, shipped_config
from sim_bridge.logs import TRUTH_COLUMNS, TruthWriter

MIXER = Mixer(load_config(shipped_config("vehicle/px4_quad_x.yaml"), VehicleParams))
N_STATE = 17  # x: position, velocity, quaternion, rates, rotor speeds (13..16)
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


def same(a: float, b: float) -> bool:
    """Equal as logged: nan is nan, and -0.0 is not 0.0."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return a == b and math.copysign(1, a) == math.copysign(1, b)


@settings(max_examples=200, deadline=None)
@given(
    t_s=st.floats(0.0, 1e5),
    mode=st.sampled_from(["hold", "offboard", "land"]),
    armed=st.booleans(),
    landed=st.booleans(),
    x=st.lists(floats, min_size=N_STATE, max_size=N_STATE),
    w_cmd=st.lists(floats, min_size=4, max_size=4),
    dist=st.lists(floats, min_size=6, max_size=6),
    saturated=st.booleans(),
)
def test_a_truth_row_reads_back_exactly(t_s, mode, armed, landed, x, w_cmd, dist, saturated):
    w = TruthWriter.__new__(TruthWriter)  # the writer without its file: a buffer
    w.f, w._queued, w.mixer = io.StringIO(), [], MIXER
    w.write(t_s, mode, armed, landed, x, tuple(w_cmd), tuple(dist), saturated)
    w.drain()
    fields = w.f.getvalue().rstrip("\n").split(",")
    assert len(fields) == len(TRUTH_COLUMNS)
    assert float(fields[0]) == t_s and fields[1] == mode
    assert fields[2:4] == [str(int(armed)), str(int(landed))] and fields[-1] == str(int(saturated))
    vals = [float(f) for f in fields[4:-1]]
    logged = [*x, *w_cmd, *dist]
    assert all(same(a, b) for a, b in zip(vals, logged, strict=False))
    u = vals[len(logged) :]  # U from the rotor speeds, then U_cmd from the commands
    expect = [*MIXER.forward(tuple(x[13:17])), *MIXER.forward(tuple(w_cmd))]
    assert all(same(a, b) for a, b in zip(u, expect, strict=True))
