# 1,000 runs of the 20 s paper scenario: 500 Monte Carlo samples of sensor
# noise, model error and latency, each flown by IBS and by IBS-CF (the same
# 500 conditions for both). 250 Hz control, 1 kHz physics, K_m = 50 1/s.
name: paper_monte_carlo
scenario: configs/scenario/paper_helix.yaml
vehicle: configs/vehicle/paper_plus.yaml
controllers: [configs/controller/ibs.yaml, configs/controller/ibs_cf.yaml]
seed: 2026
samples: 500
chunk_runs: 500            # 2 chunks of one controller each: one batch of 500 runs per worker
failure:
  # losing the helix counts too: more than 1 m off after the 2 s start-up
  max_err_after_startup_m: 1.0
parameters:
  latency_ms: {uniform: [0.0, 8.0]}              # rounded to 1 ms physics steps
  # sensor noise std per axis, over two decades up to about sim_bridge's defaults
  # (IBS differentiates its commands twice: a first sweep with uniform noise up
  # to twice these maxima lost IBS in almost every run: the low decade matters)
  noise_pos_std_m: {log_uniform: [1.0e-4, 1.0e-2]}
  noise_vel_std_m_s: {log_uniform: [1.0e-4, 1.0e-2]}
  noise_att_std_rad: {log_uniform: [2.0e-5, 2.0e-3]}
  noise_rate_std_rad_s: {log_uniform: [5.0e-5, 5.0e-3]}
  mass_error_rel: {normal: [0.0, 0.1]}           # true mass = nominal x (1 + e)
  inertia_error_rel: {normal: [0.0, 0.15]}
summary:
  heatmaps: [[noise_pos_std_m, noise_vel_std_m_s], [latency_ms, mass_error_rel]]
  worst: 10
