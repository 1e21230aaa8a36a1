# omx_tuner 0.1.0 2026-12-16T09:15:08+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion ptl: cost = L + rho*sum(e^2(tf)) = 15.0743  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.566239, ISE 0.269757, ITAE 0.0803572, ITSE 0.0224243, L 14.6832, ONI 54.4313, J0 0.391098
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 8524 rollouts (1720 stopped early) in 16.059 s, 31 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 4000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet
# sample-rate check at 4000 Hz (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9987
# Table III gains on the same plant: cost 39.8129 (tuned/paper 0.3786)
# Use: omx_controller --ros-args --params-file tuned_ptl.yaml    (sidecar: tuned_ptl.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [2.396024, 3.520316, 2.130899, 0.5123163]
    kd: [0.3553025, 0.6862603, 0.4123341, 0.09060531]
