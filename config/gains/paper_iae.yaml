# Seed 000 Table III, row "IAE + J0": PD gains tuned by GA in continuous time, joints 1..4.
# kp in N·m/rad, kd in N·m·s/rad. Use: omx_controller --ros-args --params-file config/gains/paper_iae.yaml
# Sampled at period T (omx_control.stability, DESIGN §6): stable for T < 1.01 ms along the π/4 step (marginal at 1 kHz);
# reproduce the paper with the driver in lockstep at 4 kHz.
pdgc_controller:
  ros__parameters:
    kp: [17.9184, 25.3079, 23.5159, 17.3861]
    kd: [0.6200, 1.5364, 1.3586, 0.1550]
