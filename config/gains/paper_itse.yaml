# Seed 000 Table III, row "ITSE + J0": PD gains tuned by GA in continuous time, joints 1..4.
# kp in N·m/rad, kd in N·m·s/rad. Use: omx_controller --ros-args --params-file config/gains/paper_itse.yaml
# Sampled at period T (omx_control.stability, DESIGN §6): stable only for T < 0.92 ms along the π/4 step;
# reproduce the paper with the driver in lockstep at 4 kHz.
pdgc_controller:
  ros__parameters:
    kp: [23.6809, 32.4686, 19.8735, 20.0180]
    kd: [1.0937, 1.2104, 1.1949, 0.2419]
