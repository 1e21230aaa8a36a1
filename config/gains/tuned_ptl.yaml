# omx_tuner 0.1.0 2026-12-16T23:23:36+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion ptl: cost = L + rho*sum(e^2(tf)) = 15.502  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.557839, ISE 0.261894, ITAE 0.0795493, ITSE 0.0216742, L 15.0215, ONI 57.3573, J0 0.480468
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 8514 rollouts (1597 stopped early) in 23.171 s (with 4 other GAs side by side), 41 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 4000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet (1 step(s) a period), commands act 0 period(s) after their sample
# sample-rate check at 4000 Hz with 0 period(s) of delay (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9987
# over the workspace (729 poses of joints 2-4 over their limits): 0 unstable, max spectral radius 0.9987
# Table III gains on the same plant: cost 39.8129 (tuned/paper 0.3894)
# Use: omx_controller --ros-args --params-file tuned_ptl.yaml    (sidecar: tuned_ptl.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [3.381529, 3.25055, 2.581149, 0.644663]
    kd: [0.4942776, 0.6508274, 0.479251, 0.109819]
