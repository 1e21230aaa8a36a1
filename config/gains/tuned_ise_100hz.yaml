# Gains for the real arm under ROBOTIS' ros2_control stack (issue 13; README "Real arm (ros2_control)"): the
# controller manager runs at 100 Hz (open_manipulator_bringup/config/omx/hardware_controller_manager.yaml) and a
# command acts one period after the state it answered (read -> update -> write), a delay omx_tuner's rollouts do not
# model (they are lockstep, delay 0). `omx_tuner --criterion ise --rate 100` gives gains stable at 100 Hz without the
# delay (max spectral radius 0.94 along the step) but unstable with it (1.75; 2.28 at the worst pose). These come
# from tuning at a quarter of the rate, where the zero-order hold is as long as period + delay at 100 Hz, with the
# gain bounds widened below the paper's (population 100, 90 generations, the tuner's defaults):
#   omx_tuner --criterion ise --rate 25 --duration 3 --seed 1 --bounds-kp 0.01 100 --bounds-kd 0.001 5
# (seeds 0-2 x durations 1-3 s x rates 25/33/50 Hz were tried; this is the best ISE at 100 Hz with one period of delay
# among those stable there at every pose.) Checked (omx_control.stability) at 100 Hz on a 9^3 grid of q2..q4 over the
# joint limits: stable with commands 0 and 1 period late (max spectral radius 0.9943 / 0.9962), NOT with 1.5 (1.07):
# keep the command path short. Measured in the simulated stand-in (test/test_ros2_control.py, lockstep 100 Hz, one
# period of delay): see README. Soft: the pi/4 step takes ~2.7 s to settle within 1e-3 rad.
# omx_tuner 0.1.0 2026-12-16T12:02:57+00:00: seed 000 GA tuning (issue 8), completed 90 generations
# criterion ise: cost = ISE + rho*sum(e^2(tf)) = 0.696183  (rho 1e+06)
# predicted indices (DESIGN §7): IAE 1.1637, ISE 0.690947, ITAE 0.389939, ITSE 0.153357, L 45.8772, ONI 66.3976, J0 0.00523575
# GA: ga, population 100, generations 90, seed 1, bounds kp [0.01, 100.0] kd [0.001, 5.0], 6509 rollouts (1473 stopped early) in 1.089 s, 2046 gain sets refused by the sample-rate check
# plant: robot omx_x, step 0.785398 rad -> goal [0.785398, -0.785398, -0.785398, -0.785398], t_f 3.0 s, rate 25 Hz (ZOH), |u| <= 4.0 N·m, law pdgc, motor ideal, quantize False, payload(s) [0.0] kg, integrator verlet
# sample-rate check at 25 Hz (omx_control.stability, start/mid/goal poses): stable, max spectral radius 0.9388
# Table III gains on the same plant: cost 1e+12 (tuned/paper 0.0000)
# Use: omx_controller --ros-args -p command_interface:=forward_effort --params-file config/gains/tuned_ise_100hz.yaml
/**/pdgc_controller:
  ros__parameters:
    control_law: pdgc
    kp: [0.08916507, 0.1381287, 0.3563494, 0.1173254]
    kd: [0.0306674, 0.112041, 0.01223, 0.004246226]
