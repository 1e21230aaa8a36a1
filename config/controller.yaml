# Defaults of the controller node (node name pdgc_controller), DESIGN §5. Use:
#   omx_controller --ros-args --params-file config/controller.yaml [--params-file config/gains/paper_ise.yaml]
# A later --params-file overrides the gains. Units: kp N·m/rad, kd N·m·s/rad, torque N·m, k_t N·m/A, times s.
pdgc_controller:
  ros__parameters:
    robot: omx_x                  # config/robots/<name>.yaml or a path
    joints: [joint1, joint2, joint3, joint4]
    control_law: pdgc             # pdgc | pd_desired_gravity | pd | pd_feedforward | pd_feedforward_desired
    # Stable sampled at the driver's default 1 kHz at every pose (omx_control.stability: sampled
    # loop stable for T < 1.55 ms over 83 poses across the joint limits, incl. the poses the arm
    # falls to when the driver runs before the controller): seed 000 Table III ITAE kp with its kd
    # halved. The paper's own rows need faster sampling (config/gains/paper_*.yaml: ISE T < 0.50 ms
    # along the π/4 step; the unmodified ITAE row is unstable at 1 kHz at 9 of those 83 poses).
    kp: [34.1013, 35.8940, 15.7779, 31.5020]
    kd: [0.5800, 0.8524, 0.3440, 0.0463]
    torque_limit: 4.0             # |u| per joint, seed 000 §IV.B (XM430-W350)
    command_interface: current    # current: goal_current in A (u / torque_constant) | effort: goal_effort in N·m
    torque_constant: 1.78         # N·m/A, ROBOTIS open_manipulator_controls (PARAMETERS.md)
    stale_timeout: 0.2            # joint_states older than this stop the commands until fresh ones return
    goal_duration: 0.0            # 0: a goal is a step (the paper); > 0: a 4-5-6-7 move of this many s
    elbow: up                     # IK branch for goal_pose: up | down
