# Default parameters of the simulated driver (node omx_driver), as a ROS 2 params file:
#   omx_driver --ros-args --params-file config/driver.yaml
# Values are the node's built-in defaults (DESIGN §6) except bus_watchdog (the node's default, like the
# servo's, is 0 = off; here it is on: a dead controller cuts the current); edit a copy for an experiment.
omx_driver:
  ros__parameters:
    robot: omx_x                      # config/robots/<name>.yaml, or a path to a robot YAML
    joints: [joint1, joint2, joint3, joint4]
    rate: 1000.0                      # Hz, control / joint_states rate (seed 000 runs: 4000 in lockstep)
    mode: realtime                    # realtime (wall-clock timer) | lockstep (one period per answered state)
    command_timeout: 0.5              # s, lockstep: wait this long for the answering command
    substeps: 0                       # RK4 steps per control period, 0 = auto (step <= 0.5 ms: 2 at 1 kHz;
                                      # dc_motor in lockstep <= 50 us: 5 at 4 kHz)
    initial_positions: [0.0, 0.0, 0.0, 0.0]   # rad, seed 000's initial configuration
    payload: 0.0                      # kg point mass at the end effector (model mismatch)
    motor_model: ideal                # ideal (seed 000) | dc_motor (seed 001 eqs. (1)-(2), (33))
    torque_constant: 1.78             # N·m/A
    current_limit: 3.20917            # A = 1193 × 2.69 mA (XM430 default and maximum)
    bus_watchdog: 25                  # 20 ms units: 0.5 s without a command -> current 0 (XM430 default 0 = off);
                                      # arms with the first accepted command; re-arm with ~/reboot or ~/torque_enable.
                                      # 2.5x the controller's stale_timeout: 100 ms tripped in the stress tests on a
                                      # busy 2-core machine, whose DDS deliveries stalled 100-340 ms now and then
    friction: false                   # viscous + Coulomb friction from the servo config
    quantize: false                   # 2.69 mA goal current, 4096 pulse/rev, 0.229 rpm reports
    overload_time: 1.0                # s at the Current Limit before Hardware Error bit 5
    servo_config: xm430_w350          # config/servos/<name>.yaml, or a path
    diagnostics_rate: 2.0             # Hz
    realtime_priority: 0              # realtime: SCHED_FIFO priority of the period thread, 0 = normal
    time_slice: 0.0005                # s, realtime at normal scheduling: the time slice asked of Linux's fair
                                      # scheduler (>= 6.12, EEVDF): longer than spin_wait + a tick's publish,
                                      # shorter than a CPU-bound process's; 0 = the kernel's default
    spin_wait: 0.0002                 # s, realtime: busy-wait before each sample time (tick within ~5 µs)
