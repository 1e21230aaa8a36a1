# Defaults of the controller node (node name pdgc_controller), DESIGN §5. Use:
#   omx_controller --ros-args --params-file config/controller.yaml [--params-file config/gains/paper_ise.yaml]
# A later --params-file overrides the gains. Units: kp N·m/rad, kd N·m·s/rad, torque N·m, k_t N·m/A, times s.
pdgc_controller:
  ros__parameters:
    robot: omx_x                  # config/robots/<name>.yaml or a path
    joints: [joint1, joint2, joint3, joint4]
    control_law: pdgc             # pdgc | pd_desired_gravity | pd | pd_feedforward | pd_feedforward_desired
    # Stable at every pose (full sampled loop with late commands, omx_control.stability) in the realtime loop,
    # whose commands act D whole periods after their state: T = 1 ms with D = 0..3, and T = 2 ms (the controller
    # answering every other sample) with D = 0..1; still so with every period 1.25x longer. Max rho over 9^3
    # poses of q2..q4 over the joint limits, the minimum-inertia poses (workspace_inertia_bounds), q = 0 and the
    # pi/4 goal: 1 ms D 0/1/2/3: 0.9986/0.9989/0.9991/0.9994; 2 ms D 0/1: 0.9975/0.9985 (unstable from 3.9
    # periods late at 1 ms, 1.7 at 2 ms). rho cannot show the margin: joint 1 keeps a slow mode where it drives
    # m_max_1 = 112 m_min_1. Per-joint gains for the best ITAE of seed 000's pi/4 step (0 -> (pi/4, -pi/4, -pi/4,
    # -pi/4)) simulated at 1 kHz (ZOH, |u| <= 4 N.m; indices over 1 s; per joint 1/2/3/4):
    #   D = 0: IAE 0.284, ISE 0.166, ITAE 0.0226, ITSE 0.0089; overshoot 0.0/0.6/19.6/4.2 %, 2 % settling
    #          0.13/0.29/0.33/0.28 s; within 1e-3 rad for good from 0.19/0.63/0.64/0.49 s
    #   D = 2: IAE 0.292, ISE 0.173, ITAE 0.0237, ITSE 0.0094; overshoot 0.7/0.2/19.7/11.0 %, 2 % settling
    #          0.12/0.30/0.34/0.28 s; within 1e-3 rad for good from 0.33/0.63/0.67/0.49 s
    # (previous defaults, built for T = 2 ms at delay 0: rho 1.17 at 1 ms with D = 2; ITAE 0.0133 at D = 0).
    kp: [0.8761, 4.1639, 3.9013, 2.5593]
    kd: [0.07804, 0.55132, 0.02144, 0.01395]
    torque_limit: 4.0             # |u| per joint, seed 000 §IV.B (XM430-W350)
    command_interface: current    # current: goal_current in A (u / torque_constant) | effort: goal_effort in N·m
    torque_constant: 1.78         # N·m/A, ROBOTIS open_manipulator_controls (PARAMETERS.md)
    stale_timeout: 0.2            # joint_states older than this stop the commands until fresh ones return
    goal_duration: 0.0            # 0: a goal is a step (the paper); > 0: a 4-5-6-7 move of this many s
    elbow: up                     # IK branch for goal_pose: up | down
    realtime_priority: 0          # SCHED_FIFO priority of the node's threads once ready (as ros2_control's
                                  # thread_priority; needs CAP_SYS_NICE, refused: normal scheduling, one warning);
                                  # 0 = normal. With the driver's realtime_priority above it (e.g. 40 and 30) and one
                                  # CPU-bound process beside the 1 kHz loop, 99.2-100 % of the samples are answered
                                  # against 88-91 % at normal scheduling (bench_loop_stress --scheduling normal fifo);
                                  # not the default: the two nodes then hold ~1.4 of this machine's 2 cores ahead of
                                  # every other process (an outside subscriber saw states 70-340 ms late)
    time_slice: 0.0005            # s, at normal scheduling: the time slice asked of Linux's fair scheduler for
                                  # the node's threads (>= 6.12, EEVDF, no privilege needed): woken by a state, the
                                  # node preempts a CPU-bound process instead of waiting out its 1.5-3 ms slice;
                                  # longer than the node's work per state; 0 = the kernel's default
    fallback_gains: true          # gains unstable at the measured answered rate -> gains stable there
                                  # (omx_control.stability.fallback_gains) until the rate is back; false: warn only
