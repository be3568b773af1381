# Body torque steps (roll at 4 s, pitch at 10 s, 0.3 N m): the disturbance the
# attitude integral (eqs 10, 44) is there for.
title: Body torque steps
flight: configs/scenario/paper_helix_torque_steps.yaml
controllers: [ibs, ibs_filtered, ibs_cf, ibs_cf_robust]
rates_hz: [100, 250]
