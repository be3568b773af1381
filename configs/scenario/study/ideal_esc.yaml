# The paper pair with an ideal ESC (rotor speed = command) at the four rates:
# what the applied moments are without the ESC lag, which otherwise filters
# the one-sample moment spikes of IBS before the airframe feels them.
title: The paper scenario with an ideal ESC
flight: configs/scenario/paper_helix.yaml
controllers: [ibs, ibs_filtered, ibs_cf, ibs_cf_robust]
rates_hz: [50, 100, 250, 500]
esc_gains_1_s: [null]
