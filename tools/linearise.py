"""The closed loop over one control period as a discrete-time map, and its Jacobian.

One period k of tools/closed_loop.py (the loop the study flies) is

    z_{k+1} = F(z_k, k):  the controller steps once on the state sampled at t_k
    (its internal states are part of z), its rotor speed command is held over
    [t_k, t_k+1) (ZOH) and the plant takes n_sub RK4 steps of the physics rate,
    with the disturbances of the scenario sampled at each physics step.

With a pure command delay of L physics steps (L = q n_sub + r, 0 <= r < n_sub),
the command computed at tick k acts from physics step k n_sub + L on, as
LoopImpairments.latency_steps does: over period k the first r physics steps
take the command of tick k - q - 1 and the rest that of tick k - q. The q (or
q + 1) commands in flight are states of the map (4 rotor speeds each).

State layout of z (:class:`Layout`): the plant's position, velocity, Euler
angles (Z-Y-X; the plant's quaternion is rebuilt from them, so the attitude
has 3 coordinates and no unit-norm direction), body rates, rotor speeds (16),
then the controller's internal states (its ``state`` tuple flattened, then
the translational integral xi2), then the commands in flight, newest first.

Jacobians are central differences of the exact map: the controller object's
own ``step`` and QuadrotorPlant's own ``step``, nothing re-derived. The
Jacobian is assembled from two parts (the chain rule, no approximation):
the controller's (command and next internal state as functions of the plant
state and internal state) and the plant's over one period (next plant state
as a function of the plant state and the two commands acting in it), so that
every latency L of one operating point costs one controller Jacobian and one
plant Jacobian per r. :func:`full_jacobian` differentiates F directly (the
test that the assembly is right).

Operating points: the hover equilibrium (the hover reference, exact), and
points of a flown trajectory (a helix point: the loop's state at tick k of a
nominal run, linearised with the reference frozen at t_k: the frozen-time
linearisation, meaningful because the helix moves slowly, 0.5 rad/s, against
modes of 2-60 rad/s). At a trajectory point, the commands in flight are taken
equal to the point's command (they differ by the command's change over the
delay, well below the perturbation scale that matters here).

A controller is linearised through two attributes: ``state``, a NamedTuple
of floats and tuples of floats replaced at each step (common.Cascade's
contract), and, if present, ``translational.xi2``. A plug-in controller that
keeps both can be mapped with no change here.
"""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from offboard.controllers import make_controller
from offboard.controllers.common import ControllerParams
from offboard.reference import make_trajectory
from quadcore.airframe import VehicleParams
from quadcore.rotations import euler_from_quat, quat_from_euler
from quadcore.scenario import ScenarioSpec
from sim_bridge.disturbances import Disturbances
from sim_bridge.dynamics.plant import QuadrotorPlant
from tools.closed_loop import initial_state, loop_timing, observe

N_PLANT = 16  # position, velocity, Euler angles, body rates, rotor speeds
N_CMD = 4  # rotor speed commands per command in flight
PLANT_GROUPS = (("position", 0, 3), ("velocity", 3, 6), ("attitude", 6, 9), ("rate", 9, 12),
                ("rotor", 12, 16))  # fmt: skip


# ------------------------------------------------------------- controller states
def _flatten(v) -> list[float]:
    if v is None:
        raise ValueError("the controller has not stepped yet: its state holds None")
    if isinstance(v, tuple):
        out: list[float] = []
        for item in v:
            out.extend(_flatten(item))
        return out
    return [float(v)]


def _unflatten(template, values: Sequence[float], i: int = 0):
    """-> (a value shaped like template, the next index)."""
    if isinstance(template, tuple):
        items = []
        for item in template:
            val, i = _unflatten(item, values, i)
            items.append(val)
        if hasattr(template, "_fields"):  # a NamedTuple
            return type(template)(*items), i
        return tuple(items), i
    return float(values[i]), i + 1


def controller_state(ctrl) -> list[float]:
    """The controller's internal states as numbers: ``state`` flattened, then xi2."""
    out = _flatten(ctrl.state)
    tr = getattr(ctrl, "translational", None)
    if tr is not None:
        out.extend(tr.xi2)
    return out


def set_controller_state(ctrl, template, values: Sequence[float]) -> None:
    """Inverse of :func:`controller_state`; ``template`` is a ``state`` of that shape."""
    state, i = _unflatten(template, values)
    ctrl.state = state
    tr = getattr(ctrl, "translational", None)
    if tr is not None:
        tr.xi2 = (float(values[i]), float(values[i + 1]), float(values[i + 2]))


def state_groups(template) -> list[tuple[str, int]]:
    """(name, size) of each internal state group (for labelling modes)."""
    groups = []
    names = getattr(template, "_fields", None) or [f"s{i}" for i in range(len(template))]
    for name, item in zip(names, template, strict=True):
        groups.append((name, len(_flatten(item))))
    return groups


# --------------------------------------------------------------------- the map
@dataclass(frozen=True)
class Layout:
    """Where each part of z lives: plant 0..16, controller 16..16+n_ctrl, commands."""

    n_ctrl: int
    n_in_flight: int

    @property
    def n(self) -> int:
        return N_PLANT + self.n_ctrl + N_CMD * self.n_in_flight


def delay_split(latency_steps: int, n_sub: int) -> tuple[int, int, int]:
    """L physics steps -> (q, r, commands in flight): L = q n_sub + r."""
    q, r = divmod(latency_steps, n_sub)
    return q, r, q + (1 if r else 0)


def plant_to_z(x: Sequence[float]) -> list[float]:
    """17 plant states (quaternion) -> 16 (Euler angles)."""
    return [*x[0:6], *euler_from_quat(tuple(x[6:10])), *x[10:17]]


def z_to_plant(z: Sequence[float]) -> list[float]:
    return [*z[0:6], *quat_from_euler(z[6], z[7], z[8]), *z[9:16]]


class PeriodMap:
    """F(z, k) of one closed-loop period (module docstring) for one configuration:
    the true vehicle (the plant), the controller on the nominal vehicle, the
    scenario's reference and disturbances, the control rate."""

    def __init__(
        self,
        vehicle: VehicleParams,
        params: ControllerParams,
        scenario: ScenarioSpec,
        *,
        nominal_vehicle: VehicleParams | None = None,
        control_rate_hz: float | None = None,
    ) -> None:
        if any(d.kind == "gauss_markov" for d in scenario.disturbances):
            raise ValueError("a Gauss-Markov disturbance is random: the period map needs a map")
        self.vehicle = vehicle
        self.params = params
        self.scenario = scenario
        self.nominal = nominal_vehicle or vehicle
        self.n_sub, self.dt_phys, self.dt_ctrl, self.n_ticks = loop_timing(
            scenario, control_rate_hz
        )
        self.rate_hz = 1.0 / self.dt_ctrl
        self.ctrl = make_controller(self.nominal, params)
        self.traj = make_trajectory(scenario.reference)
        self._plants: dict[float | None, QuadrotorPlant] = {}
        self.plant = self.plant_for(vehicle.esc_gain_1_s)

    def plant_for(self, esc_gain_1_s: float | None) -> QuadrotorPlant:
        """The true vehicle's plant with another K_m (the ESC is the map's parameter)."""
        p = self._plants.get(esc_gain_1_s)
        if p is None:
            p = QuadrotorPlant(dataclasses.replace(self.vehicle, esc_gain_1_s=esc_gain_1_s))
            self._plants[esc_gain_1_s] = p
        return p

    def _dist(self) -> Disturbances:
        return Disturbances(self.scenario.disturbances, random.Random(self.scenario.seed))

    # ---------------------------------------------------------------- the parts
    def controller_part(
        self, xp: Sequence[float], cs: Sequence[float], k: int, template
    ) -> tuple[list[float], list[float]]:
        """The controller at tick k: (plant z, internal states) -> (rotor command,
        next internal states)."""
        ctrl = self.ctrl
        set_controller_state(ctrl, template, cs)
        x = z_to_plant(xp)
        out = ctrl.step(observe(x, self.plant), self.traj.sample(k * self.dt_ctrl), self.dt_ctrl)
        return list(out.rotor_speeds_rad_s), controller_state(ctrl)

    def plant_part(
        self,
        xp: Sequence[float],
        cmd_old: Sequence[float],
        cmd_new: Sequence[float],
        r: int,
        k: int,
        plant: QuadrotorPlant,
        dist: Disturbances | None = None,
    ) -> list[float]:
        """The plant over period k: cmd_old for the first r physics steps, cmd_new after."""
        x = z_to_plant(xp)
        dist = dist or self._dist()
        t = k * self.dt_ctrl
        for j in range(self.n_sub):
            x = plant.step(
                x, cmd_old if j < r else cmd_new, self.dt_phys, dist.sample(t + j * self.dt_phys)
            )
        return plant_to_z(x)

    def step(
        self, z: Sequence[float], k: int, template, latency_steps: int = 0,
        plant: QuadrotorPlant | None = None,
    ) -> list[float]:  # fmt: skip
        """F(z, k): one whole period (:class:`Layout` order)."""
        q, r, n_fl = delay_split(latency_steps, self.n_sub)
        n_ctrl = len(z) - N_PLANT - N_CMD * n_fl
        xp, cs = z[:N_PLANT], z[N_PLANT : N_PLANT + n_ctrl]
        flight = [list(z[N_PLANT + n_ctrl + N_CMD * i : N_PLANT + n_ctrl + N_CMD * (i + 1)])
                  for i in range(n_fl)]  # fmt: skip
        cmd, cs_next = self.controller_part(xp, cs, k, template)
        cmd_new = cmd if q == 0 else flight[q - 1]
        cmd_old = flight[q] if r else cmd_new
        xp_next = self.plant_part(xp, cmd_old, cmd_new, r, k, plant or self.plant)
        flight_next = ([cmd] + flight[:-1]) if n_fl else []
        return [*xp_next, *cs_next, *(c for f in flight_next for c in f)]


# -------------------------------------------------------------- operating points
@dataclass(frozen=True)
class OperatingPoint:
    """A point to linearise about: tick k (time t_s), the plant (z order), the
    controller's internal states and their template, and the command it gives."""

    label: str
    k: int
    t_s: float
    xp: tuple[float, ...]
    cs: tuple[float, ...]
    template: object
    cmd: tuple[float, ...]


def fly_to(
    pm: PeriodMap,
    ticks: Sequence[int],
    esc_gain_1_s: float | None = None,
    x0: Sequence[float] | None = None,
) -> list[OperatingPoint]:
    """Fly the map's scenario from its start (no latency: tools/closed_loop.py's
    loop, float for float) and take the operating point at each tick in ``ticks``
    (k >= 1: the controller's state must exist); ``esc_gain_1_s`` replaces the
    vehicle's K_m (default: the vehicle's)."""
    plant = pm.plant if esc_gain_1_s is None else pm.plant_for(esc_gain_1_s)
    ctrl = pm.ctrl
    ctrl.reset()
    x = list(x0) if x0 is not None else initial_state(plant, pm.scenario)
    dist = pm._dist()
    want = set(ticks)
    if min(want) < 1:
        raise ValueError("operating points start at tick 1 (the controller's state exists)")
    out = []
    for k in range(max(want) + 1):
        t = k * pm.dt_ctrl
        template, cs = ctrl.state, None
        if k in want:
            cs = controller_state(ctrl)
        o = ctrl.step(observe(x, plant), pm.traj.sample(t), pm.dt_ctrl)
        if cs is not None:
            op = OperatingPoint(f"t = {t:g} s", k, t, tuple(plant_to_z(x)), tuple(cs), template,
                                tuple(o.rotor_speeds_rad_s))  # fmt: skip
            out.append(op)
        w = o.rotor_speeds_rad_s
        for j in range(pm.n_sub):
            x = plant.step(x, w, pm.dt_phys, dist.sample(t + j * pm.dt_phys))
    return out


# ------------------------------------------------------------------- Jacobians
def _steps(z: Sequence[float], rel: float = 1e-6) -> np.ndarray:
    return rel * np.maximum(1.0, np.abs(np.asarray(z, dtype=float)))


def jacobian(fn, z0: Sequence[float], rel: float = 1e-6) -> np.ndarray:
    """Central differences of fn (R^n -> R^m) at z0."""
    z0 = np.asarray(z0, dtype=float)
    h = _steps(z0, rel)
    cols = []
    for i in range(z0.size):
        zp, zm = z0.copy(), z0.copy()
        zp[i] += h[i]
        zm[i] -= h[i]
        cols.append(
            (np.asarray(fn(zp), dtype=float) - np.asarray(fn(zm), dtype=float)) / (2 * h[i])
        )
    return np.stack(cols, axis=1)


@dataclass
class ControllerJacobian:
    """d(command, next internal states) / d(plant z, internal states) at a point."""

    Cx: np.ndarray  # (4, 16)
    Cs: np.ndarray  # (4, n_ctrl)
    Sx: np.ndarray  # (n_ctrl, 16)
    Ss: np.ndarray  # (n_ctrl, n_ctrl)


@dataclass
class PlantJacobian:
    """d(next plant z) / d(plant z, command old, command new) over one period."""

    Phi: np.ndarray  # (16, 16)
    G_old: np.ndarray  # (16, 4)
    G_new: np.ndarray  # (16, 4)


def controller_jacobian(pm: PeriodMap, op: OperatingPoint) -> ControllerJacobian:

    def fn(v):
        cmd, cs = pm.controller_part(v[:N_PLANT], v[N_PLANT:], op.k, op.template)
        return [*cmd, *cs]

    J = jacobian(fn, [*op.xp, *op.cs])
    return ControllerJacobian(J[:4, :N_PLANT], J[:4, N_PLANT:], J[4:, :N_PLANT], J[4:, N_PLANT:])


def plant_jacobian(
    pm: PeriodMap, op: OperatingPoint, r: int, plant: QuadrotorPlant
) -> PlantJacobian:
    """The plant over one period with the split r, by differencing the period
    (what :class:`PlantSteps` composes from its physics steps)."""

    def fn(v):
        return pm.plant_part(
            v[:N_PLANT], v[N_PLANT : N_PLANT + 4], v[N_PLANT + 4 :], r, op.k, plant
        )

    J = jacobian(fn, [*op.xp, *op.cmd, *op.cmd])
    return PlantJacobian(J[:, :N_PLANT], J[:, N_PLANT : N_PLANT + 4], J[:, N_PLANT + 4 :])


class PlantSteps:
    """The Jacobians of the n_sub physics steps of one period along the operating
    point's trajectory (the command op.cmd held), so that the period's Jacobian
    for every split r is their product (the chain rule):

        Phi = A_n-1 ... A_0,  G_old = sum_{j<r} A_n-1 ... A_j+1 B_j,
        G_new = sum_{j>=r} A_n-1 ... A_j+1 B_j.
    """

    def __init__(self, pm: PeriodMap, op: OperatingPoint, plant: QuadrotorPlant) -> None:
        dist = pm._dist()
        t = op.k * pm.dt_ctrl
        xz = list(op.xp)
        cmd = list(op.cmd)
        self.A, self.B = [], []
        for j in range(pm.n_sub):
            d = dist.sample(t + j * pm.dt_phys)

            def fn(v, d=d):
                x = plant.step(z_to_plant(v[:N_PLANT]), v[N_PLANT:], pm.dt_phys, d)
                return plant_to_z(x)

            J = jacobian(fn, [*xz, *cmd])
            self.A.append(J[:, :N_PLANT])
            self.B.append(J[:, N_PLANT:])
            xz = plant_to_z(plant.step(z_to_plant(xz), cmd, pm.dt_phys, d))
        n = len(self.A)
        # suffix products P_j = A_n-1 ... A_j+1 (P_n-1 = I)
        self._suffix = [np.eye(N_PLANT)] * n
        acc = np.eye(N_PLANT)
        for j in range(n - 1, -1, -1):
            self._suffix[j] = acc
            acc = acc @ self.A[j]
        self.Phi = acc
        self._terms = [self._suffix[j] @ self.B[j] for j in range(n)]

    def period(self, r: int) -> PlantJacobian:
        z = np.zeros((N_PLANT, N_CMD))
        old = sum(self._terms[:r], z)
        new = sum(self._terms[r:], z)
        return PlantJacobian(self.Phi, old, new)


def assemble(cj: ControllerJacobian, pj: PlantJacobian, q: int, r: int) -> np.ndarray:
    """dF/dz for a delay L = q n_sub + r (``pj`` taken with that r), :class:`Layout` order."""
    n_c = cj.Ss.shape[0]
    n_fl = q + (1 if r else 0)
    n = N_PLANT + n_c + N_CMD * n_fl
    A = np.zeros((n, n))
    P, C = slice(0, N_PLANT), slice(N_PLANT, N_PLANT + n_c)

    def slot(i: int) -> slice:  # command in flight i: the command of tick k - 1 - i
        a = N_PLANT + n_c + N_CMD * i
        return slice(a, a + N_CMD)

    # the fresh command c_k = Cx xp + Cs cs
    cmd_rows = np.zeros((N_CMD, n))
    cmd_rows[:, P], cmd_rows[:, C] = cj.Cx, cj.Cs
    A[P, P] = pj.Phi
    if q == 0:
        A[P] += pj.G_new @ cmd_rows  # acts within this period
    else:
        A[P, slot(q - 1)] += pj.G_new  # c_{k-q}
    if r:
        A[P, slot(q)] += pj.G_old  # c_{k-q-1}, the first r physics steps
    A[C, P], A[C, C] = cj.Sx, cj.Ss
    if n_fl:
        A[slot(0)] = cmd_rows
        for i in range(1, n_fl):
            A[slot(i), slot(i - 1)] = np.eye(N_CMD)
    return A


def full_jacobian(pm: PeriodMap, op: OperatingPoint, latency_steps: int,
                  plant: QuadrotorPlant | None = None) -> np.ndarray:  # fmt: skip
    """dF/dz by differencing the whole period map (what :func:`assemble` must equal)."""
    _q, _r, n_fl = delay_split(latency_steps, pm.n_sub)
    z0 = [*op.xp, *op.cs, *(list(op.cmd) * n_fl)]
    return jacobian(lambda z: pm.step(z, op.k, op.template, latency_steps, plant), z0)


# ------------------------------------------------------------------------ modes
@dataclass(frozen=True)
class Mode:
    """One eigenvalue z of the period map as a continuous-time mode s = ln(z) / T."""

    z_abs: float
    growth_1_s: float  # Re s = ln|z| / T: > 0 grows
    freq_hz: float  # |Im s| / (2 pi)
    damping: float  # -Re s / |s| (1: real, decaying; < 0: growing)
    states: str  # the state groups that carry most of its eigenvector


def modes(A: np.ndarray, dt: float, labels: Sequence[str], n: int | None = None) -> list[Mode]:
    """The eigenvalues of A, slowest first (largest growth), one per complex pair;
    eigenvalues |z| < 1e-9 (deadbeat states) are left out."""
    vals, vecs = np.linalg.eig(A)
    out = []
    seen = set()
    order = np.argsort(-np.abs(vals))
    for i in order:
        z = complex(vals[i])
        if abs(z) < 1e-9:
            continue
        key = (round(abs(z), 10), round(abs(z.imag), 10))
        if z.imag < 0 and key in seen:
            continue
        seen.add(key)
        s = complex(math.log(abs(z)), math.atan2(z.imag, z.real)) / dt
        mag = abs(s)
        v = np.abs(vecs[:, i]) ** 2
        share: dict[str, float] = {}
        for lab, e in zip(labels, v, strict=True):
            share[lab] = share.get(lab, 0.0) + float(e)
        tot = sum(share.values()) or 1.0
        top = sorted(share.items(), key=lambda kv: -kv[1])[:2]
        out.append(Mode(abs(z), s.real, abs(s.imag) / (2 * math.pi),
                        -s.real / mag if mag else 1.0,
                        ", ".join(f"{k} {100 * e / tot:.0f} %" for k, e in top)))  # fmt: skip
        if n is not None and len(out) >= n:
            break
    return out


def state_labels(op: OperatingPoint, n_fl: int) -> list[str]:
    """A label per state of z (plant group, controller state name, xi2, command)."""
    labels = []
    for name, a, b in PLANT_GROUPS:
        labels += [name] * (b - a)
    for name, size in state_groups(op.template):
        labels += [f"ctrl {name}"] * size
    labels += ["ctrl xi2"] * (len(op.cs) - sum(s for _n, s in state_groups(op.template)))
    labels += ["command in flight"] * (N_CMD * n_fl)
    return labels


def spectral_radius(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A))))
