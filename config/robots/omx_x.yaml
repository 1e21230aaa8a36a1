# OpenMANIPULATOR-X with the ROBOTIS gripper (seed 000). Joint angles q are ROBOTIS URDF angles (the topics'
# angles); the paper's DH angles are theta = theta_offset + theta_sign * q (DESIGN §4), held only here.
name: omx_x
description: OpenMANIPULATOR-X (ROBOTIS) with gripper, humble URDF inertials
urdf: omx_x.urdf
joints: [joint1, joint2, joint3, joint4]
end_effector: end_effector_link
gravity: [0.0, 0.0, -9.81]            # m/s², seed 000 eq. (41): g = 9.81
# Joint limits, rad (URDF <limit> lower/upper; checked against omx_x.urdf by the tests).
lower: [-3.141592653589793, -1.5, -1.5, -1.7]
upper: [3.141592653589793, 1.5, 1.4, 1.97]
velocity_limit: [4.8, 4.8, 4.8, 4.8]  # rad/s, URDF
torque_limit: [4.0, 4.0, 4.0, 4.0]    # N·m, |u| <= 4 (seed 000 §IV.B, "according to the datasheet")
kinematics:
  type: dh_rrrr                        # seed 000 §II.A, eqs. (6)-(24)
  # Exact DH of the URDF chain (PARAMETERS.md): d1 = 0.017 + 0.0595, a2 = sqrt(0.024² + 0.128²),
  # theta0 = atan2(0.128, 0.024); the DH origin sits 0.012 m along +x from the URDF world origin.
  base_offset: [0.012, 0.0, 0.0]       # m
  d1: 0.0765                           # m
  a: [0.0, 0.13023056476879766, 0.124, 0.126]   # m, a1..a4
  alpha1: 1.5707963267948966           # rad; alpha2..4 = 0
  theta_offset: [0.0, 1.3854483767992019, -1.3854483767992019, 0.0]   # rad = theta_init (seed 000 Table I)
  theta_sign: [1.0, -1.0, -1.0, -1.0]  # DH axes 2-4 point along -y
  # Seed 000 Table I as printed (rounded; within 0.5 mm of the exact chain once base_offset is added).
  paper_table1:
    a: [0.0, 0.13, 0.124, 0.126]
    alpha: [1.5707963267948966, 0.0, 0.0, 0.0]
    d: [0.077, 0.0, 0.0, 0.0]
    theta_init: [0.0, 1.3854483767992019, -1.3854483767992019, 0.0]   # arctan(128/24)
