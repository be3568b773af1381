# offboard defaults: fly the paper helix against the bundled software vehicle.
# Every key is documented in offboard/config.py and docs/offboard.md.
controller: ibs_cf                 # ibs | ibs_cf | se3 | px4_cascade | a plug-in's name | pkg.module:Class
controller_config: null            # null: configs/controller_airframe/<airframe>_<controller>.yaml if shipped, else the controller's default (configs/controller/<controller>.yaml)
vehicle_config: configs/vehicle/px4_quad_x.yaml   # nominal vehicle (and the bundled vehicle's physics); PX4 motor order (motors level)
scenario_config: configs/scenario/paper_helix.yaml
output: motors                     # motors | thrust_torque | rates | attitude
vehicle: bundled                   # bundled: start sim_bridge as a child; external: use what talks
lockstep: false
link:
  bind_address: 127.0.0.1
  port: 14540                      # the vehicle sends here (PX4 SITL offboard/API link)
  sysid: 245                       # a GCS/companion id distinct from the vehicle's 1
  compid: 191                      # MAV_COMP_ID_ONBOARD_COMPUTER
  target_sysid: 1
  target_compid: 1
  actuator_output_is_rpm: true     # sim_bridge sends rotor rpm in ACTUATOR_OUTPUT_STATUS; false for PX4
  signing_key_file: null           # MAVLink 2 signing key file (64 hex digits or a passphrase; mode 600); null: off
  signing_unsigned_ids: [109]      # with signing on: unsigned message ids still accepted (RADIO_STATUS)
session:
  heartbeat_timeout_s: 5.0         # no autopilot heartbeat in this time: exit 3
  command_timeout_s: 0.5           # per attempt (PX4 answers within 0.5 s)
  command_attempts: 3
  param_timeout_s: 0.5
  timesync_samples: 5
  prestream_s: 1.2                 # PX4 docs: stream > 1 s before switching to OFFBOARD
  takeoff_speed_m_s: 0.8           # transfer to the reference start (min-jerk)
  takeoff_min_duration_s: 2.0
  settle_time_s: 1.0
  settle_pos_tol_m: 0.1
  settle_vel_tol_m_s: 0.1
  settle_timeout_s: 20.0
  end_action: land                 # land: Land then disarm; hold: Hold (stays armed, airborne)
  land_timeout_s: 30.0
  link_timeout_s: 1.0              # no telemetry for 1 s (= PX4 COM_OF_LOSS_T): exit 6
  stale_abort_s: 0.5               # no fresh state for 0.5 s while controlling: safe state, exit 6
                                   # (motors level: 1 s of the last rotor speeds drifted 3 m)
  divergence_error_m: 5.0          # tracking error above this: abort to the safe state, exit 7
  hover_thrust_param: MPC_THR_HOVER
  # Streams offboard does not use, turned off (best effort) to save decode time:
  # ATTITUDE 30, ATTITUDE_QUATERNION 31, LOCAL_POSITION_NED 32, GLOBAL_POSITION_INT 33,
  # GPS_RAW_INT 24, HIGHRES_IMU 105, ALTITUDE 141. The GCS link is not affected on PX4
  # (SET_MESSAGE_INTERVAL acts on the link it arrives on).
  streams_off_ids: [30, 31, 32, 33, 24, 105, 141]
  restart_backstep_s: 0.5          # a state whose time is this far behind the newest one ...
  restart_confirm_states: 3        # ... this many times in a row: the vehicle restarted (exit 10)
  # protocol timings (each key's source: offboard/config.py SessionSpec)
  future_state_slack_s: 2.5        # a state time > link_timeout_s + this ahead is dropped
  lockstep_link_slack_s: 1.5       # lockstep: link_timeout_s + this (1 HEARTBEAT per wall s)
  mode_shown_timeout_s: 3.0        # OFFBOARD accepted but not shown in a HEARTBEAT: exit 4
  timesync_burst_spacing_s: 0.02   # configure: TIMESYNC requests at most this often ...
  timesync_wait_s: 2.0             # ... for at most this long (then: state ages unknown)
  timesync_period_s: 0.5           # while streaming: one TIMESYNC request this often
  timesync_pending_max: 50         # unanswered TIMESYNC requests remembered
scheduler:
  rate_hz: null                    # null: the scenario's control_rate_hz
  stale_state_s: 0.02              # 5 periods at 250 Hz: older states are stale
  align_to_state: true             # real time: phase-lock the tick grid to the state arrivals
  align_margin_s: 0.00005          # least margin after the expected arrival (+ measured jitter)
  phase_slew_max_s_per_s: 0.002    # the grid moves at most 2 ms per second (8 us per 250 Hz tick)
  phase_min_gap_fraction: 0.95     # never two ticks closer than 0.95 of a period
  timer_slack_ns: 1                # PERFORMANCE_NOTES: 50 us default slack -> ~13 us lateness
  spin_s: 0.0002                   # sleep to 0.2 ms before a deadline, then poll: lateness tail
  fifo_priority: 20                # real time: SCHED_FIFO 20 for offboard and the bundled vehicle
                                   # if allowed (root / CAP_SYS_NICE / rtprio limit), else normal; 0: off
compensation:
  enabled: false
  latency_s: null                  # null: half the best TIMESYNC rtt; lockstep: bundled.latency_s
bundled:
  command: sim_bridge.cli          # python -m sim_bridge.cli (= the sim_bridge console script)
  config: null
  bind_port: 0                     # 0: a free port
  gcs_port: 0                      # no GCS stream from the child vehicle
  start_condition: null            # null: the sim_bridge default (landed); hover: airborne at the start
  start_mode: null                 # airborne start in: hold | offboard (null: sim default, hold)
  latency_s: 0.0                   # injected latency, each direction (sim_bridge --latency-s)
  jitter_s: 0.0
  loss_prob: 0.0
  startup_timeout_s: 10.0          # bundled: heartbeat wait is at least this (child start-up)
  persona: px4                     # px4 (OFFBOARD) | ardupilot (ArduCopter GUIDED): how the child speaks
  separate_cpus: true              # pin offboard and the vehicle to different CPUs (Linux, >= 2 CPUs)
log:
  directory: runs
  tlog: true
  figures: true
faults:                            # fault injection (tests); inactive by default
  stall_at_s: null                 # once, at this flight time [s], one control tick stalls ...
  stall_s: 0.0                     # ... for this long (the scheduler then skips and counts)
