"""The named mutants of ``python -m tools.mutants`` (data; docs/mutants.md).

Each mutant is a misunderstanding a careful implementer could make, written as
exact text replacements (:class:`Edit`: ``old`` must occur exactly ``count``
times in ``path``). Where a law exists in several places (the unrolled RK4
plant step and its ``derivative()``, the numpy twins of tools/bench_baselines.py,
the latency compensator's copy of eqs 1-3, the vehicle's expanded frame
conversion, the encoder and decoder of a wire scale), the mutant changes every copy, as
the misunderstanding would: tests that compare copies with each other
(:data:`COPY_ORACLES`) are deselected by default, so that the physics,
protocol and law tests must catch it on their own. The plain-Python baselines
of tools/bench_plain.py are left unmutated: their copy tests are oracles too.

``hints`` are the test files (or node ids) most likely to kill the mutant; the
tool runs them first and the whole fast tier only if the mutant survives them.
"""

from __future__ import annotations

from dataclasses import dataclass

PLANT = "sim_bridge/dynamics/plant.py"
NP = "tools/bench_baselines.py"  # the numpy twins (plant and IBS-CF)
COMP = "offboard/timing/latency.py"  # the latency compensator's eqs 1-3
COMMON = "offboard/controllers/common.py"
IBS = "offboard/controllers/ibs.py"
CF = "offboard/controllers/ibs_cf.py"
AIRFRAME = "quadcore/airframe.py"
ROT = "quadcore/rotations.py"
VEH = "sim_bridge/vehicle.py"
ONBOARD = "sim_bridge/fc/onboard.py"
OFF_SP = "offboard/link/setpoints.py"
OFF_TM = "offboard/link/telemetry.py"
SIM_SP = "sim_bridge/fc/setpoints.py"
AP_SP = "sim_bridge/fc/ardupilot_setpoints.py"
AP_CMDR = "sim_bridge/fc/ardupilot_commander.py"
OFF_AP = "offboard/link/autopilot.py"
SIM_TM = "sim_bridge/link/telemetry.py"
SERVER = "sim_bridge/link/server.py"
COMMANDS = "offboard/link/commands.py"  # the session's DO_SET_MODE params
PX4_PERSONA = "sim_bridge/personas/px4.py"
MODES = "sim_bridge/fc/modes.py"
SCALES = "quadcore/wire/scales.py"  # the actuator setpoint scales of both ends
SE3 = "offboard/controllers/se3.py"  # Lee, Leok, McClamroch 2010
PX4C = "offboard/controllers/px4_cascade.py"  # the PX4-style cascade
TICK = "offboard/tick.py"

# tests that check one copy of a law against another (not against physics or a
# spec): deselected while mutants run, so that they never count as the kill
COPY_ORACLES = (
    "tests/unit/test_fast_paths.py::test_plant_step_is_rk4_of_derivative",
    "tests/unit/test_fast_paths.py::test_rate_control_is_one_scalar_pid_per_axis",
    "tests/unit/test_fast_paths.py::test_attitude_control_is_one_p_per_axis",
    "tests/unit/test_bench.py::test_numpy_plant_is_the_same_model",
    "tests/unit/test_bench.py::test_numpy_controller_is_the_same_law",
    "tests/unit/test_bench.py::test_plain_plant_is_the_same_model",
    "tests/unit/test_bench.py::test_plain_controller_is_the_same_law",
    "tests/unit/test_fc_loops.py::test_vehicle_state_ned_matches_the_rotation_helpers",
    "tests/integration/test_offboard_lockstep.py::"
    "test_lockstep_mavlink_loop_reproduces_the_in_process_loop",
    "tests/unit/test_batched_loop.py::test_batched_equals_scalar_short",
    "tests/unit/test_batched_loop.py::test_batched_equals_scalar_over_the_paper_scenario",
)


@dataclass(frozen=True)
class Edit:
    path: str
    old: str
    new: str
    count: int = 1  # the exact number of occurrences of ``old`` (all are replaced)


@dataclass(frozen=True)
class Mutant:
    name: str
    layer: str
    breaks: str  # the equation or convention it breaks
    edits: tuple[Edit, ...]
    hints: tuple[str, ...]


def E(path: str, old: str, new: str, count: int = 1) -> Edit:  # noqa: N802
    return Edit(path, old, new, count)


# ------------------------------------------------------- the unrolled plant
# QuadrotorPlant.step writes RK4's four stages out; stage 1 reads the *0
# variables, stages 2-4 the plain ones. These build the per-stage edits.
_STAGES = (("1", "0", "a"), ("2", "", "b"), ("3", "", "b"), ("4", "", "c"))


def _quat_kinematics_edits() -> list[Edit]:
    """q_dot = 1/2 [0, w] (x) q (world-frame rates) instead of 1/2 q (x) [0, w]:
    the cross-product terms change sign."""
    out = []
    for k, s, _ in _STAGES:
        w, x, y, z = (f"q{c}{s}" for c in "wxyz")
        p, q, r = (f"{c}{s}" for c in "pqr")
        out += [
            E(
                PLANT,
                f"dqx{k} = 0.5 * ({w} * {p} + {y} * {r} - {z} * {q})",
                f"dqx{k} = 0.5 * ({w} * {p} - {y} * {r} + {z} * {q})",
            ),
            E(
                PLANT,
                f"dqy{k} = 0.5 * ({w} * {q} - {x} * {r} + {z} * {p})",
                f"dqy{k} = 0.5 * ({w} * {q} + {x} * {r} - {z} * {p})",
            ),
            E(
                PLANT,
                f"dqz{k} = 0.5 * ({w} * {r} + {x} * {q} - {y} * {p})",
                f"dqz{k} = 0.5 * ({w} * {r} - {x} * {q} + {y} * {p})",
            ),
        ]
    return out + [
        E(PLANT, "0.5 * (qw * p + qy * r - qz * q),", "0.5 * (qw * p - qy * r + qz * q),"),
        E(PLANT, "0.5 * (qw * q - qx * r + qz * p),", "0.5 * (qw * q + qx * r - qz * p),"),
        E(PLANT, "0.5 * (qw * r + qx * q - qy * p),", "0.5 * (qw * r - qx * q + qy * p),"),
        E(
            NP,
            "[omega[0], 0, omega[2], -omega[1]],\n"
            "                [omega[1], -omega[2], 0, omega[0]],\n"
            "                [omega[2], omega[1], -omega[0], 0],",
            "[omega[0], 0, -omega[2], omega[1]],\n"
            "                [omega[1], omega[2], 0, -omega[0]],\n"
            "                [omega[2], -omega[1], omega[0], 0],",
        ),
    ]


def _thrust_direction_edits() -> list[Edit]:
    """Thrust along R^T e_z (the third row of R) instead of R e_z (its column)."""
    return [
        E(PLANT, "2.0 * (qx0 * qz0 + qw0 * qy0) * f", "2.0 * (qx0 * qz0 - qw0 * qy0) * f"),
        E(PLANT, "2.0 * (qy0 * qz0 - qw0 * qx0) * f", "2.0 * (qy0 * qz0 + qw0 * qx0) * f"),
        E(PLANT, "2.0 * (qx * qz + qw * qy) * f", "2.0 * (qx * qz - qw * qy) * f", 4),
        E(PLANT, "2.0 * (qy * qz - qw * qx) * f", "2.0 * (qy * qz + qw * qx) * f", 4),
        E(
            NP,
            "R @ np.array([0.0, 0.0, U[0] / p.mass_kg])",
            "R.T @ np.array([0.0, 0.0, U[0] / p.mass_kg])",
        ),
        # the compensator's eq 1 (Euler angles): the transposed third column
        E(COMP, "ax = (cph * sth * cps + sph * sps) * f", "ax = (-sth) * f"),
        E(COMP, "ay = (cph * sth * sps - sph * cps) * f", "ay = (sph * cth) * f"),
    ]


# ------------------------------------------------------------ the catalogue
CATALOGUE: tuple[Mutant, ...] = (
    # ================================================= IBS-CF (eqs 41-54)
    Mutant(
        "cf_eps_removed",
        "IBS-CF",
        "eq 50/53: eps removed (zbar1 = z1~)",
        (
            E(
                CF,
                "zbar1 = (z1[0] - eps[0], z1[1] - eps[1], z1[2] - eps[2])  # eq 50",
                "zbar1 = z1  # eq 50",
            ),
            E(NP, "zbar1 = z1 - self.eps", "zbar1 = z1"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_eps_sign",
        "IBS-CF",
        "eq 50: eps sign flipped (zbar1 = z1~ + eps)",
        (
            E(
                CF,
                "zbar1 = (z1[0] - eps[0], z1[1] - eps[1], z1[2] - eps[2])  # eq 50",
                "zbar1 = (z1[0] + eps[0], z1[1] + eps[1], z1[2] + eps[2])  # eq 50",
            ),
            E(NP, "zbar1 = z1 - self.eps", "zbar1 = z1 + self.eps"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_alpha2_dropped",
        "IBS-CF",
        "eq 46: x1f^d-dot (alpha2) dropped from v1",
        (
            E(CF, "xi1[0] + al2[0] + A1[0]", "xi1[0] + A1[0]"),
            E(CF, "xi1[1] + al2[1] + A1[1]", "xi1[1] + A1[1]"),
            E(CF, "xi1[2] + al2[2] + A1[2]", "xi1[2] + A1[2]"),
            E(
                NP,
                "self.L1 @ self.xi1 + self.alpha2 + self.A1 @ z1",
                "self.L1 @ self.xi1 + self.A1 @ z1",
            ),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_v1f_dot_dropped",
        "IBS-CF",
        "eq 53: v1f-dot dropped from v2",
        (
            E(
                CF,
                "g0_t_mul(t, zbar1), dv1f, A2, z2)",
                "g0_t_mul(t, zbar1), (0.0, 0.0, 0.0), A2, z2)",
            ),
            E(NP, "g0.T @ zbar1 + dv1f + self.A2 @ z2", "g0.T @ zbar1 + self.A2 @ z2"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_unfiltered_z2",
        "IBS-CF",
        "eq 48: z2~ = v1 - x2 (unfiltered v1 instead of v1f)",
        (
            E(
                CF,
                "z2 = (v1f[0] - p, v1f[1] - q, v1f[2] - r)  # eq 48",
                "z2 = (v1[0] - p, v1[1] - q, v1[2] - r)  # eq 48",
            ),
            E(NP, "z2 = self.v1f - omega", "z2 = v1 - omega"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_zbar_g0_not_transposed",
        "IBS-CF",
        "eq 53: g0 zbar1 instead of g0^T zbar1 in v2",
        (
            E(CF, "g0_t_mul(t, zbar1), dv1f", "g0_mul(t, zbar1), dv1f"),
            E(NP, "g0.T @ zbar1", "g0 @ zbar1"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_eps_forcing_xi_dropped",
        "IBS-CF",
        "eq 53: eps-dot without its -Lambda1 xi1~ term",
        (
            E(CF, "eg[0] * (gdv[0] - L1[0] * xi1[0])", "eg[0] * gdv[0]"),
            E(CF, "eg[1] * (gdv[1] - L1[1] * xi1[1])", "eg[1] * gdv[1]"),
            E(CF, "eg[2] * (gdv[2] - L1[2] * xi1[2])", "eg[2] * gdv[2]"),
            E(NP, "w = (-self.L1 @ self.xi1) + g0 @ (v1 - self.v1f)", "w = g0 @ (v1 - self.v1f)"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_eps_forcing_g0_transposed",
        "IBS-CF",
        "eq 53: eps forced by g0^T (v1 - v1f), not g0",
        (
            E(CF, "gdv = g0_mul(t, dv)", "gdv = g0_t_mul(t, dv)"),
            E(NP, "+ g0 @ (v1 - self.v1f)", "+ g0.T @ (v1 - self.v1f)"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_eps_forcing_sign",
        "IBS-CF",
        "eq 53: eps forced by g0 (v1f - v1) (sign of the filter error)",
        (
            E(CF, "gdv = g0_mul(t, dv)", "gdv = g0_mul(t, (-dv[0], -dv[1], -dv[2]))"),
            E(NP, "+ g0 @ (v1 - self.v1f)", "+ g0 @ (self.v1f - v1)"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_eps_decay_dropped",
        "IBS-CF",
        "eq 53: -A1 eps dropped (eps integrates its forcing)",
        (
            E(
                CF,
                "self._eps_f = tuple(lag_factor(a, dt) for a in A1)",
                "self._eps_f = tuple(1.0 for a in A1)",
            ),
            E(
                CF,
                "self._eps_g = tuple(lag_input_gain(a, dt) for a in A1)",
                "self._eps_g = tuple(dt for a in A1)",
            ),
            E(NP, "np.array([lag_factor(k, dt) for k in g.A1_1_s])", "np.ones(3)"),
            E(NP, "np.array([lag_input_gain(k, dt) for k in g.A1_1_s])", "np.full(3, dt)"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_gamma_as_time_constant",
        "IBS-CF",
        "eq 41: Gamma read as a time constant (ERRATA 6)",
        (
            E(
                CF,
                "lag_factor(g, dt) for g in cf.Gamma_1_s",
                "lag_factor(1.0 / g, dt) for g in cf.Gamma_1_s",
            ),
            E(
                CF,
                "dv1f = (Gm[0] * dv[0], Gm[1] * dv[1], Gm[2] * dv[2])",
                "dv1f = (dv[0] / Gm[0], dv[1] / Gm[1], dv[2] / Gm[2])",
            ),
            E(
                NP,
                "lag_factor(k, dt) for k in params.command_filter.Gamma_1_s",
                "lag_factor(1.0 / k, dt) for k in params.command_filter.Gamma_1_s",
            ),
            E(
                NP,
                "dv1f = self.Gamma @ (v1 - self.v1f)",
                "dv1f = np.linalg.inv(self.Gamma) @ (v1 - self.v1f)",
            ),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_command_filter_euler",
        "IBS-CF",
        "eq 41 discretised by forward Euler, not exactly (ZOH)",
        (
            E(CF, "lag_factor(g, dt) for g in cf.Gamma_1_s", "1.0 - g * dt for g in cf.Gamma_1_s"),
            E(
                NP,
                "lag_factor(k, dt) for k in params.command_filter.Gamma_1_s",
                "1.0 - k * dt for k in params.command_filter.Gamma_1_s",
            ),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_td_F1_F2_swapped",
        "IBS-CF",
        "eq 43: F1 and F2 swapped (tracking-differentiator form)",
        (
            E(CF, "td_transition(f1, f2, dt) for f1, f2", "td_transition(f2, f1, dt) for f1, f2"),
            E(NP, "np.array(td_transition(a, b, dt))", "np.array(td_transition(b, a, dt))"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_td_euler",
        "IBS-CF",
        "eq 43 discretised by forward Euler, not exactly (expm)",
        (
            E(
                "offboard/controllers/filters.py",
                "return (g * diag, g * h, -F1 * g * h, g * (diag - F2 * h))",
                "return (1.0, dt, -F1 * dt, 1.0 - F2 * dt)",
            ),
        ),
        ("tests/unit/test_laws_ibs_cf.py", "tests/unit/test_controllers.py"),
    ),
    Mutant(
        "cf_td_yaw_unwrapped",
        "IBS-CF",
        "eq 43 yaw channel on unwrapped angles (psi_d across +-pi)",
        (
            E(CF, "e2 = wrap_pi(alpha1[2] - x1d[2])", "e2 = alpha1[2] - x1d[2]"),
            E(NP, "e[2] = (e[2] + np.pi) % (2 * np.pi) - np.pi", "e[2] = e[2]"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_attitude_integral_removed",
        "IBS-CF",
        "eq 44: xi1~ never integrated",
        (
            E(
                CF,
                "xi1_next = integrate_clamped(xi1, z1, dt,",
                "xi1_next = integrate_clamped(xi1, (0.0, 0.0, 0.0), dt,",
            ),
            E(NP, "self.xi1 = self.xi1 + z1 * dt", "self.xi1 = self.xi1 + 0.0 * z1"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_integral_of_zbar1",
        "IBS-CF",
        "eq 44: xi1~ integrates zbar1 instead of z1~",
        (
            E(
                CF,
                "xi1_next = integrate_clamped(xi1, z1, dt,",
                "xi1_next = integrate_clamped(xi1, zbar1, dt,",
            ),
            E(NP, "self.xi1 = self.xi1 + z1 * dt", "self.xi1 = self.xi1 + zbar1 * dt"),
        ),
        ("tests/unit/test_laws_ibs_cf.py",),
    ),
    Mutant(
        "cf_not_bumpless",
        "IBS-CF",
        "eq 42: alpha1 starts at 0, not at x1d (bump at start)",
        (
            E(
                CF,
                "alpha1 = x1d if s.alpha1 is None else s.alpha1",
                "alpha1 = (0.0, 0.0, 0.0) if s.alpha1 is None else s.alpha1",
            ),
            E(NP, "self.alpha1 = x1d.copy()", "self.alpha1 = np.zeros(3)"),
        ),
        ("tests/unit/test_controllers.py", "tests/unit/test_laws_ibs_cf.py"),
    ),
    # ================================================= IBS (eqs 9-22)
    Mutant(
        "ibs_derivatives_removed",
        "IBS",
        "eqs 13, 22: x1d-dot and v1-dot both zero",
        (
            E(
                IBS,
                "dx1d = ((x1d[0] - s.x1d_prev[0]) / dt, (x1d[1] - s.x1d_prev[1]) / dt, dpsi_d)",
                "dx1d = (0.0, 0.0, dpsi_d)",
            ),
            E(
                IBS,
                "dv1 = ((v1[0] - vp[0]) / dt, (v1[1] - vp[1]) / dt, (v1[2] - vp[2]) / dt)",
                "dv1 = (0.0, 0.0, 0.0)",
            ),
        ),
        ("tests/unit/test_laws_ibs.py", "tests/unit/test_controllers.py"),
    ),
    Mutant(
        "ibs_v1_dot_dropped",
        "IBS",
        "eq 22: v1-dot dropped from v2",
        (
            E(
                IBS,
                "dv1 = ((v1[0] - vp[0]) / dt, (v1[1] - vp[1]) / dt, (v1[2] - vp[2]) / dt)",
                "dv1 = (0.0, 0.0, 0.0)",
            ),
        ),
        ("tests/unit/test_laws_ibs.py",),
    ),
    Mutant(
        "ibs_x1d_dot_dropped",
        "IBS",
        "eq 13: x1d-dot dropped from v1",
        (
            E(
                IBS,
                "dx1d = ((x1d[0] - s.x1d_prev[0]) / dt, (x1d[1] - s.x1d_prev[1]) / dt, dpsi_d)",
                "dx1d = (0.0, 0.0, dpsi_d)",
            ),
        ),
        ("tests/unit/test_laws_ibs.py", "tests/unit/test_controllers.py"),
    ),
    Mutant(
        "ibs_g0t_z1_dropped",
        "IBS",
        "eq 22: the g0^T z1 term dropped from v2",
        (E(IBS, "g0_t_mul(t, z1), dv1, A2, z2)", "(0.0, 0.0, 0.0), dv1, A2, z2)"),),
        ("tests/unit/test_laws_ibs.py",),
    ),
    Mutant(
        "ibs_attitude_integral_removed",
        "IBS",
        "eq 10: xi1 never integrated",
        (
            E(
                IBS,
                "xi1_next = integrate_clamped(xi1, z1, dt,",
                "xi1_next = integrate_clamped(xi1, (0.0, 0.0, 0.0), dt,",
            ),
        ),
        ("tests/unit/test_laws_ibs.py",),
    ),
    # ================================================= the study's options (issue 11)
    Mutant(
        "ibs_filter_bandwidth_as_time_constant",
        "IBS",
        "derivative_filter: the bandwidth w read as a time constant (e^(-dt/w))",
        (
            E(
                IBS,
                "self._fx = (*(math.exp(-w * dt) for w in f.x1d_bandwidth_1_s), 0.0)",
                "self._fx = (*(math.exp(-dt / w) for w in f.x1d_bandwidth_1_s), 0.0)",
            ),
            E(
                IBS,
                "self._fv = tuple(math.exp(-w * dt) for w in f.v1_bandwidth_1_s)",
                "self._fv = tuple(math.exp(-dt / w) for w in f.v1_bandwidth_1_s)",
            ),
        ),
        ("tests/unit/test_controller_options.py",),
    ),
    Mutant(
        "ibs_filter_weights_swapped",
        "IBS",
        "derivative_filter: e^(-w dt) weighs the new difference, not the old estimate",
        (
            E(IBS, "raw[0] + f[0] * (prev[0] - raw[0]),", "prev[0] + f[0] * (raw[0] - prev[0]),"),
            E(IBS, "raw[1] + f[1] * (prev[1] - raw[1]),", "prev[1] + f[1] * (raw[1] - prev[1]),"),
            E(IBS, "raw[2] + f[2] * (prev[2] - raw[2]),", "prev[2] + f[2] * (raw[2] - prev[2]),"),
        ),
        ("tests/unit/test_controller_options.py",),
    ),
    Mutant(
        "cf_measured_start_attitude_only",
        "IBS-CF",
        "filter_start measured: only alpha1 starts at x1 (alpha2 = 0, v1f = v1 as bumpless)",
        (
            E(
                CF,
                "alpha1=x.euler_rad, alpha2=g0_mul(t, x.omega_flu), v1f=x.omega_flu)",
                "alpha1=x.euler_rad)",
            ),
        ),
        ("tests/unit/test_controller_options.py",),
    ),
    Mutant(
        "cf_eps_off_ignored",
        "IBS-CF",
        "eps_compensation false has no effect (eps still integrated)",
        (E(CF, "self._eps_on = params.eps_compensation", "self._eps_on = True"),),
        ("tests/unit/test_controller_options.py",),
    ),
    Mutant(
        "mixer_clip_rule_ignored",
        "mixer",
        "saturation clip: the prioritised rule runs anyway",
        (E(AIRFRAME, 'self._clip = saturation == "clip"', "self._clip = False"),),
        ("tests/unit/test_controller_options.py",),
    ),
    Mutant(
        "mixer_clip_not_flagged",
        "mixer",
        "saturation clip: a clamped request is not reported as saturated",
        (
            E(
                AIRFRAME,
                "            ), True\n        rp = [row[1] * U2 + row[2] * U3 for row in inv]",
                "            ), False\n        rp = [row[1] * U2 + row[2] * U3 for row in inv]",
            ),
        ),
        ("tests/unit/test_controller_options.py",),
    ),
    Mutant(
        "loop_divergence_roll_only",
        "study",
        "divergence checks roll only (an 85 deg pitch is 'stable')",
        (
            E(
                "tools/closed_loop.py",
                "or not math.cos(s.euler_rad[0]) * math.cos(s.euler_rad[1]) >= COS_DIVERGED_TILT",
                "or not math.cos(s.euler_rad[0]) >= COS_DIVERGED_TILT",
            ),
            E(
                "tools/batched_loop.py",
                "tilt_cos = np.cos(euler[0]) * np.cos(euler[1])",
                "tilt_cos = np.cos(euler[0])",
            ),
        ),
        ("tests/unit/test_study_metrics.py",),
    ),
    Mutant(
        "metrics_rmse_of_diverged_runs",
        "study",
        "a diverged run reports an RMSE (over its truncated flight)",
        (
            E(
                "tools/study_metrics.py",
                "return float(value) if stable else None",
                "return float(value)",
            ),
        ),
        ("tests/unit/test_study_metrics.py",),
    ),
    Mutant(
        "comp_horizon_zero",
        "study",
        "in-process latency compensation predicts over no time (the state as sampled)",
        (
            E(
                "tools/closed_loop.py",
                "horizon = impairments.latency_steps * dt_phys",
                "horizon = 0.0 * dt_phys",
            ),
        ),
        ("tests/unit/test_closed_loop_impairments.py",),
    ),
    Mutant(
        "linearise_old_command_dropped",
        "study",
        "the map's delay: the first r physics steps' command (tick k - q - 1) dropped",
        (
            E(
                "tools/linearise.py",
                "    if r:\n        A[P, slot(q)] += pj.G_old",
                "    if False:\n        A[P, slot(q)] += pj.G_old",
            ),
        ),
        ("tests/unit/test_linearise.py",),
    ),
    Mutant(
        "linearise_growth_per_tick",
        "study",
        "mode growth and frequency per control tick, not per second",
        (
            E(
                "tools/linearise.py",
                "s = complex(math.log(abs(z)), math.atan2(z.imag, z.real)) / dt",
                "s = complex(math.log(abs(z)), math.atan2(z.imag, z.real))",
            ),
        ),
        ("tests/unit/test_linearise.py",),
    ),
    Mutant(
        "claims_flies_from_any_settled_gain",
        "study",
        "the claims page's 'flies from': the lowest settled K_m, even below one that fails",
        (
            E(
                "tools/paper_claims.py",
                "        else:\n            break\n    return best",
                "        else:\n            continue\n    return best",
            ),
        ),
        ("tests/unit/test_paper_claims_page.py",),
    ),
    Mutant(
        "claims_esc_verdict_to_the_higher_gain",
        "study",
        "the claims page credits the controller with the higher critical K_m with the slower ESC",
        (
            E(
                "tools/paper_claims.py",
                'r: "IBS-CF" if R.kcrit("ibs_cf", r) < R.kcrit("ibs", r) else "IBS"',
                'r: "IBS-CF" if R.kcrit("ibs_cf", r) > R.kcrit("ibs", r) else "IBS"',
            ),
        ),
        ("tests/unit/test_paper_claims_page.py",),
    ),
    # ================================================= shared laws (common.py)
    Mutant(
        "tr_position_integral_removed",
        "translational",
        "eq 25: xi2 never integrated",
        (
            E(
                COMMON,
                "self.xi2 = integrate_clamped(self.xi2, z3, dt,",
                "self.xi2 = integrate_clamped(self.xi2, (0.0, 0.0, 0.0), dt,",
            ),
            E(NP, "self.xi2 = self.xi2 + z3 * dt", "self.xi2 = self.xi2 + 0.0 * z3"),
        ),
        ("tests/unit/test_laws_translational.py", "tests/unit/test_paper_claims.py"),
    ),
    Mutant(
        "tr_eq28_integral_dropped",
        "translational",
        "eq 28: v3 without Lambda2 xi2 (the position integral never acts)",
        (
            E(COMMON, "v3 = l2 * xi2 + dx3d + a3 * z3  # eq 28", "v3 = dx3d + a3 * z3  # eq 28"),
            E(NP, "v3 = self.L2 @ self.xi2 + dx3d + self.A3 @ z3", "v3 = dx3d + self.A3 @ z3"),
        ),
        ("tests/unit/test_laws_translational.py",),
    ),
    Mutant(
        "tr_eq40_feedforward_dropped",
        "translational",
        "eq 40: x3d-ddot dropped from v3-dot",
        (
            E(
                COMMON,
                "dv3 = ddx3d + a3 * (dx3d - x4) + l2 * z3  # eq 40",
                "dv3 = a3 * (dx3d - x4) + l2 * z3  # eq 40",
            ),
            E(
                NP,
                "dv3 = ddx3d + self.A3 @ (dx3d - vel) + self.L2 @ z3",
                "dv3 = self.A3 @ (dx3d - vel) + self.L2 @ z3",
            ),
        ),
        ("tests/unit/test_laws_translational.py",),
    ),
    Mutant(
        "tr_eq40_integral_term_dropped",
        "translational",
        "eq 40: Lambda2 z3 dropped from v3-dot",
        (
            E(
                COMMON,
                "dv3 = ddx3d + a3 * (dx3d - x4) + l2 * z3  # eq 40",
                "dv3 = ddx3d + a3 * (dx3d - x4)  # eq 40",
            ),
            E(
                NP,
                "dv3 = ddx3d + self.A3 @ (dx3d - vel) + self.L2 @ z3",
                "dv3 = ddx3d + self.A3 @ (dx3d - vel)",
            ),
        ),
        ("tests/unit/test_laws_translational.py",),
    ),
    Mutant(
        "tr_eq37_z3_dropped",
        "translational",
        "eq 37: the z3 term dropped from g2 v4",
        (
            E(COMMON, "return z3, z4, z3 + dv3 + a4 * z4", "return z3, z4, dv3 + a4 * z4"),
            E(NP, "a = z3 + dv3 + self.A4 @ z4", "a = dv3 + self.A4 @ z4"),
        ),
        ("tests/unit/test_laws_translational.py",),
    ),
    Mutant(
        "tr_tilt_compensation_removed",
        "translational",
        "eq 37 z row: U1 = m (a_z + g) without the c_phi c_theta divisor",
        (
            E(COMMON, "U1 = self.m * (a_z + self.g) / tilt_cos", "U1 = self.m * (a_z + self.g)"),
            E(NP, "np.clip(self.m * a[2] / tilt_cos,", "np.clip(self.m * a[2],"),
        ),
        ("tests/unit/test_laws_translational.py",),
    ),
    Mutant(
        "tr_yaw_rotation_sign",
        "translational",
        "eq 37 2x2 block rotated by -psi (R(psi) sign)",
        (
            E(
                COMMON,
                "v41 = k * (t.spsi * a_x - t.cpsi * a_y)",
                "v41 = k * (-t.spsi * a_x - t.cpsi * a_y)",
            ),
            E(
                COMMON,
                "v42 = k * (t.cpsi * a_x + t.spsi * a_y)",
                "v42 = k * (t.cpsi * a_x - t.spsi * a_y)",
            ),
            E(
                NP,
                "[[np.sin(psi), -np.cos(psi)], [np.cos(psi), np.sin(psi)]]",
                "[[-np.sin(psi), -np.cos(psi)], [np.cos(psi), -np.sin(psi)]]",
            ),
        ),
        ("tests/unit/test_laws_translational.py",),
    ),
    Mutant(
        "tr_theta_d_without_cos_phi_d",
        "translational",
        "eq 39: theta_d = arcsin(v4_2), no / c_phi_d",
        (
            E(
                COMMON,
                "v42 = k * (t.cpsi * a_x + t.spsi * a_y) / math.cos(phi_d)",
                "v42 = k * (t.cpsi * a_x + t.spsi * a_y)",
            ),
            E(NP, "np.clip(v4[1] / np.cos(phi_d), -smax, smax)", "np.clip(v4[1], -smax, smax)"),
        ),
        ("tests/unit/test_laws_translational.py",),
    ),
    Mutant(
        "tr_integral_clamps_removed",
        "translational",
        "anti-windup: xi1, xi2 clamps removed",
        (
            E(
                COMMON,
                "        lim if a > lim else -lim if a < -lim else a,\n"
                "        lim if b > lim else -lim if b < -lim else b,\n"
                "        lim if c > lim else -lim if c < -lim else c,\n",
                "        a,\n        b,\n        c,\n",
            ),
        ),
        ("tests/unit/test_laws_translational.py",),
    ),
    Mutant(
        "ctrl_g0_pitch_clamp_removed",
        "controller",
        "ERRATA 10: g0 at theta = +-90 deg unclamped",
        (
            E(
                COMMON,
                "th = pitch_max if theta > pitch_max else "
                "-pitch_max if theta < -pitch_max else theta",
                "th = theta",
            ),
            E(
                NP,
                "thc = np.clip(theta, -self.lim.g0_pitch_max_rad, self.lim.g0_pitch_max_rad)",
                "thc = theta",
            ),
        ),
        ("tests/unit/test_laws_ibs.py", "tests/unit/test_controllers.py"),
    ),
    Mutant(
        "ctrl_g0_inverse_sign",
        "controller",
        "eq 13/46: g0^-1 with +s_theta (wrong inverse of eq 3)",
        (
            E(COMMON, "return (v0 - sth * v2, cphi * v1", "return (v0 + sth * v2, cphi * v1"),
            E(NP, "g0_inv = np.array([[1, 0, -st],", "g0_inv = np.array([[1, 0, st],"),
        ),
        ("tests/unit/test_laws_ibs.py", "tests/unit/test_laws_ibs_cf.py"),
    ),
    Mutant(
        "ctrl_yaw_error_unwrapped",
        "controller",
        "eq 10/44: yaw error not wrapped to [-pi, pi)",
        (
            E(
                COMMON,
                "return (x1d[0] - x1[0], x1d[1] - x1[1], wrap_pi(x1d[2] - x1[2]))",
                "return (x1d[0] - x1[0], x1d[1] - x1[1], x1d[2] - x1[2])",
            ),
            E(NP, "z1[2] = (z1[2] + np.pi) % (2 * np.pi) - np.pi", "z1[2] = z1[2]"),
        ),
        ("tests/unit/test_laws_ibs.py",),
    ),
    Mutant(
        "ctrl_gyro_sign",
        "controller",
        "eq 7 f1: the controller's gyroscopic terms (Omega_T) sign-flipped",
        (
            E(
                COMMON,
                "f1x = self.cf1 * q * r - self.cf2 * q * Omega_T",
                "f1x = self.cf1 * q * r + self.cf2 * q * Omega_T",
            ),
            E(
                COMMON,
                "f1y = self.cf3 * p * r + self.cf4 * p * Omega_T",
                "f1y = self.cf3 * p * r - self.cf4 * p * Omega_T",
            ),
            E(
                NP,
                "c[0] * q * r - c[1] * q * Omega_T, c[2] * p * r + c[3] * p * Omega_T",
                "c[0] * q * r + c[1] * q * Omega_T, c[2] * p * r - c[3] * p * Omega_T",
            ),
        ),
        ("tests/unit/test_laws_ibs.py",),
    ),
    Mutant(
        "ctrl_inertia_coupling_sign",
        "controller",
        "eq 8: c_f1, c_f3, c_f5 sign-flipped (I x w x w)",
        (
            E(COMMON, "self.cf1 = (I.y - I.z) / I.x", "self.cf1 = (I.z - I.y) / I.x"),
            E(COMMON, "self.cf3 = (I.z - I.x) / I.y", "self.cf3 = (I.x - I.z) / I.y"),
            E(COMMON, "self.cf5 = (I.x - I.y) / I.z", "self.cf5 = (I.y - I.x) / I.z"),
            E(NP, "(I.y - I.z) / I.x,", "(I.z - I.y) / I.x,"),
            E(NP, "(I.z - I.x) / I.y,", "(I.x - I.z) / I.y,"),
            E(NP, "(I.x - I.y) / I.z,", "(I.y - I.x) / I.z,"),
        ),
        ("tests/unit/test_laws_ibs.py",),
    ),
    Mutant(
        "ctrl_g1_not_inverted",
        "controller",
        "eq 22/53: g1 instead of g1^-1 (moments / I, not * I)",
        (
            E(COMMON, "self.Ix * (-f1x", "(1.0 / self.Ix) * (-f1x"),
            E(COMMON, "self.Iy * (-f1y", "(1.0 / self.Iy) * (-f1y"),
            E(COMMON, "self.Iz * (-f1z", "(1.0 / self.Iz) * (-f1z"),
            E(NP, "U234 = self.g1_inv @ (", "U234 = np.linalg.inv(self.g1_inv) @ ("),
        ),
        ("tests/unit/test_laws_ibs.py",),
    ),
    # ================================================= plant (eqs 1-5)
    Mutant(
        "plant_gravity_sign",
        "plant",
        "eq 1: +g (gravity points up)",
        (
            E(PLANT, "* f - grav + d2", "* f + grav + d2", 4),
            E(PLANT, "* f - self._g + dist[2]", "* f + self._g + dist[2]"),
            E(NP, "- np.array([0, 0, p.gravity_m_s2])", "+ np.array([0, 0, p.gravity_m_s2])"),
            E(COMP, "az = cph * cth * f - self.g", "az = cph * cth * f + self.g"),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "plant_thrust_direction",
        "plant",
        "eq 1: thrust along R^T e_z instead of R e_z",
        tuple(_thrust_direction_edits()),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "plant_disturbance_as_force",
        "plant",
        "eq 1: F_d divided by m (ERRATA: it is an acceleration)",
        (
            E(PLANT, "* f + d0", "* f + d0 * m_inv", 4),
            E(PLANT, "* f + d1", "* f + d1 * m_inv", 4),
            E(PLANT, "* f - grav + d2", "* f - grav + d2 * m_inv", 4),
            E(PLANT, "* f + dist[0],", "* f + dist[0] * self._m_inv,"),
            E(PLANT, "* f + dist[1],", "* f + dist[1] * self._m_inv,"),
            E(PLANT, "- self._g + dist[2],", "- self._g + dist[2] * self._m_inv,"),
            E(NP, "+ dist[:3]", "+ dist[:3] / p.mass_kg"),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "plant_inertia_coupling_sign",
        "plant",
        "eq 2: inertia coupling sign-flipped (w x Iw added)",
        (
            E(PLANT, "self._Iy_Iz = self._Iy - self._Iz", "self._Iy_Iz = self._Iz - self._Iy"),
            E(PLANT, "self._Iz_Ix = self._Iz - self._Ix", "self._Iz_Ix = self._Ix - self._Iz"),
            E(PLANT, "self._Ix_Iy = self._Ix - self._Iy", "self._Ix_Iy = self._Iy - self._Ix"),
            E(PLANT, "((Iy - Iz) * q * r", "((Iz - Iy) * q * r"),
            E(PLANT, "((Iz - Ix) * p * r", "((Ix - Iz) * p * r"),
            E(PLANT, "((Ix - Iy) * p * q", "((Iy - Ix) * p * q"),
            E(NP, "- np.cross(omega, self.I @ omega)", "+ np.cross(omega, self.I @ omega)"),
            E(COMP, "dp = ((Iy - Iz) * q * r", "dp = ((Iz - Iy) * q * r"),
            E(COMP, "dq = ((Iz - Ix) * p * r", "dq = ((Ix - Iz) * p * r"),
            E(COMP, "dr = ((Ix - Iy) * p * q", "dr = ((Iy - Ix) * p * q"),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "plant_gyro_sign",
        "plant",
        "eq 2: gyroscopic terms (I_pz Omega_T) sign-flipped",
        (
            E(PLANT, "- Ipz * q0 * OTa", "+ Ipz * q0 * OTa"),
            E(PLANT, "- Ipz * q * OTb", "+ Ipz * q * OTb", 2),
            E(PLANT, "- Ipz * q * OTc", "+ Ipz * q * OTc"),
            E(PLANT, "+ Ipz * p0 * OTa", "- Ipz * p0 * OTa"),
            E(PLANT, "+ Ipz * p * OTb", "- Ipz * p * OTb", 2),
            E(PLANT, "+ Ipz * p * OTc", "- Ipz * p * OTc"),
            E(PLANT, "- Ipz * q * Omega_T", "+ Ipz * q * Omega_T"),
            E(PLANT, "+ Ipz * p * Omega_T", "- Ipz * p * Omega_T"),
            E(NP, "- np.cross(omega, h)", "+ np.cross(omega, h)"),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "plant_omega_t_unsigned",
        "plant",
        "eq 2: Omega_T = sum of speeds, not the signed sum",
        (
            E(PLANT, "self._spin = self.mixer.spin", "self._spin = (1.0, 1.0, 1.0, 1.0)"),
            E(
                AIRFRAME,
                "return sum(s * wi for s, wi in zip(self.spin, w, strict=True))",
                "return sum(w)",
            ),
            E(NP, "self.spin = np.array(mixer.spin)", "self.spin = np.ones(4)"),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "plant_esc_gain_as_time_constant",
        "plant",
        "eq 5: K_m used as a time constant (w' = (w_c - w) / K_m)",
        (
            E(PLANT, "math.exp(-self._Km * dt / 2),", "math.exp(-dt / self._Km / 2),"),
            E(PLANT, "math.exp(-self._Km * dt),", "math.exp(-dt / self._Km),"),
            E(PLANT, "Km * (c - w) for c, w", "(c - w) / Km for c, w"),
            E(NP, "np.exp(-self.p.esc_gain_1_s * dt / 2)", "np.exp(-dt / self.p.esc_gain_1_s / 2)"),
            E(NP, "np.exp(-self.p.esc_gain_1_s * dt)", "np.exp(-dt / self.p.esc_gain_1_s)"),
        ),
        ("tests/unit/test_plant.py",),
    ),
    Mutant(
        "plant_quaternion_kinematics_order",
        "plant",
        "q-dot = 1/2 [0, w] (x) q (world rates) instead of q (x) [0, w]",
        tuple(_quat_kinematics_edits()),
        ("tests/unit/test_plant_physics.py",),
    ),
    # ================================================= mixer (eq 4)
    Mutant(
        "mixer_yaw_row_misprint",
        "mixer",
        "eq 4 as printed: yaw row d d d d (ERRATA 1)",
        (E(AIRFRAME, "tuple(-d * s for (_x, _y, s) in geo),", "tuple(d for (_x, _y, s) in geo),"),),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "mixer_yaw_reaction_sign",
        "mixer",
        "eq 4: U4 = +d s_i w^2 (rotor torque, not its reaction)",
        (
            E(
                AIRFRAME,
                "tuple(-d * s for (_x, _y, s) in geo),",
                "tuple(d * s for (_x, _y, s) in geo),",
            ),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "mixer_roll_row_sign",
        "mixer",
        "eq 4: U2 = -b sum y_i w^2 (roll row sign)",
        (
            E(
                AIRFRAME,
                "tuple(b * y for (_x, y, _s) in geo),",
                "tuple(-b * y for (_x, y, _s) in geo),",
            ),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "mixer_pitch_row_sign",
        "mixer",
        "eq 4: U3 = +b sum x_i w^2 (pitch row sign)",
        (
            E(
                AIRFRAME,
                "tuple(-b * x for (x, _y, _s) in geo),",
                "tuple(b * x for (x, _y, _s) in geo),",
            ),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "mixer_plus_spin_directions",
        "mixer",
        "plus layout: rotors 1, 3 CW and 2, 4 CCW (eq 2's Omega_T sign)",
        (
            E(
                AIRFRAME,
                "return ((0.0, l, 1.0), (-l, 0.0, -1.0), (0.0, -l, 1.0), (l, 0.0, -1.0))",
                "return ((0.0, l, -1.0), (-l, 0.0, 1.0), (0.0, -l, -1.0), (l, 0.0, 1.0))",
            ),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "mixer_plus_rotor_1_right",
        "mixer",
        "plus layout: rotors 1 and 3 swapped (eq 4 roll row)",
        (
            E(
                AIRFRAME,
                "return ((0.0, l, 1.0), (-l, 0.0, -1.0), (0.0, -l, 1.0), (l, 0.0, -1.0))",
                "return ((0.0, -l, 1.0), (-l, 0.0, -1.0), (0.0, l, 1.0), (l, 0.0, -1.0))",
            ),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "mixer_quad_x_motor_order",
        "mixer",
        "quad_x: motors 3 and 4 swapped (PX4 order misread)",
        (
            E(
                AIRFRAME,
                "return ((a, -a, 1.0), (-a, a, 1.0), (a, a, -1.0), (-a, -a, -1.0))",
                "return ((a, -a, 1.0), (-a, a, 1.0), (-a, -a, -1.0), (a, a, -1.0))",
            ),
        ),
        ("tests/unit/test_plant_physics.py",),
    ),
    Mutant(
        "mixer_desat_yaw_kept",
        "mixer",
        "desaturation: yaw never scaled (per-rotor clipping)",
        (E(AIRFRAME, "k = max(k, 0.0)", "k = 1.0"),),
        ("tests/unit/test_plant.py",),
    ),
    Mutant(
        "mixer_desat_collective_fixed",
        "mixer",
        "desaturation: collective not shifted for roll/pitch",
        (E(AIRFRAME, "c = min(max(c, lo - min(rp)), hi - max(rp))", "c = c + 0.0"),),
        ("tests/unit/test_plant.py",),
    ),
    Mutant(
        "mixer_desat_rp_not_scaled",
        "mixer",
        "desaturation: roll/pitch beyond the spread clipped, not scaled",
        (E(AIRFRAME, "rp = [r * scale for r in rp]", "rp = [r * 1.0 for r in rp]"),),
        ("tests/unit/test_plant_physics.py",),
    ),
    # ================================================= frames at the link
    Mutant(
        "frame_enu_ned_no_swap",
        "frames",
        "ENU -> NED as (x, y, -z): east/north not swapped",
        (
            E(ROT, "return (v[1], v[0], -v[2])", "return (v[0], v[1], -v[2])"),
            E(
                VEH,
                "(pos[1], pos[0], -pos[2]), (vel[1], vel[0], -vel[2]),",
                "(pos[0], pos[1], -pos[2]), (vel[0], vel[1], -vel[2]),",
            ),
            E(
                VEH,
                "self.home_ned_m = (start_enu[1], start_enu[0], 0.0)",
                "self.home_ned_m = (start_enu[0], start_enu[1], 0.0)",
            ),
        ),
        ("tests/unit/test_frames_wire.py",),
    ),
    Mutant(
        "frame_flu_frd_mirror",
        "frames",
        "FLU -> FRD flips z only (a mirror, not a rotation)",
        (
            E(ROT, "return (v[0], -v[1], -v[2])", "return (v[0], v[1], -v[2])"),
            E(VEH, "(om[0], -om[1], -om[2])", "(om[0], om[1], -om[2])"),
            E(
                ONBOARD,
                "return (thrust_N_from_norm(thrust_norm, self.scales), tx, -ty, -tz)",
                "return (thrust_N_from_norm(thrust_norm, self.scales), tx, ty, -tz)",
            ),
        ),
        ("tests/unit/test_frames_wire.py", "tests/unit/test_offboard_conversions.py"),
    ),
    Mutant(
        "link_q_order_state",
        "frames",
        "state quaternion sent and read as [x, y, z, w] (both ends)",
        (
            E(
                SIM_TM,
                "n, e, d, list(s.q_ned_frd),",
                "n, e, d, [*s.q_ned_frd[1:], s.q_ned_frd[0]],",
            ),
            E(OFF_TM, "qw, qx, qy, qz = msg.q", "qx, qy, qz, qw = msg.q"),
        ),
        ("tests/unit/test_frames_wire.py", "tests/unit/test_offboard_conversions.py"),
    ),
    Mutant(
        "link_q_order_setpoint",
        "frames",
        "attitude setpoint q sent and read as [x, y, z, w] (both ends)",
        (
            E(OFF_SP, "                list(q),", "                [*q[1:], q[0]],"),
            E(SIM_SP, "qv = [float(v) for v in q]", "qv = [float(v) for v in (*q[1:], q[0])]"),
            E(
                AP_SP,
                "qv = tuple(float(v) for v in q)",
                "qv = tuple(float(v) for v in (*q[1:], q[0]))",
            ),
        ),
        ("tests/unit/test_frames_wire.py", "tests/unit/test_offboard_conversions.py"),
    ),
    Mutant(
        "link_rates_sent_flu",
        "frames",
        "rates setpoint sent in FLU (no FLU -> FRD at the edge)",
        (E(OFF_SP, "r = flu_to_frd(out.rates_cmd_flu)", "r = out.rates_cmd_flu"),),
        ("tests/unit/test_frames_wire.py", "tests/unit/test_offboard_conversions.py"),
    ),
    # ================================================= normalisation (the one definition)
    Mutant(
        "norm_torque_rp_scale",
        "normalisation",
        "TQ_RP = 2 b l w_max^2 (not b l w_max^2), for both ends",
        (
            E(
                SCALES,
                "v.thrust_coeff_N_s2 * v.arm_length_m * w2,",
                "2.0 * v.thrust_coeff_N_s2 * v.arm_length_m * w2,",
            ),
        ),
        ("tests/unit/test_wire_scales.py",),
    ),
    Mutant(
        "norm_torque_yaw_scale",
        "normalisation",
        "TQ_Y = d w_max^2 (not 2 d w_max^2), for both ends",
        (E(SCALES, "2.0 * v.drag_coeff_N_m_s2 * w2,", "v.drag_coeff_N_m_s2 * w2,"),),
        ("tests/unit/test_wire_scales.py",),
    ),
    Mutant(
        "norm_thrust_in_rotor_speed",
        "normalisation",
        "thrust control linear in rotor speed (sqrt(U1/T_max)), encoded and decoded",
        (
            E(
                SCALES,
                "return clamp_finite(U1_N / s.thrust_max_N, 0.0, 1.0)",
                "return clamp_finite(math.sqrt(max(U1_N, 0.0) / s.thrust_max_N), 0.0, 1.0)",
            ),
            E(
                SCALES,
                "return thrust_norm * s.thrust_max_N",
                "return thrust_norm**2 * s.thrust_max_N",
            ),
        ),
        ("tests/unit/test_wire_scales.py",),
    ),
    Mutant(
        "norm_motor_w_min_ignored",
        "normalisation",
        "motor command u = w / w_max, encoded and decoded (w_min ignored)",
        (
            E(
                SCALES,
                "return tuple(clamp_finite((w - s.w_min_rad_s) / span, 0.0, 1.0) for w in w_rad_s)",
                "return tuple(clamp_finite(w / s.w_max_rad_s + 0.0 * span, 0.0, 1.0) "
                "for w in w_rad_s)",
            ),
            E(
                SCALES,
                "return tuple(lo + u * (hi - lo) for u in u_norm)",
                "return tuple(u * hi for u in u_norm)",
            ),
        ),
        ("tests/unit/test_wire_scales.py",),
    ),
    Mutant(
        "norm_motor_linear_in_thrust",
        "normalisation",
        "motor command linear in w^2 (thrust), encoded and decoded",
        (
            E(
                SCALES,
                "return tuple(clamp_finite((w - s.w_min_rad_s) / span, 0.0, 1.0) for w in w_rad_s)",
                "return tuple(clamp_finite((w * w - s.w_min_rad_s**2) "
                "/ (span * (s.w_max_rad_s + s.w_min_rad_s)), "
                "0.0, 1.0) for w in w_rad_s)",
            ),
            E(
                SCALES,
                "return tuple(lo + u * (hi - lo) for u in u_norm)",
                "return tuple((lo * lo + u * (hi * hi - lo * lo)) ** 0.5 for u in u_norm)",
            ),
        ),
        ("tests/unit/test_wire_scales.py", "tests/unit/test_offboard_conversions.py"),
    ),
    Mutant(
        "norm_hover_thrust_ignored",
        "normalisation",
        "collective thrust U1 / T_max, MPC_THR_HOVER ignored",
        (
            E(
                SCALES,
                "return clamp_finite(U1_N / s.weight_N * s.hover_thrust_norm, 0.0, 1.0)",
                "return clamp_finite(U1_N / s.thrust_max_N + 0.0 * s.hover_thrust_norm, 0.0, 1.0)",
            ),
        ),
        ("tests/unit/test_offboard_conversions.py", "tests/unit/test_wire_scales.py"),
    ),
    Mutant(
        "norm_hover_fallback_half",
        "normalisation",
        "MPC_THR_HOVER missing: falls back to 0.5, not m g / T_max",
        (
            E(
                SCALES,
                "nominal_hover_thrust_norm(v) if hover_thrust_norm is None else hover_thrust_norm,",
                "0.5 if hover_thrust_norm is None else hover_thrust_norm,",
            ),
        ),
        ("tests/unit/test_offboard_conversions.py", "tests/unit/test_wire_scales.py"),
    ),
    Mutant(
        "vehicle_hover_thrust_in_speed",
        "normalisation",
        "MPC_THR_HOVER (the vehicle's, and the nominal fallback) as sqrt(m g / T_max)",
        (
            E(
                SCALES,
                "return v.mass_kg * v.gravity_m_s2 / v.thrust_max_N\n",
                "return (v.mass_kg * v.gravity_m_s2 / v.thrust_max_N) ** 0.5\n",
            ),
        ),
        ("tests/unit/test_wire_scales.py",),
    ),
    # ================================================= timing
    Mutant(
        "timing_controller_dt_is_physics_dt",
        "timing",
        "the controller integrates with the physics step, not its own period",
        (
            E(
                "tools/closed_loop.py",
                "out = ctrl.step(seen, ref, dt_ctrl)",
                "out = ctrl.step(seen, ref, dt_phys)",
            ),
            E(
                "offboard/app.py",
                "controller_period_s=self.period_s,",
                "controller_period_s=1.0 / self.scenario.physics_rate_hz,",
            ),
            E(
                "offboard/app.py",
                "self.ctrl.prepare(self.period_s)",
                "self.ctrl.prepare(1.0 / self.scenario.physics_rate_hz)",
            ),
        ),
        ("tests/unit/test_loop_timing.py",),
    ),
    Mutant(
        "timing_substeps_plus_one",
        "timing",
        "n_sub + 1 physics steps per control period (both loops)",
        (
            E(
                "tools/closed_loop.py",
                "for j in range(n_sub):",
                "for j in range(n_sub + 1):",
                count=2,
            ),
            E("tools/batched_loop.py", "for j in range(n_sub):", "for j in range(n_sub + 1):"),
            E(
                "sim_bridge/runner.py",
                "        for _ in range(self.lockstep_substeps):\n",
                "        for _ in range(self.lockstep_substeps + 1):\n",
            ),
        ),
        ("tests/unit/test_loop_timing.py",),
    ),
    Mutant(
        "realtime_published_step_late",
        "timing",
        "vehicle real time: the step whose state a stream publishes planned one step late",
        (
            E(
                "sim_bridge/runner.py",
                "return min(math.ceil((t_due - 1e-9) / v.dt - 1e-6), k + LAZY_MAX_STEPS)",
                "return min(math.ceil((t_due - 1e-9) / v.dt - 1e-6) + 1, k + LAZY_MAX_STEPS)",
            ),
        ),
        ("tests/unit/test_sim_bridge_realtime_plan.py",),
    ),
    Mutant(
        "realtime_waiting_setpoint_runs_late",
        "timing",
        "vehicle real time: a step a received setpoint waits for may run late",
        (
            E(
                "sim_bridge/runner.py",
                "if self._pending is not None or self._impaired or",
                "if self._impaired or",
            ),
        ),
        ("tests/unit/test_sim_bridge_realtime_plan.py",),
    ),
    Mutant(
        "phase_lock_long_way_round",
        "timing",
        "phase lock: the phase error not wrapped (a state just after the deadlines waits a period)",
        (
            E(
                "offboard/timing/phase_lock.py",
                "self.phase_error_s = (p50 - self.margin_s + h) % T - h",
                "self.phase_error_s = p50 - self.margin_s",
            ),
        ),
        ("tests/unit/test_phase_lock.py",),
    ),
    Mutant(
        "phase_lock_margin_ignores_the_hold",
        "timing",
        "phase lock: the margin covers the whole late-side jitter, the hold's part too",
        (
            E(
                "offboard/timing/phase_lock.py",
                "self.margin_s = self.margin_min_s + max(0.0, (p50 - p10) - self.hold_max_s)",
                "self.margin_s = self.margin_min_s + (p50 - p10)",
            ),
        ),
        ("tests/unit/test_phase_lock.py",),
    ),
    Mutant(
        "phase_lock_no_hold",
        "timing",
        "phase lock: a tick whose state is late does not wait for it (answers the old one)",
        (
            E(
                "offboard/app.py",
                "s.time_usec != self._last_tick_usec:",
                "True:",
            ),
        ),
        ("tests/unit/test_phase_lock.py",),
    ),
    Mutant(
        "phase_lock_hold_past_the_gap",
        "timing",
        "phase lock: the hold bound ignores the slew (two ticks may come closer than the gap)",
        (
            E(
                "offboard/timing/phase_lock.py",
                "(1.0 - min_gap_fraction) * period_s - self.slew_max_per_tick_s)",
                "(1.0 - min_gap_fraction) * period_s)",
            ),
        ),
        ("tests/unit/test_phase_lock.py",),
    ),
    Mutant(
        "fifo_inherited_by_children",
        "timing",
        "SCHED_FIFO without SCHED_RESET_ON_FORK: the vehicle and figure scripts inherit it",
        (
            E(
                "quadcore/io/realtime.py",
                'policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)',
                "policy = os.SCHED_FIFO",
            ),
        ),
        ("tests/unit/test_realtime_scheduling.py",),
    ),
    Mutant(
        "lockstep_stop_drops_the_answer",
        "timing",
        "a stop ends the lockstep wait without reading the answer already in the socket",
        (
            E(
                "sim_bridge/runner.py",
                "                for data, addr in self.transport.recv_all():",
                "                for data, addr in ():",
            ),
        ),
        ("tests/unit/test_lockstep_stop.py",),
    ),
    Mutant(
        "tools_keep_an_inherited_ignored_sigint",
        "timing",
        "bench and sweep keep SIGINT as inherited: started with it ignored, Ctrl-C does nothing",
        (
            E(
                "tools/bench_procs.py",
                "signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),",
                "signal.SIGINT: signal.getsignal(signal.SIGINT),",
            ),
        ),
        ("tests/unit/test_bench_procs.py",),
    ),
    Mutant(
        "lockstep_spin_pair_not_counted",
        "timing",
        "lockstep polls when the pinned pair is all the machine has (2 CPUs)",
        (
            E(
                "offboard/vehicle_process.py",
                "return cpus - 2 - load_1min >= SPIN_SPARE_CPUS",
                "return cpus - load_1min >= SPIN_SPARE_CPUS",
            ),
        ),
        ("tests/unit/test_offboard_vehicle_process.py",),
    ),
    Mutant(
        "timing_compensation_backwards",
        "timing",
        "latency compensation predicts backwards in time",
        (E(COMP, "h = horizon_s / n", "h = -horizon_s / n"),),
        ("tests/unit/test_offboard_timing.py",),
    ),
    Mutant(
        "timing_timesync_offset_sign",
        "timing",
        "TIMESYNC offset tc1 - rtt/2 - now (half round trip sign)",
        (
            E(
                COMP,
                "offset = tc1_ns * 1e-9 + rtt / 2.0 - now_ns * 1e-9",
                "offset = tc1_ns * 1e-9 - rtt / 2.0 - now_ns * 1e-9",
            ),
        ),
        ("tests/unit/test_offboard_timing.py",),
    ),
    Mutant(
        "timing_vehicle_timesync_in_us",
        "timing",
        "vehicle TIMESYNC in us, not ns (its answers and its own stream)",
        (
            E(
                SERVER,
                "M.MAVLink_timesync_message(int(round(t_now * 1e9)), msg.ts1)",
                "M.MAVLink_timesync_message(int(round(t_now * 1e6)), msg.ts1)",
            ),
            E(
                SIM_TM,
                "M.MAVLink_timesync_message(0, int(round(s.t_s * 1e9)))",
                "M.MAVLink_timesync_message(0, int(round(s.t_s * 1e6)))",
            ),
        ),
        ("tests/unit/test_protocol_units.py",),
    ),
    # ================================================= protocol
    Mutant(
        "proto_ack_target_zero",
        "protocol",
        "COMMAND_ACK target_system/component 0 (not the sender)",
        (
            E(
                SERVER,
                "command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()",
                "command, result, 0, 0, 0, 0",
            ),
        ),
        ("tests/unit/test_sim_bridge_link.py",),
    ),
    Mutant(
        "proto_custom_mode_bytes_swapped",
        "protocol",
        "PX4 custom_mode main/sub bytes swapped (main << 24 | sub << 16) on both ends",
        (
            E(MODES, "return (main << 16) | (sub << 24)", "return (main << 24) | (sub << 16)"),
            E(
                MODES,
                "mode_from_px4((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)",
                "mode_from_px4((custom_mode >> 24) & 0xFF, (custom_mode >> 16) & 0xFF)",
            ),
            E(OFF_TM, "PX4_OFFBOARD = 6 << 16", "PX4_OFFBOARD = 6 << 24"),
            E(OFF_TM, "PX4_HOLD = (4 << 16) | (3 << 24)", "PX4_HOLD = (4 << 24) | (3 << 16)"),
            E(OFF_TM, "PX4_LAND = (4 << 16) | (6 << 24)", "PX4_LAND = (4 << 24) | (6 << 16)"),
            E(
                OFF_TM,
                "return (self.custom_mode >> 16) & 0xFF == 6",
                "return (self.custom_mode >> 24) & 0xFF == 6",
            ),
            E(
                OFF_TM,
                "main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF",
                "main, sub = (custom_mode >> 24) & 0xFF, (custom_mode >> 16) & 0xFF",
            ),
            E(
                COMMANDS,
                "float((cm >> 16) & 0xFF),\n        float((cm >> 24) & 0xFF),",
                "float((cm >> 24) & 0xFF),\n        float((cm >> 16) & 0xFF),",
            ),
            E(
                COMMANDS,
                "float((PX4_OFFBOARD >> 16) & 0xFF), 0.0)",
                "float((PX4_OFFBOARD >> 24) & 0xFF), 0.0)",
            ),
        ),
        ("tests/unit/test_fc_commander.py", "tests/unit/test_offboard_conversions.py"),
    ),
    Mutant(
        "proto_ap_guided_number",
        "protocol",
        "ArduCopter GUIDED as mode 15 instead of 4 (mode.h), at both ends",
        (
            E(AP_CMDR, "    GUIDED = 4\n", "    GUIDED = 15\n"),
            E(
                OFF_AP,
                "APM_STABILIZE, APM_ALT_HOLD, APM_AUTO, APM_GUIDED = 0, 2, 3, 4",
                "APM_STABILIZE, APM_ALT_HOLD, APM_AUTO, APM_GUIDED = 0, 2, 3, 15",
            ),
        ),
        ("tests/unit/test_ardupilot_persona.py",),
    ),
    Mutant(
        "proto_ap_attitude_thrust_ignore_bits_swapped",
        "protocol",
        "SET_ATTITUDE_TARGET read with the attitude-ignore (128) and thrust-ignore (64) "
        "bits swapped (GCS_MAVLink_Copter.cpp)",
        (
            E(
                AP_SP,
                "THROTTLE_IGNORE, ATTITUDE_IGNORE = 64, 128",
                "THROTTLE_IGNORE, ATTITUDE_IGNORE = 128, 64",
            ),
        ),
        ("tests/unit/test_ardupilot_persona.py",),
    ),
    Mutant(
        "proto_set_mode_params_swapped",
        "protocol",
        "DO_SET_MODE main mode in param3, sub mode in param2 (both ends)",
        (
            E(
                PX4_PERSONA,
                "main = int(p[1]) if _finite(p[1]) else 0\n"
                "            sub = int(p[2]) if _finite(p[2]) else 0",
                "main = int(p[2]) if _finite(p[2]) else 0\n"
                "            sub = int(p[1]) if _finite(p[1]) else 0",
            ),
            E(
                COMMANDS,
                "float((cm >> 16) & 0xFF),\n        float((cm >> 24) & 0xFF),",
                "float((cm >> 24) & 0xFF),\n        float((cm >> 16) & 0xFF),",
            ),
            E(
                COMMANDS,
                "_ENABLED), float((PX4_OFFBOARD >> 16) & 0xFF), 0.0)",
                "_ENABLED), 0.0, float((PX4_OFFBOARD >> 16) & 0xFF))",
            ),
        ),
        ("tests/unit/test_protocol_units.py", "tests/unit/test_offboard_session.py"),
    ),
    Mutant(
        "proto_offboard_loss_inclusive",
        "protocol",
        "COM_OF_LOSS_T: signal still ok at exactly the timeout",
        (
            E(
                "sim_bridge/fc/commander.py",
                "and t - self.last_setpoint_t < self.params.offboard_loss_timeout_s",
                "and t - self.last_setpoint_t <= self.params.offboard_loss_timeout_s",
            ),
        ),
        ("tests/unit/test_fc_commander.py",),
    ),
    Mutant(
        "proto_offboard_loss_timeout_ms",
        "protocol",
        "COM_OF_LOSS_T read as milliseconds",
        (
            E(
                VEH,
                "offboard_loss_timeout_s=fc.offboard_loss_timeout_s,",
                "offboard_loss_timeout_s=fc.offboard_loss_timeout_s * 1e-3,",
            ),
        ),
        ("tests/unit/test_protocol_units.py",),
    ),
    Mutant(
        "proto_loss_action_codes_swapped",
        "protocol",
        "COM_OBL_RC_ACT 4/5 (Land/Hold) swapped",
        (
            E(
                "sim_bridge/link/params.py",
                'fc.offboard_loss_action = "land" if int(v) == 4 else "hold"',
                'fc.offboard_loss_action = "land" if int(v) == 5 else "hold"',
            ),
            E(
                "sim_bridge/link/params.py",
                'lambda: 4 if fc.offboard_loss_action == "land" else 5',
                'lambda: 5 if fc.offboard_loss_action == "land" else 4',
            ),
        ),
        ("tests/unit/test_protocol_units.py",),
    ),
    # ================================================= SE(3) (Lee 2010) and PX4 cascade
    Mutant(
        "se3_attitude_error_transposed",
        "baselines",
        "eq 10: e_R from R^T R_d - R_d^T R (the sign of the attitude error flipped)",
        (E(SE3, "E = [[sum(Rd[k][i] * R[k][j]", "E = [[sum(R[k][i] * Rd[k][j]"),),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "se3_gravity_dropped",
        "baselines",
        "eq 12: F_d without + m g e3",
        (E(SE3, "F = (F[0], F[1], F[2] + m * g)", "F = (F[0], F[1], F[2])"),),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "se3_velocity_feedback_sign",
        "baselines",
        "eq 12: + kv e_v (velocity error fed back with the wrong sign)",
        (E(SE3, "- kv[i] * ev[i] + ref.acc_enu[i]", "+ kv[i] * ev[i] + ref.acc_enu[i]"),),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "se3_thrust_not_projected",
        "baselines",
        "eq 12: f = |F_d| instead of F_d . R e3",
        (
            E(
                SE3,
                "f = F[0] * b3[0] + F[1] * b3[1] + F[2] * b3[2]",
                "f = math.sqrt(F[0] * F[0] + F[1] * F[1] + F[2] * F[2])",
            ),
        ),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "se3_gyroscopic_term_dropped",
        "baselines",
        "eq 13: Omega x J Omega dropped",
        (
            E(
                SE3,
                "- WxRtRdWd[i]) + WxJW[i] for i in range(3))",
                "- WxRtRdWd[i]) for i in range(3))",
            ),
        ),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "se3_b2d_cross_order",
        "baselines",
        "b2d = b1d x b3d: a left-handed R_d",
        (E(SE3, "_unit(_cross(b3d, b1c))", "_unit(_cross(b1c, b3d))"),),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "px4_position_error_sign",
        "baselines",
        "PositionControl: vel_sp from pos - pos_sp",
        (
            E(
                PX4C,
                "Pp[i] * (ref.pos_enu[i] - x.pos_enu[i])",
                "Pp[i] * (x.pos_enu[i] - ref.pos_enu[i])",
            ),
        ),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "px4_velocity_derivative_sign",
        "baselines",
        "PositionControl: + D vel_dot (the damping term pushes)",
        (E(PX4C, "- V.D[i] * vel_dot[i]", "+ V.D[i] * vel_dot[i]"),),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "px4_velocity_integral_dropped",
        "baselines",
        "PositionControl: the velocity integral never grows",
        (E(PX4C, "s.vel_int[i] + V.I_1_s2[i] * vel_err[i] * dt", "s.vel_int[i]"),),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "px4_thrust_not_projected",
        "baselines",
        "_accelerationControl: U1 not divided by e3 . body_z",
        (
            E(
                PX4C,
                "U1 = self.m * (acc_sp[2] + self.g) / body_z[2]",
                "U1 = self.m * (acc_sp[2] + self.g)",
            ),
        ),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "px4_attitude_error_reversed",
        "baselines",
        "AttitudeControl: qe = qd^-1 q (rotation from qd to q)",
        (E(PX4C, "qe = quat_mul(quat_conj(q), qd)", "qe = quat_mul(quat_conj(qd), q)"),),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "px4_yaw_gain_not_compensated",
        "baselines",
        "setProportionalGain: the yaw gain not divided by MC_YAW_WEIGHT",
        (E(PX4C, "Pz = P[2] / yaw_w if yaw_w > 1e-4 else P[2]", "Pz = P[2]"),),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "px4_yaw_feedforward_about_body_z",
        "baselines",
        "AttitudeControl: the yaw rate fed forward about body z, not world z",
        (
            E(
                PX4C,
                "ff = quat_rotate(quat_conj(q), (0.0, 0.0, yawspeed))",
                "ff = (0.0, 0.0, yawspeed)",
            ),
        ),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "px4_rate_derivative_sign",
        "baselines",
        "RateControl: + D angular_accel",
        (E(PX4C, "- Rg.D_s2[i] * rate_dot[i]", "+ Rg.D_s2[i] * rate_dot[i]"),),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "px4_torque_not_scaled",
        "baselines",
        "normalised torque sent as N m (no TQ_RP / TQ_Y)",
        (
            E(
                PX4C,
                "U = (U1, tq[0] * ts[0], tq[1] * ts[1], tq[2] * ts[2])",
                "U = (U1, tq[0], tq[1], tq[2])",
            ),
        ),
        ("tests/unit/test_baselines.py",),
    ),
    Mutant(
        "tick_controller_fault_ignored",
        "protocol",
        "a NaN output flown (the tick runner does not check the controller's output)",
        (E(TICK, "problem = output_problem(out, self.encoder.level)", "problem = None"),),
        ("tests/unit/test_offboard_app_parts.py", "tests/unit/test_controller_protocol.py"),
    ),
    Mutant(
        "tick_controller_fault_no_hover",
        "protocol",
        "after a controller fault the last good output is re-sent, not the hover output",
        (E(TICK, "self.last_out = self.hover(plan.reference.yaw_rad)", "pass"),),
        ("tests/unit/test_offboard_app_parts.py",),
    ),
)
