"""XM430-W350-T servo model (omx_sim_driver.servo): raw units, current mode, watchdog, overload, motor models.

Pure unit tests, no ROS. Numbers from the e-Manual (PARAMETERS.md) and seed 001 eqs. (1), (2), (33).
"""
import math

import numpy as np
import pytest

from omx_sim_driver.servo import (ConfigError, RawUnits, ServoBank, dc_current_step, load_servo_params,
                                  servo_params_from_dict)

XM = load_servo_params("xm430_w350")
LSB = 2.69e-3


def bank(**kw):
    params = kw.pop("params", XM)
    return ServoBank(params, kw.pop("shape", (4,)), **kw)


# ------------------------------------------------------------------------------------------- raw units
def test_raw_units_match_the_e_manual():
    u = XM.units
    assert u.raw_to_current(1193) == pytest.approx(3.20917, rel=0, abs=1e-14)   # 1193 × 2.69 mA; measured 4.4e-16
    assert u.current_to_raw(1.0) == 372                          # 1 A / 2.69 mA = 371.7
    assert u.raw_to_position(2048 + 4096) == pytest.approx(2 * math.pi, abs=1e-12)
    assert u.position_to_raw(0.0) == 2048
    assert u.position_to_raw(math.pi / 2) == 2048 + 1024
    assert u.velocity_rad_s_per_lsb == pytest.approx(0.229 * 2 * math.pi / 60, rel=1e-12)   # 0.02398 rad/s
    assert u.velocity_to_raw(4.8) == 200                         # 4.8 rad/s = 200.2 LSB
    assert u.watchdog_window_s(5) == pytest.approx(0.100)


def test_default_current_limit_is_1193_lsb():
    assert ServoBank(XM, (4,)).current_limit_a == pytest.approx(np.full(4, 1193 * LSB))


# --------------------------------------------------------------------------------------- goal current
def test_goal_current_clamped_to_current_limit():
    s = bank()
    s.write_goal_current([5.0, -5.0, 3.0, -3.3])
    assert s.goal_current_a == pytest.approx([1193 * LSB, -1193 * LSB, 3.0, -1193 * LSB], abs=1e-12)


def test_goal_current_clamped_to_a_lower_current_limit():
    s = bank(params=XM.with_overrides(current_limit_a=1.0))
    s.write_goal_current([2.0, -2.0, 0.5, 0.0])
    assert s.goal_current_a == pytest.approx([1.0, -1.0, 0.5, 0.0])


def test_goal_current_quantised_to_2_69_ma_when_quantize():
    s = bank(quantize=True)
    s.write_goal_current([1.0, 0.001, -0.0014, 2.0])
    assert s.goal_current_a == pytest.approx([372 * LSB, 0.0, -1 * LSB, 743 * LSB], abs=1e-12)
    exact = bank()
    exact.write_goal_current([1.0, 0.001, -0.0014, 2.0])
    assert exact.goal_current_a == pytest.approx([1.0, 0.001, -0.0014, 2.0], abs=1e-15)


def test_ideal_torque_is_kt_times_clamped_goal_current():
    s = bank()
    s.write_goal_current([1.0, -0.5, 10.0, 0.0])
    tau = s.motor_torque(1e-3, np.zeros(4))
    assert tau == pytest.approx([1.78, -0.89, 1.78 * 1193 * LSB, 0.0], abs=1e-12)


def test_non_finite_goal_current_refused_per_servo():
    s = bank()
    s.write_goal_current([0.5, 0.5, 0.5, 0.5])
    accepted = s.write_goal_current([np.nan, 1.0, np.inf, -1.0])
    assert accepted.tolist() == [False, True, False, True]
    assert s.goal_current_a == pytest.approx([0.5, 1.0, 0.5, -1.0])


def test_report_at_servo_resolution_when_quantize():
    s = bank(quantize=True)
    s.write_goal_current([0.1, 0.0, 0.0, 0.0])
    s.motor_torque(1e-3, np.zeros(4))
    q, dq, current, effort = s.report([0.001, 0.1, -1.0, 0.0], [0.01, 0.05, -1.0, 0.0])
    step = 2 * math.pi / 4096
    assert q == pytest.approx([step, round(0.1 / step) * step, round(-1.0 / step) * step, 0.0], abs=1e-12)
    vstep = 0.229 * 2 * math.pi / 60
    assert dq == pytest.approx([0.0, 2 * vstep, round(-1.0 / vstep) * vstep, 0.0], abs=1e-12)
    # measured error 0 and 2.8e-17
    assert current[0] == pytest.approx(37 * LSB, rel=1e-14, abs=0)
    assert effort[0] == pytest.approx(1.78 * 37 * LSB, rel=1e-14, abs=0)
    q, dq, current, _ = bank().report([0.001, 0.1, -1.0, 0.0], [0.01, 0.05, -1.0, 0.0])
    assert q[0] == 0.001 and dq[0] == 0.01


def test_torque_disable_zeroes_output_and_enable_restores_it():
    s = bank()
    s.write_goal_current(np.full(4, 1.0))
    assert s.set_torque_enable(False)[0]
    assert s.motor_torque(1e-3, np.zeros(4)) == pytest.approx(np.zeros(4))
    assert s.set_torque_enable(True)[0]
    assert s.motor_torque(1e-3, np.zeros(4)) == pytest.approx(np.full(4, 1.78))


# -------------------------------------------------------------------------------------- bus watchdog
def test_bus_watchdog_trips_when_the_window_elapses():
    s = bank(bus_watchdog=5)                     # 5 × 20 ms = 100 ms
    s.write_goal_current(np.full(4, 1.0))
    trip_step = None
    for k in range(1, 200):
        s.tick(1e-3)
        if trip_step is None and np.all(s.watchdog_register == -1):
            trip_step = k
    assert trip_step == 100
    assert s.goal_current_a == pytest.approx(np.zeros(4))
    assert not s.write_goal_current(np.full(4, 1.0)).any()         # refused until re-armed
    assert s.motor_torque(1e-3, np.zeros(4)) == pytest.approx(np.zeros(4))


def test_bus_watchdog_fed_by_goal_writes_does_not_trip():
    s = bank(bus_watchdog=2)                     # 40 ms
    for _ in range(500):
        s.write_goal_current(np.full(4, 0.2))
        s.tick(1e-3)
    assert np.all(s.watchdog_register == 2)


def test_bus_watchdog_arms_with_the_first_accepted_goal_write():
    """Issue 11: a controller that starts after the driver does not find the watchdog tripped: without a goal
    write the 100 ms window never elapses; from the first accepted write it trips 100 ms later."""
    s = bank(bus_watchdog=5)
    for _ in range(3000):                        # 3 s after start-up, no controller yet
        s.tick(1e-3)
    assert np.all(s.watchdog_register == 5)
    assert s.write_goal_current(np.full(4, 0.5)).all()
    ticks = 0
    while not np.all(s.watchdog_register == -1):
        s.tick(1e-3)
        ticks += 1
    assert ticks == 100 and s.goal_current_a == pytest.approx(np.zeros(4))


def test_bus_watchdog_rearmed_by_torque_enable_and_by_reboot():
    for rearm in ("torque_enable", "reboot"):
        s = bank(bus_watchdog=1)
        s.write_goal_current(np.full(4, 0.1))
        for _ in range(25):
            s.tick(1e-3)
        assert np.all(s.watchdog_register == -1)
        if rearm == "torque_enable":
            assert s.set_torque_enable(True)[0]
        else:
            s.reboot()
        assert np.all(s.watchdog_register == 1)
        for _ in range(25):                      # re-armed: waits for a first write again
            s.tick(1e-3)
        assert np.all(s.watchdog_register == 1)
        assert s.write_goal_current(np.full(4, 0.3)).all()
        assert s.motor_torque(1e-3, np.zeros(4)) == pytest.approx(np.full(4, 0.3 * 1.78))


def test_bus_watchdog_off_never_trips():
    s = bank(bus_watchdog=0)
    for _ in range(3000):
        s.tick(1e-3)
    assert np.all(s.watchdog_register == 0)


# ------------------------------------------------------------------------------------------- overload
def test_overload_after_overload_time_at_the_limit_sets_bit_5_and_torque_off():
    s = bank()
    s.write_goal_current([10.0, 1.0, 0.0, -10.0])
    for _ in range(999):
        s.tick(1e-3)
    assert np.all(s.hardware_error == 0)                          # 0.999 s at the limit: not yet
    s.tick(1e-3)
    assert s.hardware_error.tolist() == [32, 0, 0, 32]            # bit 5 at 1.000 s
    tau = s.motor_torque(1e-3, np.zeros(4))
    assert tau == pytest.approx([0.0, 1.78, 0.0, 0.0])            # shutdown: torque off on 1 and 4
    ok, message = s.set_torque_enable(True)
    assert not ok and "reboot" in message
    s.reboot()
    assert np.all(s.hardware_error == 0) and np.all(s.torque_enabled)
    s.write_goal_current(np.full(4, 1.0))
    assert s.motor_torque(1e-3, np.zeros(4)) == pytest.approx(np.full(4, 1.78))


def test_overload_timer_restarts_when_the_current_leaves_the_limit():
    s = bank(params=XM.with_overrides(overload_time_s=0.1))
    for k in range(300):
        s.write_goal_current(np.full(4, 10.0 if k % 90 else 0.0))   # at the limit 89 ms, then 1 ms off
        s.tick(1e-3)
    assert np.all(s.hardware_error == 0)


# ---------------------------------------------------------------------------------------- dc motor
def dc_params(bank_):
    r, ind, kb, beta, v = bank_._dc
    return r[0], ind[0], kb[0], beta[0], (None if v is None else v[0])


def no_saturation(params):
    import dataclasses
    return dataclasses.replace(params, dc_motor=dataclasses.replace(params.dc_motor, saturate_voltage=False))


def test_dc_motor_current_step_time_constant_is_L_over_R_plus_beta():
    """Seed 001 eqs. (1), (33) with q̇ = 0: I* step -> I(t) = I_ss (1 - exp(-t/τ)), τ = L/(R_a + β)."""
    s = bank(motor_model="dc_motor", params=no_saturation(XM), shape=(1,))
    r, ind, kb, beta, _ = dc_params(s)
    tau_circuit = ind / (r + beta)
    s.write_goal_current([1.0])
    dt = tau_circuit / 50
    t, i = [0.0], [0.0]
    for k in range(1, 1000):            # 20 time constants
        s.motor_torque(dt, np.zeros(1))
        t.append(k * dt)
        i.append(s.present_current_a[0])
    t, i = np.array(t), np.array(i)
    i_ss = beta * 1.0 / (r + beta)
    assert i[-1] == pytest.approx(i_ss, rel=1e-6)
    k63 = np.argmax(i >= i_ss * (1 - math.exp(-1)))
    # linear interpolation of the 63.2 % crossing
    t63 = t[k63 - 1] + (i_ss * (1 - math.exp(-1)) - i[k63 - 1]) / (i[k63] - i[k63 - 1]) * dt
    # the step is the exact exponential and dt = τ/50 puts the crossing on sample 50: measured rel. error 1.5e-15
    assert t63 == pytest.approx(tau_circuit, rel=1e-12, abs=0)
    fit = -np.polyfit(t[1:200], np.log(i_ss - i[1:200]), 1)[0]
    assert 1.0 / fit == pytest.approx(tau_circuit, rel=1e-12, abs=0)         # measured rel. error 7.4e-16


def test_dc_motor_steady_state_includes_back_emf():
    """I_ss = (β I* − K_b q̇) / (R_a + β) (eq. (1) with İ = 0 and eq. (33)), reached stably with dt = 1 ms."""
    s = bank(motor_model="dc_motor", params=no_saturation(XM), shape=(2,))
    r, ind, kb, beta, _ = dc_params(s)
    s.write_goal_current([1.0, 1.0])
    dq = np.array([0.0, 3.0])
    tau = s.motor_torque(1e-3, dq)
    expect = (beta * 1.0 - kb * dq) / (r + beta)
    assert s.present_current_a == pytest.approx(expect, rel=1e-9)
    assert tau == pytest.approx(1.78 * expect, rel=1e-3)           # mean over 1 ms ≈ end value


def with_supply(volts):
    """The XM430 servo config run from another supply voltage (|u| <= volts)."""
    import dataclasses
    return dataclasses.replace(XM, dc_motor=dataclasses.replace(XM.dc_motor, supply_voltage_v=volts))


# e-Manual (PARAMETERS.md, "DYNAMIXEL XM430-W350-T"): stall torque / current and no-load speed at 11.1 V and 14.8 V.
# The YAML's R_a and K_b were fitted to the 12 V figures only (R_a = 12/2.3, K_b from 46 rpm), so these two
# operating points are independent checks of the model. Tolerances: measured deviation of the linear motor
# model from the datasheet, plus ~0.5 point.
DATASHEET_POINTS = [
    # volts, stall A (rel tol; measured), stall N·m (rel tol; measured), no-load rpm (rel tol; measured)
    (11.1, 2.1, 0.02, 3.8, 0.01, 43.0, 0.035),      # measured +1.3 %, −0.34 %, −2.7 %
    (14.8, 2.7, 0.06, 4.8, 0.06, 57.0, 0.01),       # measured +5.1 %, +5.2 %, −0.6 %
]


@pytest.mark.parametrize("volts, stall_a, tol_a, stall_nm, tol_nm, rpm, tol_rpm", DATASHEET_POINTS,
                         ids=["11.1V", "14.8V"])
def test_dc_motor_stall_current_and_torque_match_the_e_manual_at_other_supplies(volts, stall_a, tol_a,
                                                                                stall_nm, tol_nm, rpm, tol_rpm):
    """Seed 001 eqs. (1), (33) with |u| <= supply, q̇ = 0, goal above the Current Limit: the servo's present
    current and output torque against the e-Manual's stall current and stall torque at that supply."""
    s = bank(motor_model="dc_motor", params=with_supply(volts), shape=(1,))
    s.write_goal_current([3.0])                  # clamped to the 3.209 A Current Limit: above the stall current
    for _ in range(10):
        torque = s.motor_torque(1e-3, np.zeros(1))
    assert s.present_current_a[0] == pytest.approx(stall_a, rel=tol_a)
    assert torque[0] == pytest.approx(stall_nm, rel=tol_nm)


@pytest.mark.parametrize("volts, stall_a, tol_a, stall_nm, tol_nm, rpm, tol_rpm", DATASHEET_POINTS,
                         ids=["11.1V", "14.8V"])
def test_dc_motor_no_load_speed_matches_the_e_manual_at_other_supplies(volts, stall_a, tol_a, stall_nm, tol_nm,
                                                                       rpm, tol_rpm):
    """The plant (seed 001 eqs. (1)-(2), (33), friction on) turning the OM-X joint 1 (vertical axis: no gravity
    moment, the arm is its only load) at the Current Limit: it settles at the speed where back-EMF and the
    friction current balance the supply, against the e-Manual's no-load speed at that voltage."""
    from omx_control.model import load_robot
    from omx_sim_driver.plant import Plant
    robot = load_robot("omx_x")
    q0 = np.array([-3.0, 0.3, 0.2, 0.1])
    plant = Plant(robot, ServoBank(with_supply(volts), (4,), motor_model="dc_motor"), rate_hz=1000.0,
                  substeps=4, q0=q0, friction=True)
    goal = np.array([3.0, *(robot.gravity(q0)[1:] / 1.78)])   # joint 1 at the limit, the others hold
    speeds = []
    for _ in range(400):
        plant.step(goal)
        speeds.append(plant.dq[0])
    assert abs(speeds[-1] - speeds[-50]) < 1e-6              # steady (measured change 4e-10 rad/s)
    assert speeds[-1] * 60 / (2 * math.pi) == pytest.approx(rpm, rel=tol_rpm)


def euler_reference(i0, goal, dq, dt, r, ind, kb, beta, v, steps):
    """Independent explicit-Euler integration of L dI/dt = sat(β(I*−I)) − R I − K_b q̇ with tiny steps."""
    h = dt / steps
    i, charge = float(i0), 0.0
    for _ in range(steps):
        u = beta * (goal - i)
        if v is not None:
            u = min(max(u, -v), v)
        charge += i * h
        i += h * (u - r * i - kb * dq) / ind
    return i, charge / dt


@pytest.mark.parametrize("i0, goal, dq", [(0.0, 1.0, 0.0), (1.0, -1.5, 2.0), (2.0, 0.0, -4.0), (0.0, 1.5, 4.0)])
def test_dc_motor_piecewise_exact_step_matches_fine_euler(i0, goal, dq):
    s = bank(motor_model="dc_motor", shape=(1,))
    r, ind, kb, beta, v = dc_params(s)
    dt = 60e-6                                   # long enough to cross the saturation boundary
    i_end, i_mean = dc_current_step(np.array([i0]), goal, dq, dt, r, ind, kb, beta, v)
    ref_end, ref_mean = euler_reference(i0, goal, dq, dt, r, ind, kb, beta, v, steps=600_000)
    assert i_end[0] == pytest.approx(ref_end, abs=2e-4)
    assert i_mean[0] == pytest.approx(ref_mean, abs=2e-4)


# ------------------------------------------------------------------------------------------- config
# Seed 001 §5 as collected in PARAMETERS.md ("Pelican"): Ka = Ke = (0.573, 0.382) N·m/A, N = 15, Ra = (2.3, 1.2) Ω,
# ra = β = 698 Ω, torque limits 15 and 4 N·m; L = (9.6, 4.6) mH is PARAMETERS.md's stated assumption.
PELICAN_KA = np.array([0.573, 0.382])
PELICAN_RA = np.array([2.3, 1.2])
PELICAN_L = np.array([9.6e-3, 4.6e-3])


def test_pelican_motors_joint_constants_are_N_times_motor_constants():
    """Seed 001: K_m = N Ka at the joint (config against the seed's numbers)."""
    p = load_servo_params("pelican_motors")
    # measured rel. error 2.1e-16 (the YAML's 8.595, 5.73 are the products)
    assert p.torque_constant_nm_per_a == pytest.approx(15 * PELICAN_KA, rel=1e-14, abs=0)


def test_pelican_motor_current_follows_seed_001_eqs_1_33_with_the_seeds_constants():
    """Seed 001 eqs. (1), (33): the servo model's steady current I_ss = (β I* − K_b q̇)/(R_a + β) with
    K_b = N Ke = 15 Ka (Ke = Ka) and R_a, β of the seed, and its step response I(t) = I_ss (1 − e^{−t/τ}),
    τ = L/(R_a + β); expected values from the seed's numbers, not from the YAML."""
    p = load_servo_params("pelican_motors")
    s = ServoBank(p, (2,), motor_model="dc_motor")
    s.write_goal_current([0.5, 0.5])
    dq = np.array([0.2, -0.3])
    s.motor_torque(1e-3, dq)                                       # 1 ms = 70 time constants: steady
    steady = (698.0 * 0.5 - 15 * PELICAN_KA * dq) / (PELICAN_RA + 698.0)
    # measured error 0 (same rounding)
    assert s.present_current_a == pytest.approx(steady, rel=1e-13, abs=0)
    fresh = ServoBank(p, (2,), motor_model="dc_motor")
    fresh.write_goal_current([0.5, 0.5])
    tau = PELICAN_L / (PELICAN_RA + 698.0)                         # 13.7 and 6.58 µs
    fresh.motor_torque(tau[0], np.zeros(2))                        # one time constant of joint 1
    expected = 698.0 * 0.5 / (PELICAN_RA + 698.0) * (1.0 - np.exp(-tau[0] / tau))
    # measured rel. error 1.8e-16 (the model's step is the exact exponential)
    assert fresh.present_current_a == pytest.approx(expected, rel=1e-13, abs=0)


def test_pelican_current_limits_give_the_seeds_15_and_4_nm_torque_limits():
    """Seed 001 (Campa et al. 2004): torque limits 15 and 4 N·m; a goal above the Current Limit gives them."""
    s = ServoBank(load_servo_params("pelican_motors"), (2,))
    s.write_goal_current([5.0, -5.0])
    # measured rel. error 6.7e-7 and 2.8e-5 (the YAML's currents are rounded to 0.1 mA)
    assert s.motor_torque(1e-3, np.zeros(2)) == pytest.approx([15.0, -4.0], rel=1e-4)


def test_bad_servo_configuration_raises_config_error_naming_the_problem():
    with pytest.raises(ConfigError, match="unknown servo config"):
        load_servo_params("no_such_servo")
    with pytest.raises(ConfigError, match="torque_constant_nm_per_a"):
        servo_params_from_dict({"current_limit_a": 1.0})
    with pytest.raises(ConfigError, match="resistance_ohm"):
        servo_params_from_dict({"torque_constant_nm_per_a": 1.0, "current_limit_a": 1.0,
                                "dc_motor": {"resistance_ohm": -1, "inductance_h": 1e-3,
                                             "back_emf_v_s_per_rad": 1, "current_loop_gain_ohm": 5}})
    with pytest.raises(ConfigError, match="exceeds the register maximum"):
        XM.with_overrides(current_limit_a=3.5)
    with pytest.raises(ConfigError, match="torque_constant"):
        XM.with_overrides(torque_constant_nm_per_a=0.0)
    with pytest.raises(ConfigError, match="bus_watchdog"):
        ServoBank(XM, (4,), bus_watchdog=128)
    with pytest.raises(ConfigError, match="motor_model"):
        ServoBank(XM, (4,), motor_model="brushless")
    with pytest.raises(ConfigError, match="2 values for 4 joints"):
        ServoBank(load_servo_params("pelican_motors"), (4,))


def test_batch_bank_keeps_arms_independent():
    s = ServoBank(XM, (3, 4), bus_watchdog=1)
    s.write_goal_current(np.array([[1.0] * 4, [2.0] * 4, [5.0] * 4]))
    assert s.motor_torque(1e-3, np.zeros((3, 4)))[:, 0] == pytest.approx([1.78, 3.56, 1.78 * 1193 * LSB])
    assert RawUnits().current_to_raw(s.goal_current_a).tolist()[2] == [1193] * 4
