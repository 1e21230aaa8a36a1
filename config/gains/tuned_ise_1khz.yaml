# omx_tuner 0.1.0 2026-12-17T00:45:57+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion ise: cost = ISE + rho*sum(e^2(tf)) = 0.128999  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 0.250125, ISE 0.128593, ITAE 0.0220672, ITSE 0.00580544, L 291.685, ONI 2268.27, J0 0.000405901
# GA: ga, population 100, generations 90, seed 0, bounds kp [0.5, 100.0] kd [0.01, 5.0], 6834 rollouts (1567 stopped early) in 97.046 s, 1721 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 1.0 s, rate 1000 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet (1 step(s) a period), commands act 1 period(s) after their sample
# sample-rate check at 1000 Hz with 1 period(s) of delay (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9910
# over the workspace (729 poses of joints 2-4 over their limits): 0 unstable, max spectral radius 0.9999
# Table III gains on the same plant: cost 376.339 (tuned/paper 0.0003)
# Use: omx_controller --ros-args --params-file tuned_ise_1khz.yaml    (sidecar: tuned_ise_1khz.yaml.json)
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [7.009952, 12.82908, 4.1201, 6.16177]
    kd: [0.3706188, 0.7989471, 0.2400905, 0.02973848]
