# DYNAMIXEL XM430-W350-T in current-control mode (Operating Mode, addr 11 = 0), as simulated by
# omx_sim_driver.servo. Sources: ROBOTIS e-Manual docs/en/dxl/x/xm430-w350.md (numbers collected in
# shared/PARAMETERS.md); k_t from ROBOTIS' open_manipulator_controls (hardware_interface.cpp).
# "assumed" marks values no source gives; the reasoning is next to each.
model: XM430-W350-T
operating_mode: 0                      # current control

# Raw units of the control table (the only place they are defined; servo.py converts with them).
units:
  current_a_per_lsb: 2.69e-3           # Goal/Present Current, 2.69 mA per LSB
  position_pulses_per_rev: 4096        # Present Position, 0.088 deg per pulse
  position_center_pulse: 2048          # raw value of the URDF zero angle (ROBOTIS convention)
  velocity_rpm_per_lsb: 0.229          # Present Velocity
  bus_watchdog_s_per_lsb: 0.020        # Bus Watchdog (addr 98), 20 ms units

torque_constant_nm_per_a: 1.78         # k_t at the output shaft (ROBOTIS' ROS 1 controller)
current_limit_lsb: 1193                # Current Limit (addr 38), default = max = 3.209 A
current_limit_max_lsb: 1193            # the register's range
bus_watchdog_max_lsb: 127              # Bus Watchdog range 1..127, 0 = off
overload_time_s: 1.0                   # assumed: the e-Manual gives no figure for the overload detector
shutdown_mask: 52                      # Shutdown (addr 63) default: bits 2 (overheat), 4 (shock), 5 (overload)
gear_ratio: 353.5                      # for reference only (all values below are at the output shaft)

# Electrical model used by motor_model: dc_motor (seed 001 eqs. (1)-(2), current loop eq. (33)):
#   L dI/dt + R_a I + K_b qdot = u,   tau = K_m I (K_m = torque_constant),   u = beta (I* - I),
# optionally |u| <= supply_voltage. All values refer to the output shaft (gear ratio folded in).
dc_motor:
  # assumed: stall current 2.3 A at 12 V (e-Manual) -> R_a = 12 / 2.3 = 5.217 ohm.
  resistance_ohm: 5.217
  # assumed: not published. The XM430 motor is a small 12 V coreless type; motors of that class
  # have a few hundred microhenry. 0.25 mH gives L/R_a = 48 us.
  inductance_h: 2.5e-4
  # assumed, derived: at 12 V no load (46 rpm = 4.817 rad/s) the current only covers friction; the
  # (unofficial) fit T = 1.769 I - 0.221 of the e-Manual graph puts that at 0.221/1.769 = 0.125 A,
  # so K_b = (12 - 5.217 * 0.125) / 4.817 = 2.356 V.s/rad. K_b > K_m = 1.78 because the output torque
  # constant includes the gear train's losses (K_m / K_b = 0.755, a plausible efficiency for a
  # 353.5:1 spur train); seed 001's lossless K_b = K_m would give 64 rpm at 12 V, not 46.
  back_emf_v_s_per_rad: 2.356
  # assumed: the firmware's current loop gain is not published; seed 001 §4 quotes a commercial
  # driver with r_a = beta = 698 ohm >> R_a. Closed-loop time constant L / (R_a + beta) = 0.36 us.
  current_loop_gain_ohm: 698.0
  supply_voltage_v: 12.0               # the e-Manual's recommended supply
  saturate_voltage: true               # |u| <= supply: the servo cannot exceed its 12 V rail

# Friction, used only when the driver's `friction` parameter is true (off by default, as seed 000).
friction:
  # assumed: the offset of the (unofficial) torque-current fit T = 1.769 I - 0.221 N.m.
  coulomb_nm: 0.221
  # assumed: small; the e-Manual gives no figure.
  viscous_nm_s_per_rad: 0.01
