# Seed 000 Table III, row "ISE + J0": PD gains tuned by GA in continuous time, joints 1..4.
# kp in N·m/rad, kd in N·m·s/rad. Use: omx_controller --ros-args --params-file config/gains/paper_ise.yaml
# Sampled at period T (omx_control.stability, DESIGN §6): stable only for T < 0.50 ms (> 2 kHz) along the π/4 step;
# reproduce the paper with the driver in lockstep at 4 kHz.
pdgc_controller:
  ros__parameters:
    kp: [27.2611, 27.9522, 19.1607, 21.2494]
    kd: [1.1672, 1.0416, 1.2212, 0.4937]
