# TEST VARIANT of config/robots/chen2003.yaml (seed 002's robot, same URDF, same chain_map): gravity in the plane of
# the arm (along -y) instead of along the joint axes, so that G_theta = A^T G is non-zero and a zero-torque run is a
# real free fall (test/test_model_generic_urdf.py, issue 12 item 2). Only the gravity line differs.
name: chen2003_vertical
description: chen2003 with in-plane gravity (tests only)
urdf: ../../config/robots/chen2003.urdf
joints: [joint1, joint2]
end_effector: end_effector_link
gravity: [0.0, -9.81, 0.0]
chain_map: [[1.0, 0.0], [-1.0, 1.0]]
lower: [-3.141592653589793, -6.283185307179586]
upper: [3.141592653589793, 6.283185307179586]
velocity_limit: [10.0, 10.0]
torque_limit: [20.0, 20.0]
kinematics:
  type: planar_2r
