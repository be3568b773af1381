# A slow ESC, finely: K_m from 10 to 20 1/s in steps of 1 (and 25) at every
# rate of the paper's sweep, on the paper scenario: where each controller
# starts to fly, beside the stability map's prediction (tools.stability).
title: ESC gain K_m 10-20 1/s at every rate
flight: configs/scenario/paper_helix.yaml
controllers: [ibs, ibs_filtered, ibs_cf, ibs_cf_robust]
rates_hz: [50, 100, 250, 500]
esc_gains_1_s: [10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0, 17.0, 18.0, 19.0, 20.0, 25.0]
