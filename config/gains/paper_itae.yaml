# Seed 000 Table III, row "ITAE + J0": PD gains tuned by GA in continuous time, joints 1..4.
# kp in N·m/rad, kd in N·m·s/rad. Use: omx_controller --ros-args --params-file config/gains/paper_itae.yaml
# Sampled at period T (omx_control.stability, DESIGN §6): stable for T < 1.25 ms along the π/4 step (the one row fine at 1 kHz);
# reproduce the paper with the driver in lockstep at 4 kHz.
pdgc_controller:
  ros__parameters:
    kp: [34.1013, 35.8940, 15.7779, 31.5020]
    kd: [1.1599, 1.7048, 0.6879, 0.0926]
