# omx_tuner 0.1.0 2026-12-16T23:26:47+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion ise: cost = ISE + rho*sum(e^2(tf)) = 0.122776  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.215241, ISE 0.122775, ITAE 0.0129764, ITSE 0.00476236, L 523.894, ONI 4267.1, J0 8.85237e-07
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 7596 rollouts (3309 stopped early) in 2.571 s, 959 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 1000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet (1 step(s) a period), commands act 1 period(s) after their sample
# sample-rate check at 1000 Hz with 1 period(s) of delay (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9969
# over the workspace (729 poses of joints 2-4 over their limits): 243 unstable, max spectral radius 1.4558
# Table III gains on the same plant: cost 376.339 (tuned/paper 0.0003)
# Use: omx_controller --ros-args --params-file tuned_ise_1khz.yaml    (sidecar: tuned_ise_1khz.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [7.530376, 26.78081, 9.309861, 10.66025]
    kd: [0.4002855, 1.133673, 0.5927957, 0.06232836]
