"""The vehicle's parameters (PARAM protocol), backed by the live FC parameters.

The table's names are the persona's (PX4's here, ArduCopter's in
sim_bridge/personas/ardupilot_params.py). REAL32 values travel as floats; integer
values travel "bytewise" as PX4 does (the int's 4 bytes reinterpreted as the float
field; PARAM_SET of an INT32 also accepts a plain integral float, pymavlink/MAVProxy
style) or "cast" as ArduPilot does (the int as a float; PARAM_SET rounds the float
as AP_Param::set_float: +-0.01 then truncation). Read-only parameters and
out-of-range values are refused: the reply is a PARAM_VALUE with the unchanged value
plus a STATUSTEXT (the persona's text). The range of a
parameter that sets an ``fc`` config value is that key's range in
:class:`sim_bridge.config.FcSpec`, declared once.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

from quadcore.config import field_range
from sim_bridge.config import FcSpec
from sim_bridge.fc.commander import FcParams

MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
INT_TYPES = frozenset({MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_INT16, MAV_PARAM_TYPE_INT32})


@dataclass(frozen=True)
class ParamDef:
    name: str
    ptype: int
    get: Callable[[], float]
    set: Callable[[float], None] | None  # None: read-only
    lo: float
    hi: float
    choices: tuple[int, ...] = ()


def int_to_bytewise_float(v: int) -> float:
    return struct.unpack("<f", struct.pack("<i", int(v)))[0]


def bytewise_float_to_int(f: float) -> int:
    return struct.unpack("<i", struct.pack("<f", f))[0]


class ParamTable:
    # the texts of a refusal (PX4 persona; ArduPilot's: personas/ardupilot_params.py)
    read_only_text = "Param {name} is read-only"
    bytewise = True  # integers travel bytewise (PX4); False: C cast (ArduPilot)

    @classmethod
    def from_defs(cls, defs: list[ParamDef], bytewise: bool, read_only_text: str) -> ParamTable:
        t = cls.__new__(cls)
        t.defs = list(defs)
        t.by_name = {d.name: d for d in t.defs}
        t._index = {d.name: i for i, d in enumerate(t.defs)}
        t.bytewise = bytewise
        t.read_only_text = read_only_text
        return t

    def __init__(self, fc: FcParams, hover_thrust_norm: float, sysid: int = 1) -> None:
        def setter(attr: str) -> Callable[[float], None]:
            return lambda v: setattr(fc, attr, float(v))

        def set_obl(v: float) -> None:
            fc.offboard_loss_action = "land" if int(v) == 4 else "hold"

        def fc_param(name: str, attr: str) -> ParamDef:
            """A REAL32 parameter backed by fc.<attr>, with the range of FcSpec.<attr>."""
            lo, hi = field_range(FcSpec, attr)
            return ParamDef(name, MAV_PARAM_TYPE_REAL32, lambda: getattr(fc, attr), setter(attr),
                            lo, hi)  # fmt: skip

        self.defs: list[ParamDef] = [
            fc_param("COM_OF_LOSS_T", "offboard_loss_timeout_s"),
            ParamDef(
                "COM_OBL_RC_ACT", MAV_PARAM_TYPE_INT32,
                lambda: 4 if fc.offboard_loss_action == "land" else 5, set_obl, 4, 5, (4, 5),
            ),
            fc_param("COM_DISARM_LAND", "disarm_after_land_s"),
            fc_param("COM_DISARM_PRFLT", "disarm_preflight_s"),
            fc_param("MIS_TAKEOFF_ALT", "takeoff_altitude_m"),
            fc_param("MPC_TKO_SPEED", "takeoff_speed_m_s"),
            fc_param("MPC_LAND_SPEED", "land_speed_m_s"),
            ParamDef(
                "MPC_THR_HOVER", MAV_PARAM_TYPE_REAL32, lambda: hover_thrust_norm, None, 0.0, 1.0
            ),
            ParamDef("MAV_SYS_ID", MAV_PARAM_TYPE_INT32, lambda: sysid, None, 1, 255),
        ]  # fmt: skip
        self.by_name = {d.name: d for d in self.defs}
        self._index = {d.name: i for i, d in enumerate(self.defs)}

    def __len__(self) -> int:
        return len(self.defs)

    def index_of(self, name: str) -> int:
        return self._index[name]

    def wire_value(self, d: ParamDef) -> float:
        v = d.get()
        if d.ptype in INT_TYPES:
            return int_to_bytewise_float(int(v)) if self.bytewise else float(int(v))
        return float(v)

    def lookup(self, name: str, index: int) -> ParamDef | None:
        if index >= 0:
            return self.defs[index] if index < len(self.defs) else None
        return self.by_name.get(name)

    def set(self, name: str, wire_value: float) -> tuple[ParamDef | None, str | None]:
        """Apply a PARAM_SET; (definition or None if unknown, refusal text or None)."""
        d = self.by_name.get(name)
        if d is None:
            return None, None
        if d.set is None:
            return d, self.read_only_text.format(name=name)
        if d.ptype in INT_TYPES:
            if self.bytewise:
                candidates = [bytewise_float_to_int(wire_value)]
                if math.isfinite(wire_value) and wire_value == int(wire_value):
                    candidates.append(int(wire_value))
            elif math.isfinite(wire_value):  # AP_Param::set_float
                candidates = [int(wire_value + (0.01 if wire_value >= 0 else -0.01))]
            else:
                candidates = []
            ok = [c for c in candidates if (c in d.choices if d.choices else d.lo <= c <= d.hi)]
            if not ok:
                return d, f"Param {name}: value out of range"
            d.set(ok[0])
            return d, None
        if not math.isfinite(wire_value) or not d.lo <= wire_value <= d.hi:
            return d, f"Param {name}: {wire_value} out of range [{d.lo}, {d.hi}]"
        d.set(wire_value)
        return d, None
