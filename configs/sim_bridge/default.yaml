# sim_bridge defaults: a PX4-SITL-like vehicle on loopback, landed, real time.
# Every key is documented in sim_bridge/config.py and docs/sim_bridge.md.
backend: mavlink                 # mavlink | px4-sitl | ardupilot-json (docs/autopilots.md)
persona: px4                     # mavlink backend: px4 | ardupilot (ArduCopter; docs/sim_bridge.md)
vehicle_config: configs/vehicle/px4_quad_x.yaml
scenario_config: configs/scenario/hover.yaml
start_condition: landed          # null keeps the scenario's start.condition (hover.yaml: hover)
link:
  bind_address: 127.0.0.1
  bind_port: 14580               # PX4 SITL onboard link
  api_port: 14540                # offboard / MAVSDK
  gcs_port: 14550                # QGroundControl / MAVProxy; 0 disables
  peer_address: 127.0.0.1
  signing_key_file: null         # MAVLink 2 signing key (hex or passphrase, mode 0600); null: off
lockstep:
  enabled: false
  rate_hz: null                  # null: scenario control_rate_hz
  spin_s: 0.0                    # > 0: poll this long for the answer before sleeping (own CPU only)
realtime:
  fifo_priority: 0               # > 0: SCHED_FIFO at this priority if allowed (offboard passes 20)
impairment:
  seed: 1
  uplink: {latency_s: 0.0, jitter_s: 0.0, loss_prob: 0.0}
  downlink: {latency_s: 0.0, jitter_s: 0.0, loss_prob: 0.0}
noise:
  enabled: false
  seed: 2
  position_std_m: 0.01
  velocity_std_m_s: 0.01
  attitude_std_rad: 0.002
  rate_std_rad_s: 0.005
  accel_std_m_s2: 0.02           # the simulator backends' sensors (HIL_SENSOR, JSON imu):
  accel_bias_frd_m_s2: [0.0, 0.0, 0.0]
  gyro_bias_frd_rad_s: [0.0, 0.0, 0.0]
  mag_std_gauss: 0.001
  baro_std_pa: 1.0
telemetry:                       # API link: PX4 onboard-mode defaults (the GCS link: normal mode)
  heartbeat_hz: 1.0
  attitude_hz: 100.0
  attitude_quaternion_hz: 50.0
  local_position_ned_hz: 30.0
  odometry_hz: 30.0
  global_position_int_hz: 50.0
  gps_raw_int_hz: 5.0
  highres_imu_hz: 50.0
  timesync_hz: 10.0
  sys_status_hz: 5.0
  extended_sys_state_hz: 5.0
  altitude_hz: 10.0
  home_position_hz: 0.5
  battery_status_hz: 0.5
  actuator_output_status_hz: 10.0   # rotor speeds in rpm (pymavlink 2.4.50 lacks ESC_STATUS)
  vfr_hud_hz: 10.0
fc:
  offboard_loss_timeout_s: 1.0   # COM_OF_LOSS_T
  offboard_loss_action: hold     # COM_OBL_RC_ACT: 5 hold, 4 land
  disarm_after_land_s: 2.0       # COM_DISARM_LAND
  disarm_preflight_s: 10.0       # COM_DISARM_PRFLT
  takeoff_altitude_m: 2.5        # MIS_TAKEOFF_ALT
  takeoff_speed_m_s: 1.5         # MPC_TKO_SPEED
  land_speed_m_s: 0.7            # MPC_LAND_SPEED
  start_mode: hold               # when starting airborne: hold or offboard
  home_lat_deg: 47.397742        # PX4 SITL home
  home_lon_deg: 8.545594
  home_alt_m: 488.0
  loops: {position_hz: 50.0, attitude_hz: 250.0, rate_hz: 1000.0}
  gains:
    position_p_1_s: {x: 0.95, y: 0.95, z: 1.0}
    velocity_p_1_s: {x: 1.8, y: 1.8, z: 4.0}
    velocity_i_1_s2: {x: 0.4, y: 0.4, z: 2.0}
    velocity_d: {x: 0.2, y: 0.2, z: 0.0}
    velocity_integral_limit_m_s2: 3.0
    max_speed_xy_m_s: 5.0
    max_speed_up_m_s: 3.0
    max_speed_down_m_s: 1.5
    max_tilt_rad: 0.6
    attitude_p_1_s: {x: 6.5, y: 6.5, z: 2.8}
    max_rate_rad_s: {x: 3.8, y: 3.8, z: 3.5}
    rate_p_1_s: {x: 20.0, y: 20.0, z: 8.0}
    rate_i_1_s2: {x: 10.0, y: 10.0, z: 4.0}
    rate_d: {x: 0.3, y: 0.3, z: 0.0}
    rate_integral_limit_rad_s2: 20.0
log:
  directory: null
  truth_rate_hz: 250.0
px4_sitl:                        # --backend px4-sitl: PX4 SITL's simulator_mavlink connects here
  tcp_port: 4560                 # --px4-port; PX4 connects to 4560 + instance
  lockstep: true                 # one step per HIL_ACTUATOR_CONTROLS (PX4 SITL's lockstep)
  lockstep_timeout_s: 1.0        # step on after this long without an answer (as Gazebo)
  sensor_rate_hz: 250.0          # HIL_SENSOR = step rate (PX4 sets IMU_INTEG_RATE 250 in SITL)
  mag_rate_hz: 100.0
  baro_rate_hz: 50.0
  gps_rate_hz: 10.0
  state_rate_hz: 250.0           # HIL_STATE_QUATERNION until PX4 asks (it asks for 200 Hz)
  heartbeat_hz: 1.0
  gps_eph_m: 0.3
  gps_epv_m: 0.4
  gps_satellites: 10
  wmm_decimal_year: 2026.0
ardupilot_json:                  # --backend ardupilot-json: ArduPilot SITL --model JSON
  udp_port: 9002                 # --ardupilot-port
  pwm_min_us: 1000.0             # rotor stopped (ArduPilot MOT_PWM_MIN)
  pwm_max_us: 2000.0             # rotor at rotor_speed_max_rad_s (MOT_PWM_MAX)
