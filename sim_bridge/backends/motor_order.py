"""Which autopilot output drives which rotor of the airframe (quadcore.airframe).

Our rotors are numbered as ``layout`` says (px4_quad_x: 1 front-right CCW, 2
rear-left CCW, 3 front-left CW, 4 rear-right CW; plus: 1 left, 2 rear, 3 right,
4 front). An autopilot numbers its motors its own way; the permutation is found
by matching each motor's direction from the centre and spin with our rotor
geometry, so a wrong table or layout is an error, never a silent swap.

- PX4: HIL_ACTUATOR_CONTROLS controls[i] is the output function Motor i+1
  (PWM_MAIN_FUNCn = 100 + n), at the position CA_ROTORi_PX/PY (body FRD) with
  spin sign CA_ROTORi_KM (> 0: CCW seen from above), as the SITL airframe
  ROMFS/px4fmu_common/init.d-posix/airframes/10016_none_iris sets them
  (PX4/PX4-Autopilot @ ce5991dca3178deb6998dfbb614b0b94b07a2688):
  0 (+0.15, +0.25) CCW, 1 (-0.15, -0.19) CCW, 2 (+0.15, -0.25) CW, 3 (-0.15, +0.19) CW.
  PX4's allocation is parametric: for another layout set CA_ROTORi from
  :func:`px4_airframe_params` and the order is the airframe's own.
- ArduPilot: servo channel i carries motor i+1 (SERVOn_FUNCTION = 33 + n - 1) at
  ``angle`` degrees clockwise from the nose, with AP_MOTORS_MATRIX_YAW_FACTOR
  CCW (+1) / CW (-1), from AP_MotorsMatrix::setup_quad_matrix
  (ArduPilot/ardupilot libraries/AP_Motors/AP_MotorsMatrix.cpp @
  0189a4b1937118d69c43b8d171f93d28b6681e8f): QUAD X: 45 CCW, -135 CCW, -45 CW,
  135 CW; QUAD PLUS: 90 CCW, -90 CCW, 0 CW, 180 CW.

``python -m sim_bridge.backends.motor_order [vehicle.yaml]`` prints the PX4
parameters and the ArduPilot frame for a vehicle.
"""

from __future__ import annotations

import math
import sys

from quadcore.airframe import VehicleParams, rotor_geometry
from quadcore.wire.scales import nominal_hover_thrust_norm

# motor i+1: (x_frd, y_frd, spin): spin +1 = CCW seen from above (our s_i)
PX4_NONE_IRIS = ((0.1515, 0.245, 1.0), (-0.1515, -0.1875, 1.0),
                 (0.1515, -0.245, -1.0), (-0.1515, 0.1875, -1.0))  # fmt: skip
# ArduPilot FRAME_CLASS 1 (quad), FRAME_TYPE 1 (X) / 0 (PLUS): (angle_deg, yaw factor)
ARDUPILOT_QUAD = {
    "quad_x": ((45.0, 1.0), (-135.0, 1.0), (-45.0, -1.0), (135.0, -1.0)),
    "plus": ((90.0, 1.0), (-90.0, 1.0), (0.0, -1.0), (180.0, -1.0)),
}
ARDUPILOT_FRAME = {"quad_x": "FRAME_CLASS 1, FRAME_TYPE 1 (QUAD X)",
                   "plus": "FRAME_CLASS 1, FRAME_TYPE 0 (QUAD PLUS)"}  # fmt: skip


MATCH_DEG = 30.0


def _bearing_deg(x_fwd: float, y_right: float) -> float:
    """Direction from the centre, degrees clockwise from the nose (body FRD)."""
    return math.degrees(math.atan2(y_right, x_fwd))


def _match(motors: list[tuple[float, float]], layout: str, arm_m: float, who: str) -> tuple:
    """rotor index (0-based, ours) for each motor (bearing_deg, spin): the rotor
    spinning the same way within MATCH_DEG of the motor's direction (a wide or
    narrow frame still matches; a quad's rotors are 90 degrees apart)."""
    ours = [(_bearing_deg(x, -y), s) for (x, y, s) in rotor_geometry(layout, arm_m)]  # FLU->FRD
    out = []
    for bearing, spin in motors:
        hits = [
            i for i, (b, s) in enumerate(ours)
            if s == spin and abs((b - bearing + 180.0) % 360.0 - 180.0) < MATCH_DEG
        ]  # fmt: skip
        if len(hits) != 1:
            raise ValueError(
                f"{who}: no rotor of layout {layout!r} at {bearing:g} deg spinning "
                f"{'CCW' if spin > 0 else 'CW'}; this layout does not fit its motor order"
            )
        out.append(hits[0])
    if sorted(out) != list(range(len(ours))):
        raise ValueError(f"{who}: motor order does not cover the rotors of {layout!r}")
    return tuple(out)


def px4_rotor_for_motor(params: VehicleParams) -> tuple[int, ...]:
    """Our rotor (0-based) driven by HIL_ACTUATOR_CONTROLS controls[i]. quad_x is
    PX4's own order (checked against none_iris); other layouts: identity, with
    CA_ROTORi set from :func:`px4_airframe_params`."""
    if params.layout == "quad_x":
        motors = [(_bearing_deg(x, y), s) for (x, y, s) in PX4_NONE_IRIS]
        return _match(motors, "quad_x", params.arm_length_m, "PX4 none_iris")
    return tuple(range(4))


def ardupilot_rotor_for_channel(params: VehicleParams) -> tuple[int, ...]:
    """Our rotor (0-based) driven by servo channel i (motor i+1) of ArduPilot's quad."""
    table = ARDUPILOT_QUAD.get(params.layout)
    if table is None:
        raise ValueError(f"ArduPilot: no quad frame for layout {params.layout!r}")
    return _match(list(table), params.layout, params.arm_length_m, "ArduPilot")


def px4_airframe_params(params: VehicleParams) -> list[str]:
    """PX4 ``param set`` lines that describe our airframe to PX4: the control
    allocation geometry (positions FRD [m], KM = d/b with PX4's sign, CCW > 0),
    the motor output functions, the thrust model and the hover thrust."""
    km = params.drag_coeff_N_m_s2 / params.thrust_coeff_N_s2
    lines = ["param set CA_ROTOR_COUNT 4"]
    for i, (x, y, s) in enumerate(rotor_geometry(params.layout, params.arm_length_m)):
        lines += [
            f"param set CA_ROTOR{i}_PX {x:.4f}",
            f"param set CA_ROTOR{i}_PY {-y + 0.0:.4f}",  # FLU -> FRD (+ 0.0: no -0)
            f"param set CA_ROTOR{i}_KM {s * km:.4f}",
        ]
    lines += [f"param set PWM_MAIN_FUNC{i + 1} {101 + i}" for i in range(4)]
    lines.append("param set THR_MDL_FAC 1.0  # thrust ~ command^2: the ESC commands speed")
    hover = nominal_hover_thrust_norm(params)
    lines.append(f"param set MPC_THR_HOVER {hover:.4f}  # m g / max thrust")
    return lines


def main(argv: list[str] | None = None) -> int:
    from quadcore.config import ConfigError, load_config, resolve_path

    argv = sys.argv[1:] if argv is None else argv
    path = resolve_path(argv[0] if argv else "configs/vehicle/px4_quad_x.yaml")
    try:
        params = load_config(path, VehicleParams)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return 2
    print(f"# {path}: layout {params.layout}")
    print("# PX4 (simulator_mavlink, HIL_ACTUATOR_CONTROLS controls[i] -> rotor):")
    print("#   " + ", ".join(f"{i} -> {r + 1}" for i, r in enumerate(px4_rotor_for_motor(params))))
    print("\n".join(px4_airframe_params(params)))
    try:
        order = ardupilot_rotor_for_channel(params)
    except ValueError as exc:
        print(f"# ArduPilot: {exc}")
        return 0
    print(f"# ArduPilot (--model JSON): {ARDUPILOT_FRAME[params.layout]}, MOT_THST_EXPO 1.0")
    pairs = ", ".join(f"{i + 1} -> {r + 1}" for i, r in enumerate(order))
    print(f"#   servo channel -> rotor: {pairs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
