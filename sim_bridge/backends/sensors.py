"""What the vehicle's sensors measure, for the simulator backends (pure).

Input: a :class:`sim_bridge.vehicle.Snapshot` (world NED, body FRD). Output:
samples whose names carry frame and unit. Models:

- accelerometer: specific force f_frd = R^T (a - g) (level at rest: (0, 0, -g));
  Vehicle.snapshot() takes a from the plant's velocity over the last physics step;
- gyroscope: body rates omega_frd;
- magnetometer: the World Magnetic Model (WMM2025, NOAA/BGS, evaluated by the
  pygeomag package) at the home position and date, m_frd = R(q_ned_frd)^T m_ned,
  in gauss (the unit of HIL_SENSOR xmag and of PX4's sensor_mag);
- barometer: the ICAO standard atmosphere (troposphere) at the AMSL altitude
  home_alt_m - z_ned: T = T0 - L h, p = p0 (T / T0)^(g0 / (R L));
- GPS: lat/lon by the flat-earth projection the MAVLink persona uses
  (TelemetryBuilder.latlon_e7), AMSL altitude, NED velocity.

Noise (``noise.enabled``, seeded): the MAVLink persona's StateNoise on position,
velocity, attitude and rates (so the gyro and the GPS carry the noise its published
state has), plus accelerometer, magnetometer and barometer white noise and
constant accelerometer / gyro biases (``noise.*``).
"""

from __future__ import annotations

import random
from functools import lru_cache
from typing import NamedTuple

from quadcore.rotations import quat_conj, quat_rotate
from sim_bridge.config import NoiseSpec
from sim_bridge.link.server import StateNoise
from sim_bridge.link.telemetry import TelemetryBuilder
from sim_bridge.vehicle import Snapshot

Vec3 = tuple[float, float, float]

# ICAO standard atmosphere, troposphere (ISO 2533)
ISA_P0_PA = 101325.0
ISA_T0_K = 288.15
ISA_LAPSE_K_M = 0.0065
ISA_G0_M_S2 = 9.80665
ISA_R_J_KG_K = 287.05287  # specific gas constant of dry air
ISA_EXPONENT = ISA_G0_M_S2 / (ISA_R_J_KG_K * ISA_LAPSE_K_M)  # 5.25588
KELVIN_0_C = 273.15
NT_PER_GAUSS = 1.0e5
WMM_COEFFICIENTS = "wmm/WMM_2025.COF"  # shipped with pygeomag; valid 2025.0-2030.0


def isa_temperature_k(alt_amsl_m: float) -> float:
    return ISA_T0_K - ISA_LAPSE_K_M * alt_amsl_m


def isa_pressure_pa(alt_amsl_m: float) -> float:
    return ISA_P0_PA * (isa_temperature_k(alt_amsl_m) / ISA_T0_K) ** ISA_EXPONENT


def isa_altitude_m(pressure_pa: float) -> float:
    """Inverse of :func:`isa_pressure_pa` (pressure altitude, QNH 1013.25 hPa)."""
    return (ISA_T0_K / ISA_LAPSE_K_M) * (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / ISA_EXPONENT))


@lru_cache(maxsize=16)
def wmm_field_ned_gauss(
    lat_deg: float, lon_deg: float, alt_amsl_m: float, decimal_year: float
) -> Vec3:
    """The WMM2025 main field (north, east, down) [gauss] at a point and date."""
    from pygeomag import GeoMag  # pure Python; loaded on first use

    r = GeoMag(coefficients_file=WMM_COEFFICIENTS).calculate(
        glat=lat_deg, glon=lon_deg, alt=alt_amsl_m / 1000.0, time=decimal_year
    )
    return (r.x / NT_PER_GAUSS, r.y / NT_PER_GAUSS, r.z / NT_PER_GAUSS)


class ImuSample(NamedTuple):
    accel_frd_m_s2: Vec3  # specific force
    gyro_frd_rad_s: Vec3


class BaroSample(NamedTuple):
    pressure_hpa: float
    temperature_degc: float
    pressure_alt_m: float  # the altitude the measured pressure stands for (ISA)


class GpsSample(NamedTuple):
    lat_e7: int  # degE7
    lon_e7: int
    alt_amsl_m: float
    vel_ned_m_s: Vec3


class SensorModel:
    """The sensors of one vehicle. ``home``: (lat_deg, lon_deg, alt_amsl_m) of the
    NED origin's ground point (fc.home_*); ``home_ned_m``: Vehicle.home_ned_m."""

    def __init__(
        self,
        noise: NoiseSpec,
        home: tuple[float, float, float],
        home_ned_m: tuple[float, float, float],
        mag_ned_gauss: Vec3,
    ) -> None:
        self.noise = noise
        self.home_alt_m = home[2]
        self.mag_ned_gauss = mag_ned_gauss
        self._state_noise = StateNoise(noise)
        self._rng = random.Random(noise.seed + 1)  # accel, mag, baro (StateNoise has seed)
        self._geo = TelemetryBuilder(None, home[0], home[1], home[2], home_ned_m)

    def noisy(self, s: Snapshot) -> Snapshot:
        """The state as the sensors see it (StateNoise; ``s`` itself when noise is off)."""
        return self._state_noise.apply(s)

    def imu(self, noisy: Snapshot) -> ImuSample:
        a, w = noisy.accel_frd_m_s2, noisy.omega_frd_rad_s
        n = self.noise
        if not n.enabled:
            return ImuSample(a, w)
        g = self._rng.gauss
        ab, wb = n.accel_bias_frd_m_s2, n.gyro_bias_frd_rad_s
        accel = tuple(a[i] + ab[i] + g(0.0, n.accel_std_m_s2) for i in range(3))
        gyro = tuple(w[i] + wb[i] for i in range(3))  # white noise: StateNoise's rates
        return ImuSample(accel, gyro)

    def mag_frd_gauss(self, truth: Snapshot) -> Vec3:
        m = quat_rotate(quat_conj(truth.q_ned_frd), self.mag_ned_gauss)
        if not self.noise.enabled:
            return m
        g, sd = self._rng.gauss, self.noise.mag_std_gauss
        return (m[0] + g(0.0, sd), m[1] + g(0.0, sd), m[2] + g(0.0, sd))

    def alt_amsl_m(self, s: Snapshot) -> float:
        return self.home_alt_m - s.pos_ned_m[2]

    def baro(self, truth: Snapshot) -> BaroSample:
        alt = self.alt_amsl_m(truth)
        p_pa = isa_pressure_pa(alt)
        if self.noise.enabled:
            p_pa += self._rng.gauss(0.0, self.noise.baro_std_pa)
        return BaroSample(p_pa / 100.0, isa_temperature_k(alt) - KELVIN_0_C, isa_altitude_m(p_pa))

    def latlon_e7(self, s: Snapshot) -> tuple[int, int]:
        return self._geo.latlon_e7(s.pos_ned_m[0], s.pos_ned_m[1])

    def gps(self, noisy: Snapshot) -> GpsSample:
        lat, lon = self.latlon_e7(noisy)
        return GpsSample(lat, lon, self.alt_amsl_m(noisy), noisy.vel_ned_m_s)


class RateSchedule:
    """A stream due at ``rate_hz`` on the simulated clock, in integer microseconds
    (first at the first call); catches up by skipping, never bursts."""

    def __init__(self, rate_hz: float) -> None:
        self.set_interval_us(round(1e6 / rate_hz) if rate_hz > 0 else -1)

    def set_interval_us(self, interval_us: int, t_us: int | None = None) -> None:
        """-1: off. Applies from ``t_us`` (None: from the next call)."""
        self.interval_us = interval_us
        self.next_us = t_us

    def due(self, t_us: int) -> bool:
        if self.interval_us <= 0:
            return False
        if self.next_us is None or t_us >= self.next_us:
            nxt = (t_us if self.next_us is None else self.next_us) + self.interval_us
            self.next_us = nxt if nxt > t_us else t_us + self.interval_us
            return True
        return False


def kinematic_accel_ned_m_s2(s: Snapshot, gravity_m_s2: float) -> Vec3:
    """a_ned = R f_frd + g_ned: the acceleration behind the specific force."""
    a = quat_rotate(s.q_ned_frd, s.accel_frd_m_s2)
    return (a[0], a[1], a[2] + gravity_m_s2)
