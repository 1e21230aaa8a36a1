# omx_tuner 0.1.0 2026-12-16T23:23:36+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion itae: cost = ITAE + rho*sum(e^2(tf)) = 0.00950084  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.186923, ISE 0.136616, ITAE 0.00950084, ITSE 0.0059752, L 378.358, ONI 2769.49, J0 5.19785e-23
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 8518 rollouts (3687 stopped early) in 23.171 s (with 4 other GAs side by side), 37 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 4000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet (1 step(s) a period), commands act 0 period(s) after their sample
# sample-rate check at 4000 Hz with 0 period(s) of delay (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9937
# over the workspace (729 poses of joints 2-4 over their limits): 0 unstable, max spectral radius 0.9975
# Table III gains on the same plant: cost 0.0112365 (tuned/paper 0.8455)
# Use: omx_controller --ros-args --params-file tuned_itae.yaml    (sidecar: tuned_itae.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [12.5134, 32.08796, 99.9663, 99.88344]
    kd: [0.537746, 1.553273, 0.6188375, 0.2665721]
