# omx_tuner 0.1.0 2026-12-16T09:14:27+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion ise: cost = ISE + rho*sum(e^2(tf)) = 0.119657  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.203336, ISE 0.119657, ITAE 0.0108484, ITSE 0.00452752, L 236.895, ONI 1979.78, J0 1.81171e-10
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 8524 rollouts (4438 stopped early) in 13.348 s, 31 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 4000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet
# sample-rate check at 4000 Hz (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9957
# Table III gains on the same plant: cost 0.12299 (tuned/paper 0.9729)
# Use: omx_controller --ros-args --params-file tuned_ise.yaml    (sidecar: tuned_ise.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [8.48583, 60.35981, 13.23798, 18.99722]
    kd: [0.4418988, 2.23237, 0.8560537, 0.09331562]
