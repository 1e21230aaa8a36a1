# omx_tuner 0.1.0 2026-12-16T09:14:13+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion iae: cost = IAE + rho*sum(e^2(tf)) = 0.186704  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.186704, ISE 0.136887, ITAE 0.00951788, ITSE 0.00599043, L 383.178, ONI 2799.23, J0 6.49578e-23
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 8525 rollouts (4155 stopped early) in 16.34 s, 30 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 4000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet
# sample-rate check at 4000 Hz (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9935
# Table III gains on the same plant: cost 0.206321 (tuned/paper 0.9049)
# Use: omx_controller --ros-args --params-file tuned_iae.yaml    (sidecar: tuned_iae.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [13.14994, 35.94591, 99.97888, 97.61626]
    kd: [0.5499168, 1.678754, 0.5674798, 0.2686294]
