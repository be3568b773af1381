"""The batched in-process closed loop: B runs of tools/closed_loop.py at once.

:func:`run_batched` takes B :class:`~tools.closed_loop.RunSetup` (the arguments
of ``run_closed_loop``) and advances them together, each with its own true
and nominal vehicle, gains, disturbances, start state, latency, jitter and
noise, as numpy arrays whose last axis is the run. It computes what the
scalar path computes, float for float where the operations allow
(tests/unit/test_batched_loop.py: the same seeds agree to 1e-9 m over the
20 s paper scenario, diverging runs diverge at the same tick).

Why numpy and not a compiled kernel: see docs/sweeps.md ("The batched
simulator"); in short, numpy over the batch meets the throughput target
with no compile step or extra dependency, and its element-wise operations
are the scalar path's IEEE operations in the same order.

What the runs of one batch must share (checked, ValueError otherwise): the
controller kind, the physics and control rates, the duration, the reference,
and the kinds of the disturbance profiles (values and times may differ;
Gauss-Markov profiles draw from Python's ``random`` one sample at a time
and are not batched: use the scalar path; nor is latency compensation).
The controller options may differ per run: IBS's derivative filter, IBS-CF's
eps compensation and filter start, the mixer's saturation rule (each a
per-run mask; a run without an option computes the plain law's floats).

Which scalar function each block mirrors (same operations, same order; a
change there must be made here too):

==========================  ===============================================  =========
block here                  scalar original                                  equations
==========================  ===============================================  =========
``_plant_step``             sim_bridge/dynamics/plant.py QuadrotorPlant.step  1, 2, 5
``_wrench``                 QuadrotorPlant._wrench (mixer rows, Omega_T)     2, 4
``_derivative``             QuadrotorPlant._rigid (RK4 stages of ``step``)   1, 2, q-dot
``_stage``                  the stage states x + h k of ``step``             (RK4)
``_disturbance``            sim_bridge/disturbances.py Disturbances.sample   1 (F_d)
``_observe``                tools/closed_loop.py observe, rotations           3
                            euler_from_quat, Mixer.signed_speed_sum
``_trig``                   offboard/controllers/common.py trig_of           3, 7
``_translational``          TranslationalLaw.compute / _axis_law / advance   25-40
``_g0_mul`` ``_g0_t_mul``   common.g0_mul, g0_t_mul, g0_inv_mul              3, 7
``_g0_inv_mul``
``_moments``                common.RotationalModel.moments                   7, 8, 22, 53
``_ibs``                    offboard/controllers/ibs.py _rotational,         9-22
                            low_pass
``_ibs_cf``                 offboard/controllers/ibs_cf.py _rotational       41-54
``_rotor_speeds``           quadcore/airframe.py Mixer.rotor_speeds          4 (inverse)
``_step_controller``        common.Cascade.step and _fallback                (cascade)
``run_batched`` loop        tools/closed_loop.py run_closed_loop, the        (ZOH)
                            command_schedule of latency and jitter
==========================  ===============================================  =========

Three functions are taken from libm through Python's ``math`` (element by
element) because numpy's own tan, arcsin and arctan2 differ from it in the
last bit for some arguments; sin, cos and sqrt are numpy's (the same floats
here; tested).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from offboard.controllers.filters import lag_factor, lag_input_gain, td_transition
from offboard.reference import make_trajectory
from quadcore.airframe import Mixer
from quadcore.scenario import ScenarioSpec
from sim_bridge.dynamics.plant import QuadrotorPlant
from tools.closed_loop import (
    COS_DIVERGED_TILT,
    DIVERGED_ERROR_M,
    N_NOISE,
    RunLog,
    RunSetup,
    command_schedule,
    impairment_rng,
    initial_state,
    loop_timing,
)

NOISE_BLOCK_TICKS = 256  # sensor noise is drawn per run in blocks of this many ticks
_PI = math.pi
_TWO_PI = 2.0 * math.pi


@functools.lru_cache(maxsize=256)
def _td_transition(F1: float, F2: float, dt: float) -> tuple[float, float, float, float]:
    """filters.td_transition, once per distinct (F1, F2, dt) of a batch (scipy's expm)."""
    return td_transition(F1, F2, dt)


@functools.lru_cache(maxsize=256)
def _plant(vehicle) -> QuadrotorPlant:
    return QuadrotorPlant(vehicle)


@functools.lru_cache(maxsize=256)
def _mixer(vehicle) -> Mixer:
    return Mixer(vehicle)


def _libm(fn, *args: np.ndarray) -> np.ndarray:
    """fn (a ``math`` function) element by element: libm's floats, as the scalar path."""
    shape = args[0].shape
    flat = [a.ravel().tolist() for a in args]
    return np.fromiter(map(fn, *flat), float, args[0].size).reshape(shape)


def _wrap_pi(a: np.ndarray) -> np.ndarray:
    """quadcore.rotations.wrap_pi: Python's float % and np.mod agree (tested)."""
    return np.mod(a + _PI, _TWO_PI) - _PI


def _clamp(v: np.ndarray, lo, hi) -> np.ndarray:
    """``lo if v < lo else hi if v > hi else v`` (NaN passes, as in the scalar code)."""
    return np.minimum(np.maximum(v, lo), hi)


# ------------------------------------------------------------------ per-run constants
def _col(values) -> np.ndarray:
    return np.array(values, dtype=float)


def _rows(a) -> np.ndarray:
    """A per-run array with the run axis last, C-contiguous: numpy's element-wise
    loops over strided (transposed) operands, and over what they produce, are
    several times slower than over contiguous rows (the same floats)."""
    return np.ascontiguousarray(a, dtype=float)


def _plant_params(setups: Sequence[RunSetup], dt: float) -> SimpleNamespace:
    """QuadrotorPlant.__init__'s constants of each run's true vehicle, shape (..., B)."""
    plants = [_plant(s.vehicle) for s in setups]
    vs = [s.vehicle for s in setups]
    Ix = _col([v.inertia_kg_m2.x for v in vs])
    Iy = _col([v.inertia_kg_m2.y for v in vs])
    Iz = _col([v.inertia_kg_m2.z for v in vs])
    Ipz = _col([v.rotor_inertia_kg_m2 for v in vs])
    km = [v.esc_gain_1_s for v in vs]
    return SimpleNamespace(
        m_inv=_col([1.0 / v.mass_kg for v in vs]),
        g=_col([v.gravity_m_s2 for v in vs]),
        # eq 2's inertia differences, as QuadrotorPlant (_Iy_Iz, _Iz_Ix, _Ix_Iy)
        I_diff=np.stack([Iy - Iz, Iz - Ix, Ix - Iy]),
        Ipz_signed=np.stack([-Ipz, Ipz, np.zeros_like(Ipz)]),  # -Ipz q OT, +Ipz p OT, none
        I=np.stack([Ix, Iy, Iz]),
        w_lo=_col([v.rotor_speed_min_rad_s for v in vs]),
        w_hi=_col([v.rotor_speed_max_rad_s for v in vs]),
        ideal=np.array([k is None for k in km]),
        # eq 5's exact decay over dt/2 and dt, as QuadrotorPlant.step caches them, (2, 1, B)
        esc_half_full=np.array(
            [
                [[0.0 if k is None else math.exp(-k * dt / 2) for k in km]],
                [[0.0 if k is None else math.exp(-k * dt) for k in km]],
            ]
        ),
        # the mixer's columns: M[k] is rotor k's (U1..U4 row, B) coefficients
        M=_rows(np.array([p.mixer.matrix for p in plants]).transpose(2, 1, 0)),
        spin=_rows(np.array([p.mixer.spin for p in plants]).T),  # (rotor, B)
        any_ideal=any(k is None for k in km),
        ws=_plant_workspace(len(vs)),
    )


def _controller_params(setups: Sequence[RunSetup], dt: float) -> SimpleNamespace:
    """The constants of each run's controller (built on its nominal vehicle)."""
    noms = [s.nominal_vehicle or s.vehicle for s in setups]
    ps = [s.controller_params for s in setups]
    mixers = [_mixer(v) for v in noms]
    I = _rows(np.array([[v.inertia_kg_m2.x, v.inertia_kg_m2.y, v.inertia_kg_m2.z] for v in noms]).T)
    Ipz = _col([v.rotor_inertia_kg_m2 for v in noms])

    def gain(name: str) -> np.ndarray:
        return _rows(np.array([getattr(p.gains, name) for p in ps], dtype=float).T)  # (3, B)

    def limit(name: str) -> np.ndarray:
        return _col([getattr(p.limits, name) for p in ps])

    sq_lo = _col([m.w_min**2 for m in mixers])
    sq_hi = _col([m.w_max**2 for m in mixers])
    tol = 1e-12 * sq_hi  # Mixer.__init__: round-off is not saturation
    c = SimpleNamespace(
        kind=ps[0].kind,
        m=_col([v.mass_kg for v in noms]),
        g=_col([v.gravity_m_s2 for v in noms]),
        L1=gain("Lambda1_1_s2"),
        A1=gain("A1_1_s"),
        A2=gain("A2_1_s"),
        L2=gain("Lambda2_1_s2"),
        A3=gain("A3_1_s"),
        A4=gain("A4_1_s"),
        pitch_max=limit("g0_pitch_max_rad"),
        thrust_min=limit("thrust_min_N"),
        thrust_max=limit("thrust_max_N"),
        att_int_max=limit("attitude_integral_max_rad_s"),
        pos_int_max=limit("position_integral_max_m_s"),
        sin_tilt_max=_col([math.sin(p.limits.tilt_max_rad) for p in ps]),
        cos_tilt_max=_col([math.cos(p.limits.tilt_max_rad) for p in ps]),
        # RotationalModel: f1's coefficients (eq 8) and g1^-1 = diag(I)
        I=I,
        cf1=(I[1] - I[2]) / I[0],
        cf2=Ipz / I[0],
        cf3=(I[2] - I[0]) / I[1],
        cf4=Ipz / I[1],
        cf5=(I[0] - I[1]) / I[2],
        inv=_rows(np.array([m.inverse for m in mixers]).transpose(1, 2, 0)),  # (rotor, U row, B)
        inv_cols=_rows(
            np.array([m.inverse for m in mixers]).transpose(2, 1, 0)
        ),  # (U row, rotor, B)
        share=_col([m.inverse[0][0] for m in mixers]),  # the collective's share per rotor
        sq_lo=sq_lo,
        sq_hi=sq_hi,
        sq_lo_tol=sq_lo - tol,
        sq_hi_tol=sq_hi + tol,
        clip=np.array([p.mixer_saturation == "clip" for p in ps]),  # Mixer's per-rotor rule
    )
    if c.kind == "ibs":  # IBSController.prepare: the derivative filters (0: none)
        filt = [p.derivative_filter for p in ps]
        c.dfilt = np.array([f is not None for f in filt])
        c.dfilt_any = bool(c.dfilt.any())
        c.fx = _rows(np.array(
            [[0.0] * 3 if f is None else [*(math.exp(-w * dt) for w in f.x1d_bandwidth_1_s), 0.0]
             for f in filt]
        ).T)  # fmt: skip
        c.fv = _rows(np.array(
            [[0.0] * 3 if f is None else [math.exp(-w * dt) for w in f.v1_bandwidth_1_s]
             for f in filt]
        ).T)  # fmt: skip
    if c.kind == "ibs_cf":  # IBSCFController._discretise and its options
        c.eps_on = np.array([p.eps_compensation for p in ps])
        c.measured = np.array([p.filter_start == "measured" for p in ps])
        c.cf_f = _rows(
            np.array([[lag_factor(g, dt) for g in p.command_filter.Gamma_1_s] for p in ps]).T
        )
        c.Gamma = _rows(np.array([p.command_filter.Gamma_1_s for p in ps], dtype=float).T)
        c.eps_f = _rows(np.array([[lag_factor(a, dt) for a in p.gains.A1_1_s] for p in ps]).T)
        c.eps_g = _rows(np.array([[lag_input_gain(a, dt) for a in p.gains.A1_1_s] for p in ps]).T)
        td = np.array(
            [
                [
                    _td_transition(f1, f2, dt)
                    for f1, f2 in zip(
                        p.tracking_differentiator.F1_1_s2,
                        p.tracking_differentiator.F2_1_s,
                        strict=True,
                    )
                ]
                for p in ps
            ]
        )  # (B, axis, 4)
        c.td = _rows(td.transpose(2, 1, 0))  # (a11 a12 a21 a22, axis, B)
    return c


# ------------------------------------------------------------------------- the plant
def _wrench(P: SimpleNamespace, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """QuadrotorPlant._wrench: U (..., 4, B) = rows . w^2 (eq 4), Omega_T (..., B) (eq 2)
    of rotor speeds w (..., 4, B): one set of speeds, or several stacked."""
    s, M = w * w, P.M
    # a1 s1 + a2 s2 + a3 s3 + a4 s4 per row (M[k]: rotor k's column)
    U = (
        M[0] * s[..., 0:1, :]
        + M[1] * s[..., 1:2, :]
        + M[2] * s[..., 2:3, :]
        + M[3] * s[..., 3:4, :]
    )
    o = P.spin * w
    return U, o[..., 0, :] + o[..., 1, :] + o[..., 2, :] + o[..., 3, :]


# The state y is kept as 17 rows: the 13 rigid-body states and -q (rows 13-16), so
# that the products of eq 1, of the quaternion kinematics (q_dot = 1/2 q (x) [0,
# omega]) and the rates of eq 2 come from two gathers from y and one multiplication.
# The products are ordered so that one addition forms both eq 1's and q_dot's first
# sums, written straight into k's rows 3-9: rows 0-2 and 7-9 give eq 1's
# 2 (qx qz + qw qy), 2 (qy qz - qw qx), 2 (qx^2 + qy^2) as a + b; rows 3-6, 10-13
# and 14-17 give q_dot = 1/2 ((A1 B1 + A2 B2) + A3 B3) per component, the signs
# carried by the -q rows (exact: (-a) b = -(a b), x + (-y) = x - y); rows 18-20 are
# eq 2's rate pairs (q, r), (p, r), (p, q), gathered, not multiplied.
N_Y = 17
_Y_A = np.array([7, 8, 7, 14, 6, 6, 6, 6, 13, 8, 15, 8, 14, 7, 16, 16, 9, 15, 11, 10, 10])
_Y_B = np.array([9, 9, 7, 10, 10, 11, 12, 8, 7, 8, 11, 12, 12, 11, 12, 11, 10, 10, 12, 12, 11])
_Y_AB = np.concatenate([_Y_A, _Y_B])
# k's rows 3-9 times this after the sums: eq 1's 2 (...), q_dot's 1/2 (...) (as a
# full (7, B) array in the workspace: numpy's loop over a broadcast column is slower)
_K_SCALE = (2.0, 2.0, 2.0, 0.5, 0.5, 0.5, 0.5)


def _with_neg_q(y13: np.ndarray) -> np.ndarray:
    """(13, B) rigid-body states -> the (17, B) state of this module (rows 13-16: -q)."""
    y = np.empty((N_Y, y13.shape[1]))
    y[0:13] = y13
    np.negative(y[6:10], out=y[13:17])
    return y


def _k_views(k: np.ndarray) -> SimpleNamespace:
    """The row blocks of a (13, B) derivative buffer that _derivative writes (views,
    made once: a slice costs about as much as a small ufunc call)."""
    return SimpleNamespace(
        k=k, pos=k[0:3], sums=k[3:10], q_dot=k[6:10], acc=k[3:6], acc_z=k[5],
        rates=k[10:13], vel_q_rates=k[3:13],
    )  # fmt: skip


def _plant_workspace(B: int) -> SimpleNamespace:
    """The plant's buffers, allocated once per batch and written in place (out=).

    Why: at B = 1024 a (17..21, B) float64 temporary is 140-170 KB, above glibc
    malloc's mmap threshold (128 KB), so each fresh one was a new mapping whose
    pages fault in on first touch: about 600 page faults per control tick in a
    fresh process, where that was about a third of the batch's CPU time (glibc
    raises its threshold after such frees, so later batches paid less, and the
    figures depended on what ran before). Fewer temporaries also mean fewer
    allocations and less cache traffic. The floats do not change: the same
    operations write into these buffers instead of new arrays."""
    gab, prod = np.empty((len(_Y_AB), B)), np.empty((18, B))  # both gathers, one call
    ga, gb = gab[0 : len(_Y_A)], gab[len(_Y_A) :]
    ys = np.empty((N_Y, B))  # an RK4 stage state (rows 0-2 scratch)
    # eq 1's and eq 2's disturbance rows in k's rows 3-12 order, -0.0 in the q_dot
    # rows (x + (-0.0) is x, bit for bit, for every x: +0.0 would turn -0.0 into +0.0)
    d10 = np.full((10, B), -0.0)
    return SimpleNamespace(
        gab=gab, ga_18=ga[0:18], gb_18=gb[0:18],
        prod=prod, sums_a=prod[0:7], sums_b=prod[7:14], q_dot_c=prod[14:18],
        om_a=ga[18:21], om_b=gb[18:21], dom_ot=np.empty((3, B)), f=np.empty((3, B)),
        d10=d10, d10_acc=d10[0:3], d10_rates=d10[7:10], d_src=None,
        k_scale=np.repeat(np.array(_K_SCALE)[:, None], B, axis=1),
        stage=ys, stage_lo=ys[0:10], stage_vel_q_rates=ys[3:13], stage_q=ys[6:10],
        stage_neg_q=ys[13:17], stage_13=ys[0:13],
        k=[_k_views(np.empty((13, B))) for _ in range(4)],  # k1..k4
        rk=np.empty((13, B)),  # their weighted sum
        y=[np.empty((N_Y, B)) for _ in range(2)],  # the state after a step, alternately
        qq=np.empty(B),
    )  # fmt: skip


def _derivative(
    P: SimpleNamespace, y: np.ndarray, f: np.ndarray, U: np.ndarray, OT: np.ndarray,
    kv: SimpleNamespace,
) -> np.ndarray:  # fmt: skip
    """QuadrotorPlant._rigid: the (13, B) derivative of the rigid-body states at the
    (17, B) state y (its rows 0-2 are not read), written into kv.k. f is U1 / m
    (U[0] * m_inv); the disturbance is in the workspace's d10 (``_plant_step``)."""
    W = P.ws
    y.take(_Y_AB, 0, W.gab, "clip")  # "clip" (the indices are valid): out= unbuffered
    np.multiply(W.ga_18, W.gb_18, out=W.prod)
    sums = np.add(W.sums_a, W.sums_b, out=kv.sums)
    kv.q_dot += W.q_dot_c
    sums *= W.k_scale  # q_dot done
    acc_z = kv.acc_z
    np.subtract(1.0, acc_z, out=acc_z)
    kv.acc *= f
    acc_z -= P.g
    # eq 2: ((I_diff q r - Ipz q OT) + U2 + tau_x) / Ix, and the p, r rows alike
    dom = np.multiply(P.I_diff, W.om_a, out=kv.rates)
    dom *= W.om_b
    dom_ot = np.multiply(P.Ipz_signed, W.om_a, out=W.dom_ot)
    dom_ot *= OT
    dom += dom_ot
    dom += U[1:4]
    kv.vel_q_rates += W.d10  # eq 1's + F_d (done), eq 2's + tau_d
    dom /= P.I
    np.copyto(kv.pos, y[3:6])
    return kv.k


def _stage(W: SimpleNamespace, y: np.ndarray, a: float, kv: SimpleNamespace) -> np.ndarray:
    """The RK4 stage state y + a k into the workspace's stage buffer (17, B);
    positions are not needed (the derivative does not depend on them) and are left
    out."""
    np.multiply(kv.vel_q_rates, a, out=W.stage_lo)  # scratch: rows 0-2 are never read
    np.add(y[3:13], W.stage_lo, out=W.stage_vel_q_rates)
    np.negative(W.stage_q, out=W.stage_neg_q)
    return W.stage


def _plant_step(
    P: SimpleNamespace,
    y: np.ndarray,
    w: np.ndarray,
    cmd: np.ndarray,
    dt: float,
    d: np.ndarray,
    wrench_w: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """QuadrotorPlant.step for each run: (17, B) states (``_with_neg_q``) and (4, B)
    rotor speeds -> the same after dt, command (4, B) and disturbance (6, B) held.
    ``wrench_w`` is ``_wrench(P, w)`` if known (the last step's third return). The
    state returned is one of two workspace buffers, written alternately: it stays
    valid over the next step (its input), not beyond."""
    c = np.minimum(np.maximum(cmd, P.w_lo), P.w_hi)  # clipped to the rotor limits (NaN passes)
    # eq 5, exact: w(t + dt/2), w(t + dt) stacked as (2, 4, B)
    w_bc = c + (w - c) * P.esc_half_full
    w_a = w
    if P.any_ideal:  # ideal ESC: the rotor speeds are the command over the whole step
        w_a, w_bc = np.where(P.ideal, c, w_a), np.where(P.ideal, c, w_bc)
    Ua, OTa = wrench_w if wrench_w is not None and not P.any_ideal else _wrench(P, w_a)
    U_bc, OT_bc = _wrench(P, w_bc)
    Ub, Uc, OTb, OTc = U_bc[0], U_bc[1], OT_bc[0], OT_bc[1]
    W = P.ws
    if d is not W.d_src:  # the disturbance is held over steps: its rows are copied once
        np.copyto(W.d10_acc, d[0:3])
        np.copyto(W.d10_rates, d[3:6])
        W.d_src = d
    f = W.f  # U1 / m of the rotor speeds at t, t + dt/2, t + dt
    np.multiply(Ua[0], P.m_inv, out=f[0])
    np.multiply(U_bc[:, 0], P.m_inv, out=f[1:3])
    h = 0.5 * dt
    kv1, kv2, kv3, kv4 = W.k
    k1 = _derivative(P, y, f[0], Ua, OTa, kv1)
    k2 = _derivative(P, _stage(W, y, h, kv1), f[1], Ub, OTb, kv2)
    k3 = _derivative(P, _stage(W, y, h, kv2), f[1], Ub, OTb, kv3)
    k4 = _derivative(P, _stage(W, y, dt, kv3), f[2], Uc, OTc, kv4)
    # y + dt/6 (k1 + 2 k2 + 2 k3 + k4)
    acc = np.multiply(2.0, k2, out=W.rk)
    np.add(k1, acc, out=acc)
    acc += np.multiply(2.0, k3, out=W.stage_13)
    acc += k4
    acc *= dt / 6.0
    out = W.y[0] if y is not W.y[0] else W.y[1]
    np.add(y[0:13], acc, out=out[0:13])
    q = out[6:10]
    qq = np.multiply(q, q, out=out[13:17])
    n = np.add(qq[0], qq[1], out=W.qq)
    n += qq[2]
    n += qq[3]
    np.sqrt(n, out=n)
    np.divide(1.0, n, out=n)  # renormalise
    q *= n
    np.negative(q, out=out[13:17])
    return out, w_bc[1], (Uc, OTc)


# ------------------------------------------------------------------- disturbances
def _disturbance_params(setups: Sequence[RunSetup]) -> list[tuple]:
    """Per profile of the (shared) profile list: (kind, start (B,), end (B,) or None,
    vector (6, B), 2 pi f (B,), phase (B,)), as Disturbances.__init__ prepares them."""
    lists = [s.scenario.disturbances for s in setups]
    kinds = [tuple(d.kind for d in ds) for ds in lists]
    if len(set(kinds)) != 1:
        raise ValueError("the runs of a batch must have the same disturbance profile kinds")
    if "gauss_markov" in kinds[0]:
        raise ValueError("Gauss-Markov disturbances are not batched: use the scalar path")
    profiles = []
    for i, kind in enumerate(kinds[0]):
        specs = [ds[i] for ds in lists]
        ends = [sp.end_s for sp in specs]
        if any(e is None for e in ends) and not all(e is None for e in ends):
            raise ValueError("the runs of a batch must all have, or all lack, end_s")
        vec = _rows(np.array([(*sp.accel_m_s2, *sp.torque_N_m) for sp in specs], dtype=float).T)
        if kind in ("constant", "step"):
            vec = 1.0 * vec
        profiles.append(
            (
                kind,
                _col([sp.start_s for sp in specs]),
                None if ends[0] is None else _col(ends),
                vec,
                _col([2.0 * math.pi * sp.frequency_hz for sp in specs]),
                _col([sp.phase_rad for sp in specs]),
            )
        )
    return profiles


class _BatchDisturbances:
    """Disturbances.sample(t) of each run: the active profiles added in order. As
    there, a sum of constant/step profiles is kept until t reaches the next start or
    end time of any run (t does not decrease here)."""

    def __init__(self, profiles: list[tuple], B: int) -> None:
        self.profiles, self.B = profiles, B
        piecewise = all(p[0] != "sine" for p in profiles)
        times = [p[1] for p in profiles] + [p[2] for p in profiles if p[2] is not None]
        self._breaks = np.unique(np.concatenate(times)) if piecewise and times else None
        self._valid_until = -math.inf
        self._out = np.zeros((6, B))
        if piecewise and not times:
            self._valid_until = math.inf

    def sample(self, t: float) -> np.ndarray:
        if t < self._valid_until:
            return self._out
        out = _disturbance(self.profiles, t, self.B)
        if self._breaks is not None:
            later = self._breaks[self._breaks > t]
            self._valid_until = float(later[0]) if later.size else math.inf
            self._out = out
        return out


def _disturbance(profiles: list[tuple], t: float, B: int) -> np.ndarray:
    """The sum of the profiles active at t, per run."""
    out = np.zeros((6, B))
    for kind, start, end, vec, two_pi_f, phase in profiles:
        active = t >= start if end is None else (t >= start) & (t < end)
        if not active.any():
            continue
        if kind == "sine":
            v = np.sin(two_pi_f * (t - start) + phase) * vec
        else:
            v = vec
        out = np.where(active, out + v, out)
    return out


# ----------------------------------------------------------------- the controllers
def _observe(y: np.ndarray, w: np.ndarray, spin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """closed_loop.observe: Euler angles (3, B) of the attitude, Omega_T (B,)."""
    qw, qx, qy, qz = y[6], y[7], y[8], y[9]
    phi = _libm(math.atan2, 2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx)
    theta = _libm(math.asin, _clamp(s, -1.0, 1.0))
    psi = _libm(math.atan2, 2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    o = spin * w
    return np.stack([phi, theta, psi]), o[0] + o[1] + o[2] + o[3]


def _trig(euler: np.ndarray, pitch_max: np.ndarray) -> SimpleNamespace:
    """common.trig_of."""
    th = _clamp(euler[1], -pitch_max, pitch_max)
    sc = np.sin(euler), np.cos(euler)
    return SimpleNamespace(
        sphi=sc[0][0], cphi=sc[1][0], sth=sc[0][1], cth=sc[1][1], spsi=sc[0][2], cpsi=sc[1][2],
        tt=_libm(math.tan, th), ict=1.0 / np.cos(th),
    )  # fmt: skip


def _g0_mul(t: SimpleNamespace, v: np.ndarray) -> np.ndarray:
    """common.g0_mul: g0 v (eq 3)."""
    return np.stack([
        v[0] + t.sphi * t.tt * v[1] + t.cphi * t.tt * v[2],
        t.cphi * v[1] - t.sphi * v[2],
        t.sphi * t.ict * v[1] + t.cphi * t.ict * v[2],
    ])  # fmt: skip


def _g0_t_mul(t: SimpleNamespace, v: np.ndarray) -> np.ndarray:
    """common.g0_t_mul: g0^T v (eqs 22, 53)."""
    return np.stack([
        v[0],
        t.sphi * t.tt * v[0] + t.cphi * v[1] + t.sphi * t.ict * v[2],
        t.cphi * t.tt * v[0] - t.sphi * v[1] + t.cphi * t.ict * v[2],
    ])  # fmt: skip


def _g0_inv_mul(t: SimpleNamespace, v: np.ndarray) -> np.ndarray:
    """common.g0_inv_mul: g0^-1 v (eqs 13, 46)."""
    return np.stack([
        v[0] - t.sth * v[2],
        t.cphi * v[1] + t.sphi * t.cth * v[2],
        -t.sphi * v[1] + t.cphi * t.cth * v[2],
    ])  # fmt: skip


def _integrate_clamped(xi: np.ndarray, z: np.ndarray, dt: float, lim: np.ndarray) -> np.ndarray:
    """common.integrate_clamped: xi + z dt, clamped to +-lim (anti-windup)."""
    return _clamp(xi + z * dt, -lim, lim)


def _moments(C, omega, Omega_T, g0t_z, rate_dot, z2) -> np.ndarray:
    """RotationalModel.moments: g1^-1 (-f1 + g0^T z + rate-dot + A2 z2) (eqs 22, 53)."""
    p, q, r = omega
    f1 = np.stack([
        C.cf1 * q * r - C.cf2 * q * Omega_T,
        C.cf3 * p * r + C.cf4 * p * Omega_T,
        C.cf5 * p * q,
    ])  # fmt: skip
    return C.I * (-f1 + g0t_z + rate_dot + C.A2 * z2)


def _translational(C, xi2, x3, x4, t, x3d, dx3d, ddx3d):
    """TranslationalLaw.compute (with _axis_law per axis): -> U1, phi_d, theta_d, z3."""
    z3 = x3d - x3  # eq 25
    v3 = C.L2 * xi2 + dx3d + C.A3 * z3  # eq 28
    z4 = v3 - x4  # eq 32
    dv3 = ddx3d + C.A3 * (dx3d - x4) + C.L2 * z3  # eq 40
    a = z3 + dv3 + C.A4 * z4  # eq 37
    tilt_cos = t.cphi * t.cth
    tilt_cos = np.where(tilt_cos < C.cos_tilt_max, C.cos_tilt_max, tilt_cos)
    U1 = _clamp(C.m * (a[2] + C.g) / tilt_cos, C.thrust_min, C.thrust_max)
    k = C.m / U1
    smax = C.sin_tilt_max
    v41 = k * (t.spsi * a[0] - t.cpsi * a[1])  # = sin(phi_d)
    phi_d = _libm(math.asin, _clamp(v41, -smax, smax))  # eq 39
    v42 = k * (t.cpsi * a[0] + t.spsi * a[1]) / np.cos(phi_d)  # = sin(theta_d)
    theta_d = _libm(math.asin, _clamp(v42, -smax, smax))  # eq 39
    return U1, phi_d, theta_d, z3


def _ibs(C, S, euler, omega, Omega_T, t, x1d, dpsi_d, dt):
    """ibs.py IBSController._rotational -> (U2..U4 (3, B), v1, the new state)."""
    prev = S.has_prev
    dx1d = np.stack([
        np.where(prev, (x1d[0] - S.x1d_prev[0]) / dt, 0.0),
        np.where(prev, (x1d[1] - S.x1d_prev[1]) / dt, 0.0),
        np.full_like(x1d[0], dpsi_d),
    ])  # fmt: skip
    if C.dfilt_any:  # ibs.low_pass where derivative_filter is set (after the first step)
        dx1d = np.where(C.dfilt & prev, dx1d + C.fx * (S.dx1d_f - dx1d), dx1d)
    z1 = np.stack([x1d[0] - euler[0], x1d[1] - euler[1], _wrap_pi(x1d[2] - euler[2])])  # eq 10
    v1 = _g0_inv_mul(t, C.L1 * S.xi1 + dx1d + C.A1 * z1)  # eq 13
    z2 = v1 - omega  # eq 17
    dv1 = np.where(prev, (v1 - S.v1_prev) / dt, 0.0)
    if C.dfilt_any:
        dv1 = np.where(C.dfilt & prev, dv1 + C.fv * (S.dv1_f - dv1), dv1)
    U234 = _moments(C, omega, Omega_T, _g0_t_mul(t, z1), dv1, z2)  # eq 22
    new = SimpleNamespace(
        xi1=_integrate_clamped(S.xi1, z1, dt, C.att_int_max),
        x1d_prev=x1d,
        v1_prev=v1,
        has_prev=np.ones_like(prev),
        dx1d_f=dx1d,
        dv1_f=dv1,
    )
    return U234, v1, new


def _ibs_cf(C, S, euler, omega, Omega_T, t, x1d, dpsi_d, dt):
    """ibs_cf.py IBSCFController._rotational -> (U2..U4, v1f, the new state)."""
    started = S.started
    if C.measured.any() and not started.all():  # filter_start measured: x1, g0 x2, x2
        first = C.measured & ~started
        S = SimpleNamespace(**vars(S))
        S.alpha1 = np.where(first, euler, S.alpha1)
        S.alpha2 = np.where(first, _g0_mul(t, omega), S.alpha2)
        S.v1f = np.where(first, omega, S.v1f)
        started = started | first
    alpha1 = np.where(started, S.alpha1, x1d)  # eq 42: x1f^d = alpha1
    al2 = S.alpha2  # eq 42: x1f^d-dot = alpha2
    z1 = np.stack(
        [alpha1[0] - euler[0], alpha1[1] - euler[1], _wrap_pi(alpha1[2] - euler[2])]
    )  # eq 44
    xi1 = S.xi1
    v1 = _g0_inv_mul(t, C.L1 * xi1 + al2 + C.A1 * z1)  # eq 46
    v1f = np.where(started, S.v1f, v1)
    z2 = v1f - omega  # eq 48
    eps = S.eps
    zbar1 = z1 - eps  # eq 50
    dv = v1 - v1f
    dv1f = C.Gamma * dv  # eq 41: v1f-dot
    U234 = _moments(C, omega, Omega_T, _g0_t_mul(t, zbar1), dv1f, z2)  # eq 53
    # the filters over [t_k, t_k+1) (exact ZOH, filters.py)
    v1f_next = v1 - C.cf_f * dv  # eq 41
    eps_next = C.eps_f * eps + C.eps_g * (_g0_mul(t, dv) - C.L1 * xi1)  # eq 53
    eps_next = np.where(C.eps_on, eps_next, eps)  # eps_compensation off: eps stays 0
    e = np.stack([alpha1[0] - x1d[0], alpha1[1] - x1d[1], _wrap_pi(alpha1[2] - x1d[2])])
    a11, a12, a21, a22 = C.td  # eq 43, per axis
    new = SimpleNamespace(
        xi1=_integrate_clamped(xi1, z1, dt, C.att_int_max),
        alpha1=x1d + a11 * e + a12 * al2,
        alpha2=a21 * e + a22 * al2,
        v1f=v1f_next,
        eps=eps_next,
        started=np.ones_like(started),
    )
    return U234, v1f, new


def _rotor_speeds(C, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mixer.rotor_speeds: (4, B) U -> (4, B) rotor speeds, (B,) saturated."""
    lo, hi, inv, cols = C.sq_lo, C.sq_hi, C.inv, C.inv_cols
    s = cols[0] * U[0] + cols[1] * U[1] + cols[2] * U[2] + cols[3] * U[3]  # a1 U1 + ... + a4 U4
    fits = np.all((C.sq_lo_tol <= s) & (s <= C.sq_hi_tol), axis=0)
    w_fit = np.sqrt(_clamp(s, lo, hi))
    if fits.all():
        return w_fit, ~fits
    rp = inv[:, 1] * U[1] + inv[:, 2] * U[2]
    yw = inv[:, 3] * U[3]
    finite = np.isfinite((rp[0] + rp[1] + rp[2] + rp[3]) + (yw[0] + yw[1] + yw[2] + yw[3]) + U[0])
    # beyond float range: the collective alone (or nothing)
    c_inf = np.where(
        np.isfinite(U[0]), np.sqrt(np.minimum(np.maximum(C.share * U[0], lo), hi)), 0.0
    )
    span = hi - lo
    rp_range = rp.max(axis=0) - rp.min(axis=0)
    rp = np.where(rp_range > span, rp * (span / rp_range), rp)  # 1. roll/pitch alone
    c = C.share * U[0]  # 2. the collective closest to the request
    c = np.minimum(np.maximum(c, lo - rp.min(axis=0)), hi - rp.max(axis=0))
    k = np.ones_like(c)  # 3. the largest yaw fraction in [0, 1]
    for i in range(4):
        r, y = rp[i], yw[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.where(y > 0.0, np.minimum(k, (hi - c - r) / y), k)
            k = np.where(y < 0.0, np.minimum(k, (lo - c - r) / y), k)
    k = np.maximum(k, 0.0)
    w_sat = np.sqrt(np.minimum(np.maximum(c + rp + k * yw, lo), hi))
    w_sat = np.where(finite, w_sat, c_inf)
    return np.where(fits | C.clip, w_fit, w_sat), ~fits  # clip: w_fit is the per-rotor clamp


def _step_controller(C, S, xi2, pos, vel, euler, omega, Omega_T, ref, dt):
    """Cascade.step (and _fallback) of each run: -> U (4, B), x1d (3, B), rotor
    speeds (4, B), saturated (B,), the next state and xi2."""
    t = _trig(euler, C.pitch_max)
    x3d, dx3d, ddx3d = (np.array(v, dtype=float)[:, None] for v in ref[:3])
    U1, phi_d, theta_d, z3 = _translational(C, xi2, pos, vel, t, x3d, dx3d, ddx3d)
    x1d = np.stack([phi_d, theta_d, np.full_like(phi_d, ref.yaw_rad)])
    law = _ibs if C.kind == "ibs" else _ibs_cf
    U234, rates, new = law(C, S, euler, omega, Omega_T, t, x1d, ref.yaw_rate_rad_s, dt)
    ok = np.isfinite(
        U1 + U234[0] + U234[1] + U234[2] + rates[0] + rates[1] + rates[2] + phi_d + theta_d
    )
    U = np.stack([U1, U234[0], U234[1], U234[2]])
    if not ok.all():  # _fallback: hover thrust, level, the state untouched
        hover = np.stack([C.m * C.g, *np.zeros((3, U1.size))])
        U = np.where(ok, U, hover)
        x1d = np.where(ok, x1d, np.stack([0.0 * U1, 0.0 * U1, np.full_like(U1, ref.yaw_rad)]))
        new = SimpleNamespace(**{k: np.where(ok, v, getattr(S, k)) for k, v in vars(new).items()})
    xi2_next = np.where(ok, _integrate_clamped(xi2, z3, dt, C.pos_int_max), xi2)
    w, sat = _rotor_speeds(C, U)
    return U, x1d, w, sat, new, xi2_next


def _initial_controller_state(kind: str, B: int) -> SimpleNamespace:
    z = np.zeros((3, B))
    if kind == "ibs":
        return SimpleNamespace(
            xi1=z, x1d_prev=z, v1_prev=z, has_prev=np.zeros(B, dtype=bool), dx1d_f=z, dv1_f=z
        )
    return SimpleNamespace(xi1=z, alpha1=z, alpha2=z, v1f=z, eps=z, started=np.zeros(B, bool))


# ---------------------------------------------------------------------- the loop
@dataclass
class BatchLog:
    """Per control tick arrays of B runs (the columns of tools/closed_loop.RunLog;
    run axis last). Run b has ``n_rows[b]`` valid rows (fewer if it diverged)."""

    t: np.ndarray  # (N,)
    ref_pos_enu: np.ndarray  # (N, 3)
    ref_vel_enu: np.ndarray
    pos_enu: np.ndarray  # (N, 3, B)
    vel_enu: np.ndarray
    euler_rad: np.ndarray
    omega_flu: np.ndarray
    U_cmd: np.ndarray  # (N, 4, B)
    U_applied: np.ndarray
    x1d_rad: np.ndarray  # (N, 3, B)
    rotor_cmd_rad_s: np.ndarray  # (N, 4, B)
    rotor_saturated: np.ndarray  # (N, B)
    n_rows: np.ndarray  # (B,)
    diverged_at_s: np.ndarray  # (B,), NaN: did not diverge

    def run_log(self, b: int) -> RunLog:
        """Run b as the scalar path's RunLog (only its valid rows)."""
        n = int(self.n_rows[b])
        at = float(self.diverged_at_s[b])
        return RunLog(
            t=self.t[:n].copy(),
            pos_enu=self.pos_enu[:n, :, b].copy(),
            vel_enu=self.vel_enu[:n, :, b].copy(),
            euler_rad=self.euler_rad[:n, :, b].copy(),
            omega_flu=self.omega_flu[:n, :, b].copy(),
            ref_pos_enu=self.ref_pos_enu[:n].copy(),
            ref_vel_enu=self.ref_vel_enu[:n].copy(),
            U_cmd=self.U_cmd[:n, :, b].copy(),
            U_applied=self.U_applied[:n, :, b].copy(),
            x1d_rad=self.x1d_rad[:n, :, b].copy(),
            rotor_cmd_rad_s=self.rotor_cmd_rad_s[:n, :, b].copy(),
            rotor_saturated=self.rotor_saturated[:n, b].copy(),
            diverged=not math.isnan(at),
            diverged_at_s=None if math.isnan(at) else at,
        )


def _shared(setups: Sequence[RunSetup]) -> tuple[ScenarioSpec, float | None]:
    """What the runs of a batch must share; the first run's scenario and rate."""
    first = setups[0]
    sc, rate = first.scenario, first.control_rate_hz or first.scenario.control_rate_hz
    for i, s in enumerate(setups):
        what = None
        if s.latency_compensation:
            raise ValueError(f"run {i}: latency compensation is not batched: use the scalar path")
        if s.controller_params.kind != first.controller_params.kind:
            what = "controller kind"
        elif (s.control_rate_hz or s.scenario.control_rate_hz) != rate:
            what = "control rate"
        elif s.scenario.physics_rate_hz != sc.physics_rate_hz:
            what = "physics rate"
        elif s.scenario.duration_s != sc.duration_s:
            what = "duration"
        elif s.scenario.reference != sc.reference:
            what = "reference"
        if what:
            raise ValueError(f"run {i} of the batch differs from run 0 in its {what}")
    return sc, rate


def run_batched(setups: Sequence[RunSetup]) -> BatchLog:
    """Fly every setup (see the module docstring for what they must share)."""
    if not setups:
        raise ValueError("an empty batch")
    sc, rate = _shared(setups)
    B = len(setups)
    n_sub, dt_phys, dt_ctrl, n_ticks = loop_timing(sc, rate)
    P = _plant_params(setups, dt_phys)
    C = _controller_params(setups, dt_ctrl)
    dist = _BatchDisturbances(_disturbance_params(setups), B)
    traj = make_trajectory(sc.reference)
    x0 = np.array(
        [
            s.x0 if s.x0 is not None else initial_state(_plant(s.vehicle), s.scenario)
            for s in setups
        ],
        dtype=float,
    ).T  # (17, B)
    y, w = _with_neg_q(x0[:13]), x0[13:17].copy()
    imps = [s.impairments for s in setups]
    noisy = [i for i, imp in enumerate(imps) if any(imp.noise_std)]
    noise_rngs = {i: impairment_rng(imps[i].seed, 0) for i in noisy}
    noise_std = _rows(np.array([np.repeat(np.asarray(imp.noise_std, float), 3) for imp in imps]).T)
    delayed = any(imp.latency_steps or imp.jitter_steps for imp in imps)
    if delayed:  # the tick whose command acts at each physics step, and the commands
        # history[tick + 1] (4, B): the rotor speeds commanded at tick; acting (steps, B):
        # the flat index in history of rotor 0's command acting on each run at each step
        # (rotor r's: + r B)
        acting = (np.stack([command_schedule(imp, n_ticks, n_sub) for imp in imps], axis=1) + 1) * (
            4 * B
        )
        acting += np.arange(B)
        rotor_offset = (np.arange(4) * B)[:, None]
        history = np.empty((n_ticks + 1, 4, B))
        history[0] = w  # row 0: tick -1, the start state's rotor speeds
        history_flat = history.reshape(-1)
    S = _initial_controller_state(C.kind, B)
    xi2 = np.zeros((3, B))

    N = n_ticks
    log = BatchLog(
        t=np.empty(N), ref_pos_enu=np.empty((N, 3)), ref_vel_enu=np.empty((N, 3)),
        pos_enu=np.empty((N, 3, B)), vel_enu=np.empty((N, 3, B)), euler_rad=np.empty((N, 3, B)),
        omega_flu=np.empty((N, 3, B)), U_cmd=np.empty((N, 4, B)), U_applied=np.empty((N, 4, B)),
        x1d_rad=np.empty((N, 3, B)), rotor_cmd_rad_s=np.empty((N, 4, B)),
        rotor_saturated=np.zeros((N, B), dtype=bool), n_rows=np.full(B, N, dtype=np.int64),
        diverged_at_s=np.full(B, np.nan),
    )  # fmt: skip
    alive = np.ones(B, dtype=bool)
    noise = np.zeros((12, B))
    with np.errstate(all="ignore"):  # diverging runs overflow; their rows are cut off
        for k in range(n_ticks):
            t = k * dt_ctrl
            euler, Omega_T = _observe(y, w, P.spin)
            pos, vel, omega = y[0:3], y[3:6], y[10:13]
            ref = traj.sample(t)
            if noisy:
                j = k % NOISE_BLOCK_TICKS
                if j == 0:
                    n_block = min(NOISE_BLOCK_TICKS, n_ticks - k)
                    block = np.zeros((n_block, N_NOISE, B))
                    for i in noisy:
                        block[:, :, i] = noise_rngs[i].standard_normal((n_block, N_NOISE))
                    block *= noise_std[None]
                noise = block[j]
                U, x1d, w_cmd, sat, S_next, xi2_next = _step_controller(
                    C, S, xi2, pos + noise[0:3], vel + noise[3:6], euler + noise[6:9],
                    omega + noise[9:12], Omega_T, ref, dt_ctrl,
                )  # fmt: skip
            else:
                U, x1d, w_cmd, sat, S_next, xi2_next = _step_controller(
                    C, S, xi2, pos, vel, euler, omega, Omega_T, ref, dt_ctrl
                )
            S, xi2 = S_next, xi2_next
            log.t[k] = t
            log.ref_pos_enu[k] = ref.pos_enu
            log.ref_vel_enu[k] = ref.vel_enu
            log.pos_enu[k] = pos
            log.vel_enu[k] = vel
            log.euler_rad[k] = euler
            log.omega_flu[k] = omega
            log.U_cmd[k] = U
            wrench_w = _wrench(P, w)  # U of the rotor speeds at t_k (Mixer.forward)
            log.U_applied[k] = wrench_w[0]
            log.x1d_rad[k] = x1d
            log.rotor_cmd_rad_s[k] = w_cmd
            log.rotor_saturated[k] = sat
            e = pos - np.array(ref.pos_enu)[:, None]
            err = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            tilt_cos = np.cos(euler[0]) * np.cos(euler[1])
            bad = ~np.isfinite(err) | (err > DIVERGED_ERROR_M) | ~(tilt_cos >= COS_DIVERGED_TILT)
            new_dead = alive & bad
            if new_dead.any():
                log.n_rows[new_dead] = k + 1
                log.diverged_at_s[new_dead] = t
                alive &= ~new_dead
                if not alive.any():
                    break
            if delayed:
                history[k + 1] = w_cmd
            for j in range(n_sub):
                d = dist.sample(t + j * dt_phys)
                if delayed:
                    cmd = history_flat.take(acting[k * n_sub + j] + rotor_offset)
                else:
                    cmd = w_cmd
                y, w, wrench_w = _plant_step(P, y, w, cmd, dt_phys, d, wrench_w)
    return log


MIN_BATCH = 8  # smaller groups fly on the scalar path: numpy's per-call cost would dominate
BATCHED_KINDS = ("ibs", "ibs_cf")  # the laws written here; any other controller flies scalar


def batch_plan(
    setups: Sequence[RunSetup], batch: bool = True, min_batch: int = MIN_BATCH
) -> list[tuple[str, list[int]]]:
    """How :func:`run_many` flies the setups: ("batched" or "scalar", indices) groups.
    Setups share a batch if they share the controller kind, rates, duration,
    reference and disturbance kinds; Gauss-Markov disturbances, controllers other than
    :data:`BATCHED_KINDS` (through the controller protocol), groups smaller than
    ``min_batch`` and ``batch=False`` go to the scalar path (the same floats), as do
    runs with latency compensation (offboard's LatencyCompensator is scalar code)."""
    if not batch:
        return [("scalar", list(range(len(setups))))]
    groups: dict[tuple, list[int]] = {}
    scalar: list[int] = []
    for i, s in enumerate(setups):
        sc = s.scenario
        if (
            s.latency_compensation
            or any(d.kind == "gauss_markov" for d in sc.disturbances)
            or getattr(s.controller_params, "kind", None) not in BATCHED_KINDS
        ):
            scalar.append(i)
            continue
        key = (
            s.controller_params.kind,
            s.control_rate_hz or sc.control_rate_hz,
            sc.physics_rate_hz,
            sc.duration_s,
            sc.reference,
            tuple((d.kind, d.end_s is None) for d in sc.disturbances),
        )
        groups.setdefault(key, []).append(i)
    plan = []
    for idx in groups.values():
        if len(idx) < min_batch:
            scalar.extend(idx)
        else:
            plan.append(("batched", idx))
    if scalar:
        plan.append(("scalar", sorted(scalar)))
    return plan


def run_many(
    setups: Sequence[RunSetup], batch: bool = True, min_batch: int = MIN_BATCH
) -> list[RunLog]:
    """RunLogs of the setups, in order, flown as :func:`batch_plan` says."""
    logs: list[RunLog | None] = [None] * len(setups)
    for path, idx in batch_plan(setups, batch, min_batch):
        if path == "scalar":
            for i in idx:
                logs[i] = setups[i].run()
            continue
        blog = run_batched([setups[i] for i in idx])
        for b, i in enumerate(idx):
            logs[i] = blog.run_log(b)
    return logs  # type: ignore[return-value]
