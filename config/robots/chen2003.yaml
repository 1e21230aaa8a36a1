# 2-DOF direct-drive glass-cutting robot of seed 002 (section 4), horizontal plane.
name: chen2003
description: 2-DOF direct-drive glass-cutting robot (Chen, Wang, Chen 2003), horizontal plane
urdf: chen2003.urdf
joints: [joint1, joint2]
end_effector: end_effector_link
gravity: [0.0, 0.0, -9.81]            # along the joint axes: G(theta) = 0
# The paper's coordinates are ABSOLUTE link angles theta = (theta1, theta2); the URDF chain uses relative angles
# q = A theta with q1 = theta1, q2 = theta2 - theta1. Torques map as tau_theta = A^T tau_q.
chain_map: [[1.0, 0.0], [-1.0, 1.0]]
lower: [-3.141592653589793, -6.283185307179586]   # rad, absolute angles (assumed: no stops given)
upper: [3.141592653589793, 6.283185307179586]
velocity_limit: [10.0, 10.0]          # rad/s (assumed)
torque_limit: [20.0, 20.0]            # N·m, "motor maximum torque 20 N·m" (seed 002 §4)
kinematics:
  type: planar_2r                      # links of 0.6 m (assumed) in the x-y plane, normal +z
