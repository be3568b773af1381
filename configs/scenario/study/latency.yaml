# A pure command delay of 5, 10 and 20 ms (the command computed from the state
# sampled at t acts from t + latency on), without and with latency
# compensation (offboard's LatencyCompensator: the state predicted over the
# latency with the nominal model, replaying the commands in flight).
title: Injected latency, with and without compensation
flight: configs/scenario/paper_helix.yaml
controllers: [ibs, ibs_filtered, ibs_cf, ibs_cf_robust]
rates_hz: [250]
cases:
  - {name: none}
  - {name: 5 ms, latency_ms: 5.0}
  - {name: 10 ms, latency_ms: 10.0}
  - {name: 20 ms, latency_ms: 20.0}
  - {name: 5 ms compensated, latency_ms: 5.0, latency_compensation: true}
  - {name: 10 ms compensated, latency_ms: 10.0, latency_compensation: true}
  - {name: 20 ms compensated, latency_ms: 20.0, latency_compensation: true}
