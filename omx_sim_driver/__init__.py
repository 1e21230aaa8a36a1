"""omx_sim_driver: the simulated DYNAMIXEL XM430-W350 bus and arm (DESIGN §6).

- `servo`  (middle floor, no ROS): XM430 current mode — raw units, Current Limit, quantisation, Bus Watchdog,
  overload / shutdown, torque enable; motor models `ideal` and `dc_motor` (seed 001 eqs. (1)-(2), (33)).
- `plant`  (middle floor, no ROS): arm + servos integrator, one control period per `step()`, single arm or a
  batch of arms (the GA tuner's rollouts).
- `driver` (middle floor, no ROS): the driver node's logic — command validation, lockstep / realtime timing,
  diagnostics data.
- `node`   (top floor, rclpy): the `omx_driver` node.
"""
