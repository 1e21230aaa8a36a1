# Defaults of the controller node (node name pdgc_controller), DESIGN §5. Use:
#   omx_controller --ros-args --params-file config/controller.yaml [--params-file config/gains/paper_ise.yaml]
# A later --params-file overrides the gains. Units: kp N·m/rad, kd N·m·s/rad, torque N·m, k_t N·m/A, times s.
pdgc_controller:
  ros__parameters:
    robot: omx_x                  # config/robots/<name>.yaml or a path
    joints: [joint1, joint2, joint3, joint4]
    control_law: pdgc             # pdgc | pd_desired_gravity | pd | pd_feedforward | pd_feedforward_desired
    # Stable at every pose (full sampled loop, omx_control.stability) when the controller answers every
    # other sample of the 1 kHz driver: kd_i = 0.7 m_min_i / T and kp_i T <= 0.7 kd_i at T = 2 ms
    # (JURY_FRACTION 0.35 of the per-joint Jury limits; m_min_i from workspace_inertia_bounds), kp_1, kp_2
    # for the best ITAE of seed 000's pi/4 step. Max rho over 9^3 poses of the joint limits: 0.9969 at
    # T = 2 ms (delay 0 and 0.25 T), 0.9985 at 1 ms (delay 0.5 T); still < 1 with the period 1.27x longer
    # (1.69x at 1 ms, delay 0.5; 17^3 poses). rho itself cannot show a margin: kd_1 < 2 m_min_1/T leaves
    # joint 1 a slow mode where it drives m_max_1 = 112 m_min_1, rho >= sqrt(1 - kd_1 T/m_max_1).
    # The pi/4 step simulated at 1 kHz (ZOH, |u| <= 4 N.m): IAE 0.225, ISE 0.153, ITAE 0.0133,
    # ITSE 0.0068; overshoot 0.1/8.1/19.6/18.4 %, 2 % settling 0.13/0.31/0.21/0.10 s (previous
    # defaults, unstable at 500 Hz: 0.280, 0.156, 0.0311, 0.0100; 35/46/13/41 %; 0.14/0.51/0.52/0.14 s).
    kp: [0.9514, 14.0000, 48.0500, 14.9600]
    kd: [0.08402, 0.7715, 0.1373, 0.04277]
    torque_limit: 4.0             # |u| per joint, seed 000 §IV.B (XM430-W350)
    command_interface: current    # current: goal_current in A (u / torque_constant) | effort: goal_effort in N·m
    torque_constant: 1.78         # N·m/A, ROBOTIS open_manipulator_controls (PARAMETERS.md)
    stale_timeout: 0.2            # joint_states older than this stop the commands until fresh ones return
    goal_duration: 0.0            # 0: a goal is a step (the paper); > 0: a 4-5-6-7 move of this many s
    elbow: up                     # IK branch for goal_pose: up | down
    fallback_gains: true          # gains unstable at the measured answered rate -> gains stable there
                                  # (omx_control.stability.fallback_gains) until the rate is back; false: warn only
