# A small sweep to check the machinery end to end:
# 2 controllers x 2 ESC gains x 4 samples of latency, noise and mass error,
# 3 s of the paper scenario.
name: smoke
scenario: configs/scenario/paper_helix.yaml
vehicle: configs/vehicle/paper_plus.yaml
controllers: [configs/controller/ibs.yaml, configs/controller/ibs_cf.yaml]
seed: 1
samples: 4
duration_s: 3.0
chunk_runs: 8               # a chunk: one controller's 8 runs, one batch
parameters:
  esc_gain_1_s: {grid: [50.0, null]}
  latency_ms: {uniform: [0.0, 6.0]}
  noise_pos_std_m: {uniform: [0.0, 0.02]}
  mass_error_rel: {normal: [0.0, 0.1]}
summary:
  heatmaps: [[esc_gain_1_s, latency_ms]]
  worst: 3
