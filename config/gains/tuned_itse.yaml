# omx_tuner 0.1.0 2026-12-16T23:23:36+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion itse: cost = ITSE + rho*sum(e^2(tf)) = 0.00449417  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.198786, ISE 0.120594, ITAE 0.00997321, ITSE 0.00449417, L 363.488, ONI 3014.15, J0 7.02323e-13
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 8524 rollouts (4393 stopped early) in 23.171 s (with 4 other GAs side by side), 31 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 4000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet (1 step(s) a period), commands act 0 period(s) after their sample
# sample-rate check at 4000 Hz with 0 period(s) of delay (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9962
# over the workspace (729 poses of joints 2-4 over their limits): 0 unstable, max spectral radius 0.9986
# Table III gains on the same plant: cost 0.00468973 (tuned/paper 0.9583)
# Use: omx_controller --ros-args --params-file tuned_itse.yaml    (sidecar: tuned_itse.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [5.170589, 74.5818, 16.06261, 76.5677]
    kd: [0.2968878, 2.705828, 1.044743, 0.1672148]
