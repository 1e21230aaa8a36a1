# Pelican 2-DOF direct-drive robot: seed 001's numerical example (section 5).
name: pelican
description: Pelican 2-DOF direct-drive arm (Kelly, Santibanez, Loria 2005), vertical plane
urdf: pelican.urdf
joints: [joint1, joint2]
end_effector: end_effector_link
gravity: [0.0, 0.0, -9.8]             # m/s²: g = 9.8 reproduces seed 001's 11.4961 and 0.4591 (eq. 36)
lower: [-3.141592653589793, -3.141592653589793]
upper: [3.141592653589793, 3.141592653589793]
velocity_limit: [10.0, 10.0]          # rad/s (assumed; not given by the seed)
torque_limit: [15.0, 4.0]             # N·m, Campa et al. (2004) as quoted by seed 001 §5
kinematics:
  type: planar_2r                      # links of 0.26 m in the x-z plane, normal +y
