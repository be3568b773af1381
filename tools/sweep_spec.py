"""Sweep specs (configs/sweep/*.yaml): what to vary, and each run built from
(spec, run index) alone.

A spec names the scenario, the vehicle and the controllers, and for each
parameter it varies either a ``grid`` (a list of values) or a distribution
(``uniform: [low, high]``, ``normal: [mean, std]``, ``log_uniform: [low, high]``).
The runs are every controller x every grid point x ``samples`` Monte Carlo
draws. Run index r (0 <= r < n_runs) is, with G grid points and S samples:

    controller = r // (G S),  grid point = (r // S) % G,  sample = r % S

(grid points in the order of :data:`PARAMETERS`, the last one fastest).

Sample s's draws depend on the spec's ``seed`` and s only (numpy
``SeedSequence(seed, spawn_key=(s, crc32(name)))`` per parameter, another
stream for the initial-state directions and one for the loop's noise and
jitter), never on the worker, the chunk or the order of execution: every
controller and every grid point meets the same sampled conditions (common
random numbers, so differences between them are not sampling noise).

Loading is strict (quadcore.config): an unknown key, a missing one, a wrong
type or an impossible value is a ConfigError naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from offboard.controllers import controller_class_for, load_controller_params
from quadcore.airframe import Inertia, VehicleParams
from quadcore.config import ConfigError, load_config, resolve_path, spec
from quadcore.rotations import euler_from_quat, quat_from_euler
from quadcore.scenario import ScenarioSpec, load_scenario
from sim_bridge.dynamics.plant import OMEGA, POS, QUAT, VEL, QuadrotorPlant
from tools.closed_loop import LoopImpairments, RunSetup, initial_state, loop_timing


@dataclass(frozen=True)
class ParamSpec:
    """One varied parameter: exactly one of the four keys."""

    grid: tuple[float | None, ...] | None = spec(default=None)
    uniform: tuple[float, ...] | None = spec(length=2, default=None)  # [low, high]
    normal: tuple[float, ...] | None = spec(length=2, default=None)  # [mean, std]
    log_uniform: tuple[float, ...] | None = spec(length=2, default=None)  # [low, high], low > 0

    def validate(self) -> str | None:
        given = [f.name for f in dataclasses.fields(self) if getattr(self, f.name) is not None]
        if len(given) != 1:
            return "give exactly one of grid, uniform, normal, log_uniform"
        if self.grid is not None and not self.grid:
            return "grid must not be empty"
        if self.uniform is not None and not self.uniform[0] <= self.uniform[1]:
            return "uniform needs low <= high"
        if self.normal is not None and self.normal[1] < 0.0:
            return "normal needs std >= 0"
        if self.log_uniform is not None and not 0.0 < self.log_uniform[0] <= self.log_uniform[1]:
            return "log_uniform needs 0 < low <= high"
        return None


# name -> (default, minimum or None, what it is); values below the minimum are clamped
PARAMETERS: dict[str, tuple[float | None, float | None, str]] = {
    "control_rate_hz": (None, None, "controller rate [Hz] (grid only; null: the scenario's)"),
    "esc_gain_1_s": (None, 1e-3, "K_m of eq 5 [1/s] (null: ideal ESC); default: the vehicle's"),
    "latency_ms": (0.0, 0.0, "command latency [ms], rounded to physics steps"),
    "jitter_ms": (0.0, 0.0, "extra delay uniform on 0..jitter [ms], rounded to physics steps"),
    "noise_pos_std_m": (0.0, 0.0, "sensor noise std, position [m]"),
    "noise_vel_std_m_s": (0.0, 0.0, "sensor noise std, velocity [m/s]"),
    "noise_att_std_rad": (0.0, 0.0, "sensor noise std, Euler angles [rad]"),
    "noise_rate_std_rad_s": (0.0, 0.0, "sensor noise std, body rates [rad/s]"),
    "mass_error_rel": (0.0, -0.9, "true mass = nominal x (1 + e)"),
    "inertia_error_rel": (0.0, -0.9, "true Ix, Iy, Iz = nominal x (1 + e)"),
    "disturbance_scale": (1.0, 0.0, "every disturbance vector x this"),
    "disturbance_shift_s": (0.0, None, "every disturbance start and end + this [s]"),
    "init_pos_error_m": (0.0, 0.0, "start position offset, norm [m] (random direction)"),
    "init_vel_error_m_s": (0.0, 0.0, "start velocity offset, norm [m/s]"),
    "init_att_error_rad": (0.0, 0.0, "start Euler angle offset, norm [rad]"),
    "init_rate_error_rad_s": (0.0, 0.0, "start body rate offset, norm [rad/s]"),
}

_INIT_GROUPS = (
    "init_pos_error_m",
    "init_vel_error_m_s",
    "init_att_error_rad",
    "init_rate_error_rad_s",
)


def _parameters_schema() -> type:
    fields = [(name, ParamSpec | None, spec(default=None)) for name in PARAMETERS]
    return dataclasses.make_dataclass("ParametersSpec", fields, frozen=True)


ParametersSpec = _parameters_schema()


@dataclass(frozen=True)
class FailureSpec:
    """A run fails if it diverges (tools/closed_loop.py's test) or, if set, if its
    largest position error after start-up exceeds ``max_err_after_startup_m``."""

    max_err_after_startup_m: float | None = spec(min=0.0, min_exclusive=True, default=None)


@dataclass(frozen=True)
class SummarySpec:
    heatmaps: tuple[tuple[str, ...], ...] = spec(default=())  # pairs of parameter names
    worst: int = spec(min=0, max=100, default=10)  # how many worst runs to list


@dataclass(frozen=True)
class SweepSpec:
    """configs/sweep/*.yaml (docs/sweeps.md)."""

    name: str = spec()
    scenario: str = spec()
    vehicle: str = spec()
    controllers: tuple[str, ...] = spec()
    seed: int = spec(min=0)
    samples: int = spec(min=1, max=10_000_000, default=1)
    duration_s: float | None = spec(min=0.0, min_exclusive=True, default=None)
    chunk_runs: int = spec(min=1, max=100_000, default=100)
    parameters: ParametersSpec = spec(default=ParametersSpec())
    failure: FailureSpec = spec(default=FailureSpec())
    summary: SummarySpec = spec(default=SummarySpec())

    def validate(self) -> str | None:
        if not self.controllers:
            return "controllers must name at least one controller config"
        p = self.parameters
        rate = p.control_rate_hz
        if rate is not None and (rate.grid is None or None in rate.grid):
            return "parameters.control_rate_hz must be a grid of numbers"
        for name, (_d, lo, _what) in PARAMETERS.items():
            ps = getattr(p, name)
            if ps is not None and ps.grid is not None and name != "esc_gain_1_s":
                if None in ps.grid:
                    return f"parameters.{name}: null is only allowed for esc_gain_1_s"
                if lo is not None and min(ps.grid) < lo:
                    return f"parameters.{name}: grid values must be >= {lo}"
        for pair in self.summary.heatmaps:
            if len(pair) != 2 or any(n not in PARAMETERS for n in pair):
                return f"summary.heatmaps: {list(pair)} is not a pair of parameter names"
        return None


@dataclass(frozen=True)
class Sweep:
    """A loaded spec with its configs, everything a worker needs (picklable)."""

    spec: SweepSpec
    spec_path: str
    spec_sha256: str  # of the spec file's bytes and the configs it names
    scenario: ScenarioSpec
    vehicle: VehicleParams
    controllers: tuple[tuple[str, object], ...]  # (name, a controller's Params)

    @property
    def grid_names(self) -> list[str]:
        return [n for n in PARAMETERS if (ps := getattr(self.spec.parameters, n)) and ps.grid]

    @property
    def dist_names(self) -> list[str]:
        p = self.spec.parameters
        return [n for n in PARAMETERS if (ps := getattr(p, n)) is not None and ps.grid is None]

    @property
    def grid_points(self) -> list[dict[str, float | None]]:
        names = self.grid_names
        values = [getattr(self.spec.parameters, n).grid for n in names]
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*values)]

    @property
    def n_grid(self) -> int:
        return math.prod(len(getattr(self.spec.parameters, n).grid) for n in self.grid_names)

    @property
    def n_runs(self) -> int:
        return len(self.controllers) * self.n_grid * self.spec.samples

    @property
    def n_chunks(self) -> int:
        return -(-self.n_runs // self.spec.chunk_runs)

    def chunk_range(self, chunk: int) -> range:
        c = self.spec.chunk_runs
        return range(chunk * c, min((chunk + 1) * c, self.n_runs))

    def decompose(self, run: int) -> tuple[int, int, int]:
        """run index -> (controller, grid point, sample)."""
        if not 0 <= run < self.n_runs:
            raise IndexError(f"run index {run} outside 0..{self.n_runs - 1}")
        S, G = self.spec.samples, self.n_grid
        return run // (G * S), (run // S) % G, run % S


def _stream(seed: int, sample: int, name: str) -> np.random.Generator:
    return np.random.default_rng(
        np.random.SeedSequence(seed, spawn_key=(sample, zlib.crc32(name.encode())))
    )


def sample_values(sweep: Sweep, sample: int) -> dict[str, float]:
    """The distribution parameters' values of sample ``sample`` (clamped to their minimum)."""
    out = {}
    for name in sweep.dist_names:
        ps: ParamSpec = getattr(sweep.spec.parameters, name)
        rng = _stream(sweep.spec.seed, sample, name)
        if ps.uniform is not None:
            v = rng.uniform(*ps.uniform)
        elif ps.normal is not None:
            v = rng.normal(*ps.normal)
        else:
            lo, hi = ps.log_uniform
            v = math.exp(rng.uniform(math.log(lo), math.log(hi)))
        lo = PARAMETERS[name][1]
        out[name] = float(max(v, lo) if lo is not None else v)
    return out


def loop_seed(sweep: Sweep, sample: int) -> int:
    """The seed of the loop's noise and jitter generators for sample ``sample``."""
    ss = np.random.SeedSequence(sweep.spec.seed, spawn_key=(sample, zlib.crc32(b"loop")))
    return int(ss.generate_state(1, np.uint64)[0]) >> 1  # 63 bits: an int64 column


def _unit_vectors(sweep: Sweep, sample: int) -> np.ndarray:
    """Four random directions (position, velocity, attitude, rates) of a sample."""
    v = _stream(sweep.spec.seed, sample, "init_direction").standard_normal((4, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def run_values(sweep: Sweep, run: int) -> dict[str, float | None]:
    """Every parameter's value in run ``run`` (defaults where the spec does not vary it)."""
    _c, g, s = sweep.decompose(run)
    values: dict[str, float | None] = {n: d for n, (d, _lo, _w) in PARAMETERS.items()}
    values["control_rate_hz"] = sweep.scenario.control_rate_hz
    values["esc_gain_1_s"] = sweep.vehicle.esc_gain_1_s
    if sweep.grid_names:
        values.update(sweep.grid_points[g])
    values.update(sample_values(sweep, s))
    return values


def build_run(sweep: Sweep, run: int) -> tuple[RunSetup, dict[str, object]]:
    """Run ``run`` as a RunSetup, and the row of what was used (parameters, the
    derived physics steps and start offsets, the seed)."""
    c, g, s = sweep.decompose(run)
    name, params = sweep.controllers[c]
    v = run_values(sweep, run)
    sc = sweep.scenario
    nominal = sweep.vehicle
    I = nominal.inertia_kg_m2
    ei, em = v["inertia_error_rel"], v["mass_error_rel"]
    true = dataclasses.replace(
        nominal,
        mass_kg=nominal.mass_kg * (1.0 + em),
        inertia_kg_m2=Inertia(I.x * (1.0 + ei), I.y * (1.0 + ei), I.z * (1.0 + ei)),
        esc_gain_1_s=v["esc_gain_1_s"],
    )
    scale, shift = v["disturbance_scale"], v["disturbance_shift_s"]
    if scale != 1.0 or shift != 0.0:
        sc = dataclasses.replace(
            sc,
            disturbances=tuple(
                dataclasses.replace(
                    d,
                    accel_m_s2=tuple(scale * a for a in d.accel_m_s2),
                    torque_N_m=tuple(scale * a for a in d.torque_N_m),
                    start_s=max(d.start_s + shift, 0.0),
                    end_s=None if d.end_s is None else max(d.end_s + shift, 0.0),
                )
                for d in sc.disturbances
            ),
        )
    rate = v["control_rate_hz"]
    loop_timing(sc, rate)  # an impossible rate fails here, before any run
    steps_per_ms = sc.physics_rate_hz * 1e-3
    imp = LoopImpairments(
        latency_steps=round(v["latency_ms"] * steps_per_ms),
        jitter_steps=round(v["jitter_ms"] * steps_per_ms),
        noise_std=(
            v["noise_pos_std_m"], v["noise_vel_std_m_s"],
            v["noise_att_std_rad"], v["noise_rate_std_rad_s"],
        ),
        seed=loop_seed(sweep, s),
    )  # fmt: skip
    row: dict[str, object] = {
        "run": run, "controller": name, "controller_kind": controller_class_for(params).name,
        "grid_point": g, "sample": s, **v,
        "latency_steps": imp.latency_steps, "jitter_steps": imp.jitter_steps,
        "loop_seed": imp.seed,
    }  # fmt: skip
    x0 = None
    if any(getattr(sweep.spec.parameters, n) is not None for n in _INIT_GROUPS):
        x = initial_state(QuadrotorPlant(true), sc)
        dirs = _unit_vectors(sweep, s)
        off = [v[n] * dirs[i] for i, n in enumerate(_INIT_GROUPS)]
        x[POS] = [a + b for a, b in zip(x[POS], off[0], strict=True)]
        x[VEL] = [a + b for a, b in zip(x[VEL], off[1], strict=True)]
        if v["init_att_error_rad"]:
            eul = euler_from_quat(tuple(x[QUAT]))
            x[QUAT] = quat_from_euler(*(a + b for a, b in zip(eul, off[2], strict=True)))
        x[OMEGA] = [a + b for a, b in zip(x[OMEGA], off[3], strict=True)]
        x0 = tuple(float(a) for a in x)
        for i, grp in enumerate(("pos", "vel", "att", "rate")):
            for j, ax in enumerate("xyz"):
                row[f"init_{grp}_offset_{ax}"] = float(off[i][j])
    setup = RunSetup(
        vehicle=true,
        controller_params=params,
        scenario=sc,
        nominal_vehicle=nominal,
        control_rate_hz=rate,
        x0=x0,
        impairments=imp,
    )
    return setup, row


def _digest(spec: SweepSpec, configs: list[Path]) -> str:
    """What the results depend on: the spec without its ``summary`` section (which
    only shapes the report) and the bytes of the configs it names."""
    h = hashlib.sha256()
    ident = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec) if f.name != "summary"}
    h.update(repr(ident).encode())
    for p in configs:
        h.update(str(p.name).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def load_sweep(path: str | Path) -> Sweep:
    """Load and check a spec and the configs it names (ConfigError on any problem)."""
    path = Path(path)
    sp = load_config(path, SweepSpec)
    files = [resolve_path(sp.scenario), resolve_path(sp.vehicle)]
    files += [resolve_path(c) for c in sp.controllers]
    keys = ["scenario", "vehicle"] + [f"controllers[{i}]" for i in range(len(sp.controllers))]
    for key, f in zip(keys, files, strict=True):
        if not f.exists():
            raise ConfigError(f"{path}: key '{key}': no such file {f}")
    scenario = load_scenario(str(files[0]))
    if sp.duration_s is not None:
        scenario = dataclasses.replace(scenario, duration_s=sp.duration_s)
    vehicle = load_config(files[1], VehicleParams)
    controllers = []
    for f in files[2:]:
        controllers.append((f.stem, load_controller_params(str(f))))
    names = [n for n, _ in controllers]
    if len(set(names)) != len(names):
        raise ConfigError(f"{path}: key 'controllers': two controller files share the name")
    sweep = Sweep(
        spec=sp,
        spec_path=str(path),
        spec_sha256=_digest(sp, files),
        scenario=scenario,
        vehicle=vehicle,
        controllers=tuple(controllers),
    )
    rate = sp.parameters.control_rate_hz
    for r in rate.grid if rate is not None else [scenario.control_rate_hz]:
        try:
            loop_timing(scenario, r)
        except ValueError as exc:
            raise ConfigError(f"{path}: key 'parameters.control_rate_hz': {exc}") from None
    return sweep
