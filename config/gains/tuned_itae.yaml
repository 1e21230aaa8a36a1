# omx_tuner 0.1.0 2026-12-16T09:14:39+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion itae: cost = ITAE + rho*sum(e^2(tf)) = 0.00928216  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.186443, ISE 0.134194, ITAE 0.00928216, ITSE 0.00577825, L 366.657, ONI 2732.28, J0 6.82488e-22
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 8524 rollouts (3991 stopped early) in 12.276 s, 31 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 4000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet
# sample-rate check at 4000 Hz (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9941
# Table III gains on the same plant: cost 0.0112365 (tuned/paper 0.8261)
# Use: omx_controller --ros-args --params-file tuned_itae.yaml    (sidecar: tuned_itae.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [10.1412, 48.09952, 99.99925, 99.7179]
    kd: [0.4683508, 2.222451, 1.043568, 0.255579]
