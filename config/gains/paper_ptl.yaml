# Seed 000 Table III, row "L_tf + J0 (oscillation damping, phase-trajectory length)": PD gains tuned by GA in continuous time, joints 1..4.
# kp in N·m/rad, kd in N·m·s/rad. Use: omx_controller --ros-args --params-file config/gains/paper_ptl.yaml
# Sampled at period T (omx_control.stability, DESIGN §6): stable only for T < 0.27 ms (> 3.7 kHz) along the π/4 step;
# reproduce the paper with the driver in lockstep at 4 kHz.
pdgc_controller:
  ros__parameters:
    kp: [20.6809, 20.4686, 15.2202, 8.2685]
    kd: [1.0937, 2.4688, 1.8000, 0.9280]
