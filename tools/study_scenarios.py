"""The study's controllers and its scenarios past the paper (configs/scenario/study/).

The controller list (:data:`CONTROLLERS`) is data: a name -> (config file,
overrides). An override changes one key of the file (dotted for a nested key)
before the strict load, so an ablation is one line; another controller is one
line with its config file.

A study scenario (``configs/scenario/study/*.yaml``, :class:`StudyScenario`)
names a flight (a scenario file of configs/scenario/: reference,
disturbances, start), the nominal vehicle, the controllers, the control
rates and the ESC gains of the true vehicle, and a list of cases: the
conditions the loop adds (sensor noise, latency with or without
compensation, mass and inertia error). Its runs are every controller x rate
x K_m x case (x noise seed, for a case with noise; x start, with
``random_starts``). ``mavlink`` names a case to fly over MAVLink as well
(sim_bridge and offboard in lockstep: tools/sweep_mavlink.py).

Loading is strict (quadcore.config): an unknown name or key is a ConfigError
naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import random
from dataclasses import dataclass
from pathlib import Path

from offboard.controllers.common import ControllerParams
from quadcore.airframe import Inertia, VehicleParams
from quadcore.config import ConfigError, from_mapping, load_config, load_yaml, resolve_path, spec
from quadcore.rotations import quat_from_euler
from quadcore.scenario import ScenarioSpec, load_scenario
from tools.closed_loop import LoopImpairments, RunLog, RunSetup, initial_state, loop_timing

STUDY_DIR = "configs/scenario/study"
DEFAULT_VEHICLE = "configs/vehicle/paper_plus.yaml"

# name -> (config file, overrides of its keys); the study refers to controllers by name
CONTROLLERS: dict[str, tuple[str, dict]] = {
    "ibs": ("configs/controller/ibs.yaml", {}),
    "ibs_filtered": ("configs/controller/ibs_filtered.yaml", {}),
    "ibs_cf": ("configs/controller/ibs_cf.yaml", {}),
    "ibs_cf_robust": ("configs/controller/ibs_cf_robust.yaml", {}),
    "ibs_cf_fast_filters": ("configs/controller/ibs_cf_fast_filters.yaml", {}),
    # ablations: one option or gain changed
    "ibs_cf_no_eps": ("configs/controller/ibs_cf.yaml", {"eps_compensation": False}),
    "ibs_cf_measured_start": ("configs/controller/ibs_cf.yaml", {"filter_start": "measured"}),
    "ibs_clip": ("configs/controller/ibs.yaml", {"mixer_saturation": "clip"}),
    "ibs_cf_clip": ("configs/controller/ibs_cf.yaml", {"mixer_saturation": "clip"}),
    "ibs_a2_8": ("configs/controller/ibs.yaml", {"gains.A2_1_s": [8.0, 8.0, 8.0]}),
}


def load_study_controller(name: str) -> ControllerParams:
    """The controller ``name`` of :data:`CONTROLLERS` (ConfigError if unknown or bad)."""
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown study controller {name!r}; known: {', '.join(CONTROLLERS)}")
    path, overrides = CONTROLLERS[name]
    data = load_yaml(resolve_path(path))
    for key, value in overrides.items():
        *parents, leaf = key.split(".")
        node = data
        for p in parents:
            node = node[p]
        node[leaf] = value
    src = f"{path} (+ {overrides})" if overrides else path
    return from_mapping(data, ControllerParams, source=src)


# ------------------------------------------------------------------- the schema
@dataclass(frozen=True)
class NoiseStd:
    """Sensor noise standard deviations (tools/closed_loop.py LoopImpairments)."""

    position_m: float = spec(min=0.0, default=0.0)
    velocity_m_s: float = spec(min=0.0, default=0.0)
    attitude_rad: float = spec(min=0.0, default=0.0)
    rate_rad_s: float = spec(min=0.0, default=0.0)

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.position_m, self.velocity_m_s, self.attitude_rad, self.rate_rad_s)


@dataclass(frozen=True)
class CaseSpec:
    """The conditions of one case, on top of the flight."""

    name: str = spec()
    noise: NoiseStd = spec(default=NoiseStd())
    latency_ms: float = spec(min=0.0, max=500.0, default=0.0)  # rounded to physics steps
    latency_compensation: bool = spec(default=False)  # offboard's LatencyCompensator
    mass_error_rel: float = spec(min=-0.9, max=2.0, default=0.0)  # true = nominal x (1 + e)
    inertia_error_rel: float = spec(min=-0.9, max=2.0, default=0.0)  # Ix, Iy, Iz alike

    def validate(self) -> str | None:
        if self.latency_compensation and self.latency_ms == 0.0:
            return "latency_compensation needs latency_ms > 0"
        return None


@dataclass(frozen=True)
class MavlinkSpec:
    """A case also flown over MAVLink (lockstep), by these controllers."""

    case: str = spec()
    controllers: tuple[str, ...] = spec()
    rate_hz: float | None = spec(min=1.0, default=None)  # default: the first of rates_hz


@dataclass(frozen=True)
class StudyScenario:
    """configs/scenario/study/*.yaml (module docstring)."""

    title: str = spec()
    flight: str = spec()  # a ScenarioSpec file
    controllers: tuple[str, ...] = spec()  # names of CONTROLLERS
    vehicle: str = spec(default=DEFAULT_VEHICLE)  # the nominal (and, without error, true) one
    rates_hz: tuple[float, ...] = spec(default=())  # default: the flight's
    esc_gains_1_s: tuple[float | None, ...] = spec(min=0.0, min_exclusive=True, default=())
    cases: tuple[CaseSpec, ...] = spec(default=(CaseSpec(name="nominal"),))
    seeds: tuple[int, ...] = spec(min=0, default=(0,))  # noise seeds (cases with noise)
    random_starts: int = spec(min=0, max=10_000, default=0)  # seeded large-error starts
    duration_s: float | None = spec(min=0.0, min_exclusive=True, default=None)
    mavlink: MavlinkSpec | None = spec(default=None)

    def validate(self) -> str | None:
        unknown = [c for c in self.controllers if c not in CONTROLLERS]
        if unknown:
            return f"controllers: unknown {unknown[0]!r} (known: {', '.join(CONTROLLERS)})"
        names = [c.name for c in self.cases]
        if len(set(names)) != len(names):
            return "cases: two cases share a name"
        if not self.cases or not self.controllers:
            return "a study scenario needs at least one case and one controller"
        if self.mavlink is not None:
            if self.mavlink.case not in names:
                return f"mavlink.case: no case named {self.mavlink.case!r}"
            bad = [c for c in self.mavlink.controllers if c not in self.controllers]
            if bad:
                return f"mavlink.controllers: {bad[0]!r} is not one of this scenario's controllers"
        return None


@dataclass(frozen=True)
class LoadedStudy:
    """A study scenario with its files loaded."""

    name: str  # the file's stem
    path: str
    spec: StudyScenario
    flight: ScenarioSpec
    vehicle: VehicleParams
    controllers: dict[str, ControllerParams]

    @property
    def rates_hz(self) -> tuple[float, ...]:
        return self.spec.rates_hz or (self.flight.control_rate_hz,)

    @property
    def esc_gains(self) -> tuple[float | None, ...]:
        return self.spec.esc_gains_1_s or (self.vehicle.esc_gain_1_s,)


def load_study(path: str | Path) -> LoadedStudy:
    path = Path(path)
    sp = load_config(path, StudyScenario)
    for key, f in (("flight", sp.flight), ("vehicle", sp.vehicle)):
        if not resolve_path(f).exists():
            raise ConfigError(f"{path}: key '{key}': no such file {f}")
    flight = load_scenario(str(resolve_path(sp.flight)))
    if sp.duration_s is not None:
        flight = dataclasses.replace(flight, duration_s=sp.duration_s)
    vehicle = load_config(resolve_path(sp.vehicle), VehicleParams)
    for r in sp.rates_hz:
        try:
            loop_timing(flight, r)
        except ValueError as exc:
            raise ConfigError(f"{path}: key 'rates_hz': {exc}") from None
    ctrls = {c: load_study_controller(c) for c in sp.controllers}
    return LoadedStudy(path.stem, str(path), sp, flight, vehicle, ctrls)


def study_files(folder: str | Path = STUDY_DIR) -> list[Path]:
    return sorted(resolve_path(folder).glob("*.yaml"))


# --------------------------------------------------------------------- the runs
def true_vehicle(nominal: VehicleParams, case: CaseSpec, esc_gain_1_s) -> VehicleParams:
    I = nominal.inertia_kg_m2
    e = case.inertia_error_rel
    return dataclasses.replace(
        nominal,
        mass_kg=nominal.mass_kg * (1.0 + case.mass_error_rel),
        inertia_kg_m2=Inertia(I.x * (1.0 + e), I.y * (1.0 + e), I.z * (1.0 + e)),
        esc_gain_1_s=esc_gain_1_s,
    )


# a random start's offsets: uniform in +-span on each axis (position, velocity, Euler angles, rates)
RANDOM_START_SPAN = {"position_m": 1.0, "velocity_m_s": 0.5, "attitude_rad": 0.3, "rate_rad_s": 1.0}


def random_start(vehicle: VehicleParams, flight: ScenarioSpec, seed: int) -> tuple[float, ...]:
    """A seeded large-error start: the flight's start offset uniformly within
    :data:`RANDOM_START_SPAN` on every axis."""
    from sim_bridge.dynamics.plant import QuadrotorPlant

    rng = random.Random(seed)
    sp = RANDOM_START_SPAN

    def u(span: float) -> float:
        return rng.uniform(-span, span)

    x0 = initial_state(QuadrotorPlant(vehicle), flight)
    x0[0:3] = [x0[i] + u(sp["position_m"]) for i in range(3)]
    x0[3:6] = [u(sp["velocity_m_s"]) for _ in range(3)]
    x0[6:10] = quat_from_euler(*(u(sp["attitude_rad"]) for _ in range(3)))
    x0[10:13] = [u(sp["rate_rad_s"]) for _ in range(3)]
    return tuple(x0)


def study_runs(st: LoadedStudy) -> list[tuple[RunSetup, dict]]:
    """Every run of the study scenario: (setup, row of what it is)."""
    sp = st.spec
    steps_per_ms = st.flight.physics_rate_hz * 1e-3
    out = []
    for c in sp.controllers:
        for rate in st.rates_hz:
            for km in st.esc_gains:
                for case in sp.cases:
                    noisy = any(case.noise.as_tuple())
                    for seed in sp.seeds if noisy else sp.seeds[:1]:
                        imp = LoopImpairments(
                            latency_steps=round(case.latency_ms * steps_per_ms),
                            noise_std=case.noise.as_tuple(),
                            seed=seed,
                        )
                        true = true_vehicle(st.vehicle, case, km)
                        starts = range(1, sp.random_starts + 1) if sp.random_starts else [None]
                        for start in starts:
                            x0 = None if start is None else random_start(true, st.flight, start)
                            setup = RunSetup(
                                true, st.controllers[c], st.flight, nominal_vehicle=st.vehicle,
                                control_rate_hz=rate, x0=x0, impairments=imp,
                                latency_compensation=case.latency_compensation,
                            )  # fmt: skip
                            row = {
                                "scenario": st.name, "controller": c, "rate_hz": rate,
                                "esc_gain_1_s": km, "case": case.name, "seed": seed,
                                "start": start, "latency_steps": imp.latency_steps,
                                "latency_compensation": case.latency_compensation,
                            }  # fmt: skip
                            out.append((setup, row))
    return out


def run_metrics(log: RunLog, setup: RunSetup) -> dict:
    """The study's metrics of one run (picklable, for tools/study_runs.fly_many)."""
    from tools.study_metrics import metrics

    return metrics(log, setup.scenario)
