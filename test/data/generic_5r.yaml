# SYNTHETIC 5-joint robot for the generic-URDF tests (test/test_model_generic_urdf.py, issue 12 item 1): rotated
# joint frames, negative and non-coordinate axes, rotated inertials. Not a real arm; the numbers are arbitrary.
name: generic_5r
description: synthetic 5R chain exercising the generic URDF branches (tests only)
urdf: generic_5r.urdf
joints: [joint1, joint2, joint3, joint4, joint5]
end_effector: end_effector_link
# Tilted gravity (m/s², |g| = 9.81) so that every component of g enters G and dG/dq.
gravity: [1.2, -0.9, -9.6946428506]
torque_limit: [10.0, 10.0, 10.0, 10.0, 10.0]   # N·m (unused by these tests; required by load_robot)
