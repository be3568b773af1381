# The cell that carried the previous claims page's "IBS-CF is the more robust":
# K_m = 25 1/s at 50 Hz, the paper pair with both mixer rules. Whether IBS
# limit-cycles there or flies through a saturated start-up transient.
title: K_m = 25 1/s at 50 Hz, both mixer rules
flight: configs/scenario/paper_helix.yaml
controllers: [ibs, ibs_cf, ibs_clip, ibs_cf_clip]
rates_hz: [50]
esc_gains_1_s: [25.0]
