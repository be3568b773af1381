"""sim_bridge configuration: configs/sim_bridge/*.yaml -> :class:`SimBridgeConfig`.

Everything goes through :mod:`quadcore.config` (strict: unknown, missing,
wrongly typed or out-of-range keys are errors naming file and key). Units are
in the key names. The CLI overrides single keys after loading (see cli.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from quadcore.config import PORT, PORT_OR_ZERO, must_be_below, spec

BACKENDS = ("mavlink", "px4-sitl", "ardupilot-json")
PERSONAS = ("px4", "ardupilot")  # sim_bridge/personas/


@dataclass(frozen=True)
class LinkSpec:
    bind_address: str = spec(doc="local address to bind (loopback by default)")
    bind_port: int = spec(**PORT_OR_ZERO, doc="UDP port the vehicle listens on (PX4: 14580)")
    api_port: int = spec(**PORT, doc="offboard/API peer port on 127.0.0.1 (14540)")
    gcs_port: int = spec(**PORT_OR_ZERO, doc="GCS peer port on 127.0.0.1 (14550); 0 disables")
    peer_address: str = spec(doc="address the vehicle sends to before any peer spoke")
    signing_key_file: str | None = spec(
        default=None,
        doc="MAVLink 2 signing key file (64 hex digits or a passphrase); null: no signing",
    )


@dataclass(frozen=True)
class Outage:
    """A link outage: everything in this direction is lost during the window
    [start_s, start_s + duration_s) of *vehicle* time (boot time, as stamped in
    its messages; in real time it runs with the wall clock from the start)."""

    start_s: float = spec(min=0.0)
    duration_s: float = spec(min=0.0, min_exclusive=True, max=3600.0)


@dataclass(frozen=True)
class DirectionImpairment:
    latency_s: float = spec(min=0.0, max=10.0)
    jitter_s: float = spec(min=0.0, max=10.0, doc="uniform extra delay in [0, jitter_s]")
    loss_prob: float = spec(min=0.0, max=1.0)
    outages: tuple[Outage, ...] = spec(default=(), doc="timed total-loss windows")


@dataclass(frozen=True)
class ImpairmentSpec:
    seed: int = spec(min=0)
    uplink: DirectionImpairment = spec(doc="client -> vehicle")
    downlink: DirectionImpairment = spec(doc="vehicle -> client")


@dataclass(frozen=True)
class NoiseSpec:
    """Gaussian noise on the *published* state (the onboard loops use truth)."""

    enabled: bool = spec()
    seed: int = spec(min=0)
    position_std_m: float = spec(min=0.0)
    velocity_std_m_s: float = spec(min=0.0)
    attitude_std_rad: float = spec(min=0.0)
    rate_std_rad_s: float = spec(min=0.0)
    # the sensors of the simulator backends (HIL_SENSOR, ArduPilot JSON imu); the
    # MAVLink persona publishes accel, mag and baro without noise
    accel_std_m_s2: float = spec(min=0.0, doc="accelerometer white noise std")
    accel_bias_frd_m_s2: tuple[float, ...] = spec(length=3, doc="constant accelerometer bias")
    gyro_bias_frd_rad_s: tuple[float, ...] = spec(
        length=3, doc="constant gyro bias (white noise: rate_std_rad_s)"
    )
    mag_std_gauss: float = spec(min=0.0, doc="magnetometer white noise std")
    baro_std_pa: float = spec(min=0.0, doc="barometer white noise std")


@dataclass(frozen=True)
class LockstepSpec:
    enabled: bool = spec()
    rate_hz: float | None = spec(min=1.0, max=2000.0, doc="null: the scenario's control_rate_hz")
    spin_s: float = spec(
        default=0.0,
        min=0.0,
        max=0.01,
        doc="poll this long for the answer before sleeping (only on a CPU of its own)",
    )


@dataclass(frozen=True)
class RealtimeSpec:
    fifo_priority: int = spec(
        default=0,
        min=0,
        max=99,
        doc="real time: run under SCHED_FIFO at this priority when the kernel allows it "
        "(as PX4 runs its tasks on Linux); 0: the normal scheduler",
    )


@dataclass(frozen=True)
class TelemetryRatesSpec:
    """Default stream rates [Hz] of the API (onboard) link; 0 = off. The GCS link starts
    from PX4's normal-mode rates (link/telemetry.py). SET_MESSAGE_INTERVAL changes a
    link's rates at run time."""

    heartbeat_hz: float = spec(min=0.0, max=2000.0)
    attitude_hz: float = spec(min=0.0, max=2000.0)
    attitude_quaternion_hz: float = spec(min=0.0, max=2000.0)
    local_position_ned_hz: float = spec(min=0.0, max=2000.0)
    odometry_hz: float = spec(min=0.0, max=2000.0)
    global_position_int_hz: float = spec(min=0.0, max=2000.0)
    gps_raw_int_hz: float = spec(min=0.0, max=2000.0)
    highres_imu_hz: float = spec(min=0.0, max=2000.0)
    timesync_hz: float = spec(min=0.0, max=2000.0)
    sys_status_hz: float = spec(min=0.0, max=2000.0)
    extended_sys_state_hz: float = spec(min=0.0, max=2000.0)
    altitude_hz: float = spec(min=0.0, max=2000.0)
    home_position_hz: float = spec(min=0.0, max=2000.0)
    battery_status_hz: float = spec(min=0.0, max=2000.0)
    actuator_output_status_hz: float = spec(
        min=0.0, max=2000.0, doc="rotor speeds [rpm] in ACTUATOR_OUTPUT_STATUS (375)"
    )
    vfr_hud_hz: float = spec(default=10.0, min=0.0, max=2000.0, doc="VFR_HUD (PX4 onboard: 10)")


@dataclass(frozen=True)
class LoopRatesSpec:
    position_hz: float = spec(min=1.0, max=20000.0)
    attitude_hz: float = spec(min=1.0, max=20000.0)
    rate_hz: float = spec(min=1.0, max=20000.0)


@dataclass(frozen=True)
class Vec3Gains:
    x: float = spec(min=0.0)
    y: float = spec(min=0.0)
    z: float = spec(min=0.0)


@dataclass(frozen=True)
class GainsSpec:
    """PX4-shaped gains (MPC_*, MC_*); rate-loop gains are per unit inertia [1/s, 1/s^2, -]."""

    position_p_1_s: Vec3Gains = spec(doc="MPC_XY_P / MPC_Z_P (x, y horizontal, z vertical)")
    velocity_p_1_s: Vec3Gains = spec()
    velocity_i_1_s2: Vec3Gains = spec()
    velocity_d: Vec3Gains = spec()
    velocity_integral_limit_m_s2: float = spec(min=0.0)
    max_speed_xy_m_s: float = spec(min=0.0, min_exclusive=True)
    max_speed_up_m_s: float = spec(min=0.0, min_exclusive=True)
    max_speed_down_m_s: float = spec(min=0.0, min_exclusive=True)
    max_tilt_rad: float = spec(min=0.05, max=1.5)
    attitude_p_1_s: Vec3Gains = spec(doc="MC_ROLL_P, MC_PITCH_P, MC_YAW_P")
    max_rate_rad_s: Vec3Gains = spec()
    rate_p_1_s: Vec3Gains = spec(doc="angular acceleration per rate error")
    rate_i_1_s2: Vec3Gains = spec()
    rate_d: Vec3Gains = spec()
    rate_integral_limit_rad_s2: float = spec(min=0.0)


@dataclass(frozen=True)
class FcSpec:
    """Flight-controller parameters (the PX4 names they stand for are in docs/sim_bridge.md)."""

    offboard_loss_timeout_s: float = spec(min=0.05, max=60.0, doc="COM_OF_LOSS_T")
    offboard_loss_action: str = spec(choices=("hold", "land"), doc="COM_OBL_RC_ACT 5 / 4")
    disarm_after_land_s: float = spec(min=0.0, max=60.0, doc="COM_DISARM_LAND; 0 = off")
    disarm_preflight_s: float = spec(min=0.0, max=600.0, doc="COM_DISARM_PRFLT; 0 = off")
    takeoff_altitude_m: float = spec(min=0.5, max=100.0, doc="MIS_TAKEOFF_ALT")
    takeoff_speed_m_s: float = spec(min=0.1, max=10.0, doc="MPC_TKO_SPEED")
    land_speed_m_s: float = spec(min=0.1, max=5.0, doc="MPC_LAND_SPEED")
    start_mode: str = spec(choices=("hold", "offboard"), doc="mode at start when airborne")
    home_lat_deg: float = spec(min=-90.0, max=90.0)
    home_lon_deg: float = spec(min=-180.0, max=180.0)
    home_alt_m: float = spec(min=-500.0, max=9000.0, doc="home altitude AMSL")
    loops: LoopRatesSpec = spec()
    gains: GainsSpec = spec()


@dataclass(frozen=True)
class Px4SitlSpec:
    """``backend: px4-sitl``: sim_bridge is the simulator PX4's simulator_mavlink
    connects to (docs/autopilots.md)."""

    tcp_port: int = spec(**PORT, doc="TCP port to listen on (PX4: 4560 + instance)")
    lockstep: bool = spec(doc="after PX4's first HIL_ACTUATOR_CONTROLS, one step per answer")
    lockstep_timeout_s: float = spec(
        min=0.01, max=60.0, doc="step on without an answer after this long (Gazebo: 1 s)"
    )
    sensor_rate_hz: float = spec(
        min=10.0, max=2000.0, doc="HIL_SENSOR (IMU) rate = the step rate (PX4 IMU_INTEG_RATE 250)"
    )
    mag_rate_hz: float = spec(min=1.0, max=2000.0, doc="MAG fields in HIL_SENSOR")
    baro_rate_hz: float = spec(min=1.0, max=2000.0, doc="BARO fields in HIL_SENSOR")
    gps_rate_hz: float = spec(min=1.0, max=100.0, doc="HIL_GPS")
    state_rate_hz: float = spec(
        min=0.0, max=2000.0, doc="HIL_STATE_QUATERNION until PX4 asks for an interval; 0 off"
    )
    heartbeat_hz: float = spec(min=0.1, max=10.0, doc="simulator HEARTBEAT (simulated time)")
    gps_eph_m: float = spec(min=0.01, max=600.0, doc="HIL_GPS eph (horizontal accuracy)")
    gps_epv_m: float = spec(min=0.01, max=600.0, doc="HIL_GPS epv (vertical accuracy)")
    gps_satellites: int = spec(min=0, max=255, doc="HIL_GPS satellites_visible")
    wmm_decimal_year: float = spec(
        min=2025.0, max=2030.0, doc="date of the World Magnetic Model field (WMM2025)"
    )


@dataclass(frozen=True)
class ArduPilotJsonSpec:
    """``backend: ardupilot-json``: sim_bridge is the physics of ArduPilot SITL
    ``--model JSON`` (docs/autopilots.md)."""

    udp_port: int = spec(**PORT, doc="UDP port the servo packets come to (9002)")
    pwm_min_us: float = spec(min=0.0, max=3000.0, doc="PWM of a stopped rotor (MOT_PWM_MIN)")
    pwm_max_us: float = spec(min=0.0, max=3000.0, doc="PWM of a full-speed rotor (MOT_PWM_MAX)")

    def validate(self) -> str | None:
        return must_be_below(self, "pwm_min_us", "pwm_max_us")


@dataclass(frozen=True)
class LogSpec:
    directory: str | None = spec(doc="null: no logs; else a .tlog and truth.csv go there")
    truth_rate_hz: float = spec(min=1.0, max=20000.0, doc="truth CSV row rate (sim time)")


@dataclass(frozen=True)
class SimBridgeConfig:
    """Top-level sim_bridge config (configs/sim_bridge/default.yaml)."""

    backend: str = spec(
        choices=BACKENDS,
        doc="mavlink: the PX4-like MAVLink vehicle; px4-sitl / ardupilot-json: the "
        "physics under a real PX4 / ArduPilot SITL",
    )
    vehicle_config: str = spec(doc="path of the vehicle YAML (configs/vehicle/)")
    scenario_config: str = spec(doc="path of the scenario YAML (configs/scenario/)")
    start_condition: str | None = spec(
        choices=("hover", "landed"), doc="overrides the scenario's start.condition; null: keep"
    )
    link: LinkSpec = spec()
    lockstep: LockstepSpec = spec()
    impairment: ImpairmentSpec = spec()
    noise: NoiseSpec = spec()
    telemetry: TelemetryRatesSpec = spec()
    fc: FcSpec = spec()
    log: LogSpec = spec()
    px4_sitl: Px4SitlSpec = spec()
    ardupilot_json: ArduPilotJsonSpec = spec()
    persona: str = spec(
        default="px4",
        choices=PERSONAS,
        doc="mavlink backend: speak as PX4 (px4) or as ArduCopter (ardupilot)",
    )
    realtime: RealtimeSpec = spec(default=RealtimeSpec())

    def validate(self) -> str | None:
        if self.link.gcs_port and self.link.gcs_port == self.link.api_port:
            return "link.gcs_port must differ from link.api_port"
        return None
