# Model error: the true vehicle's mass, or its inertia (Ix, Iy, Iz alike),
# 20 % above or below the nominal one the controllers are built on.
title: Mass and inertia mismatch +-20 %
flight: configs/scenario/paper_helix.yaml
controllers: [ibs, ibs_filtered, ibs_cf, ibs_cf_robust]
rates_hz: [250]
cases:
  - {name: mass +20 %, mass_error_rel: 0.2}
  - {name: mass -20 %, mass_error_rel: -0.2}
  - {name: inertia +20 %, inertia_error_rel: 0.2}
  - {name: inertia -20 %, inertia_error_rel: -0.2}
