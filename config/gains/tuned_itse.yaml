# omx_tuner 0.1.0 2026-12-16T09:14:52+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion itse: cost = ITSE + rho*sum(e^2(tf)) = 0.00450175  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.203548, ISE 0.120507, ITAE 0.010714, ITSE 0.00450174, L 311.985, ONI 2588.93, J0 2.99677e-10
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 8523 rollouts (4070 stopped early) in 12.768 s, 32 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 4000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet
# sample-rate check at 4000 Hz (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9960
# Table III gains on the same plant: cost 0.00468973 (tuned/paper 0.9599)
# Use: omx_controller --ros-args --params-file tuned_itse.yaml    (sidecar: tuned_itse.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [5.360246, 46.64564, 12.51747, 22.48161]
    kd: [0.3113282, 1.756985, 0.828032, 0.06717506]
