# Brushed DC motors of seed 001's Pelican example (section 5): Baldor MT-4060 ALYBE (joint 1) and
# MT-4060 BLYBE (joint 2) behind gears N = diag(15, 15), driven by a current ("torque") amplifier
# u = beta (I* - I) with beta = r_a = 698 ohm (seed 001 eq. (33) and §4). Used by omx_sim_driver.servo with
# motor_model: dc_motor; values per joint. "assumed" marks values the seed's OCR text does not give.
#
# Seed 001 defines K_b = K_e N and K_m = N K_a at the joint; K_e = K_a, so K_b = K_m.
model: Baldor MT-4060 (Pelican, seed 001)

motor_side:                            # as printed in seed 001 §5 (motor shaft)
  torque_constant_ka_nm_per_a: [0.573, 0.382]
  back_emf_ke_v_s_per_rad: [0.573, 0.382]     # K_e = K_a
  gear_ratio: [15.0, 15.0]                    # N
  # assumed: the OCR lost the exponent; 12.43e-5 kg.m² is the Baldor catalogue order of magnitude.
  # Seed 001 folds the rotor inertia into M(q) of eq. (2); it is recorded here, not added by the driver.
  rotor_inertia_kg_m2: [12.43e-5, 12.43e-5]

torque_constant_nm_per_a: [8.595, 5.73]       # K_m = N K_a at the joint
# The robot's torque limits 15 and 4 N.m (Campa et al. 2004, quoted by seed 001) as currents: tau / K_m.
current_limit_a: [1.7452, 0.6981]
overload_time_s: 1.0                   # assumed (no overload detector in the seed; kept for the servo model)

dc_motor:
  resistance_ohm: [2.3, 1.2]                  # R_a
  # assumed: the OCR lost the exponent; 9.6 mH and 4.6 mH give L/R_a = 4.2 and 3.8 ms.
  inductance_h: [9.6e-3, 4.6e-3]
  back_emf_v_s_per_rad: [8.595, 5.73]         # K_b = K_e N = K_m
  current_loop_gain_ohm: [698.0, 698.0]       # beta = r_a = 698 ohm
  supply_voltage_v: 0.0                       # not given by the seed: no voltage saturation
  saturate_voltage: false

friction:                              # seed 001's model (2) is frictionless
  coulomb_nm: [0.0, 0.0]
  viscous_nm_s_per_rad: [0.0, 0.0]
