# The paper's scenario (section V) at four controller rates, with the vehicle's
# ESC (K_m = 50 1/s), for every controller of the study: the paper's two, the
# fair baseline (IBS with filtered derivatives), the robust IBS-CF, and the
# ablations (IBS-CF without eps and with the measured filter start; IBS and
# IBS-CF with per-rotor clipping; IBS-CF's fast filters; IBS with A2 = 8).
title: The paper scenario, every controller
flight: configs/scenario/paper_helix.yaml
controllers: [ibs, ibs_filtered, ibs_cf, ibs_cf_robust, ibs_cf_no_eps, ibs_cf_measured_start,
              ibs_clip, ibs_cf_clip, ibs_cf_fast_filters, ibs_a2_8]
rates_hz: [50, 100, 250, 500]
