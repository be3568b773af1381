# Sensor noise on what the controller reads, at sim_bridge's default levels
# (configs/sim_bridge/default.yaml noise: position 0.01 m, velocity 0.01 m/s,
# attitude 0.002 rad, body rates 0.005 rad/s) and at three times those, white
# per control tick, three seeds each. The default case is also flown over
# MAVLink in lockstep (sim_bridge's own noise on the published state).
title: Sensor noise, default levels and 3x
flight: configs/scenario/paper_helix.yaml
controllers: [ibs, ibs_filtered, ibs_cf, ibs_cf_robust]
rates_hz: [250]
seeds: [1, 2, 3]
cases:
  - name: default noise
    noise: {position_m: 0.01, velocity_m_s: 0.01, attitude_rad: 0.002, rate_rad_s: 0.005}
  - name: 3x noise
    noise: {position_m: 0.03, velocity_m_s: 0.03, attitude_rad: 0.006, rate_rad_s: 0.015}
mavlink: {case: default noise, controllers: [ibs, ibs_cf]}
