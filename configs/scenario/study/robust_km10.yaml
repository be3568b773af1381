# The robust IBS-CF's claim: it flies with a 100 ms ESC (K_m = 10 1/s) at every
# controller rate from 100 to 500 Hz that divides the 1 kHz physics rate; beside
# it the nominal IBS-CF and IBS with a softer rate loop (A2 = 8).
title: K_m = 10 1/s at every rate from 100 to 500 Hz
flight: configs/scenario/paper_helix.yaml
controllers: [ibs_cf_robust, ibs_cf, ibs_a2_8]
rates_hz: [100, 125, 200, 250, 500]
esc_gains_1_s: [10.0]
