# The paper's question over a grid (tools/paper_study.py --sweep, on the sweep
# machinery): controller rate {50, 100, 250, 500} Hz x ESC gain K_m
# {10, 25, 50 1/s, ideal}, both controllers, the 20 s paper scenario, no noise.
# 32 runs; a chunk is one rate with its four gains.
name: paper_grid
scenario: configs/scenario/paper_helix.yaml
vehicle: configs/vehicle/paper_plus.yaml
controllers: [configs/controller/ibs.yaml, configs/controller/ibs_cf.yaml]
seed: 0
samples: 1
chunk_runs: 4
parameters:
  control_rate_hz: {grid: [50, 100, 250, 500]}
  esc_gain_1_s: {grid: [10.0, 25.0, 50.0, null]}
summary:
  heatmaps: [[control_rate_hz, esc_gain_1_s]]
  worst: 6
