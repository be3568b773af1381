# Saturation, which the paper does not discuss: hover recovery from 30 seeded
# large-error starts (1 m, 0.5 m/s, 0.3 rad, 1 rad/s offsets, uniform), with
# the prioritised mixer and with per-rotor clipping.
title: Large-error starts, both mixer rules
flight: configs/scenario/hover.yaml
controllers: [ibs, ibs_filtered, ibs_cf, ibs_cf_robust, ibs_clip, ibs_cf_clip]
rates_hz: [250]
random_starts: 30
