"""Plant (omx_sim_driver.plant): arm + servos integrator, no ROS.

Free fall is checked against an independent Pinocchio ABA + RK4 integration of the same URDF; holding,
joint stops, payload, friction, batch independence and the dc_motor coupling each get their own test.
"""
import numpy as np
import pytest
from helpers.rk4 import rk4

from omx_control.config import config_path
from omx_control.model import load_robot
from omx_sim_driver.plant import Plant
from omx_sim_driver.servo import ConfigError, ServoBank, load_servo_params

ROBOT = load_robot("omx_x")
XM = load_servo_params("xm430_w350")
Q_START = np.array([0.0, -1.0, 1.0, 0.0])


def make_plant(shape=(4,), rate=1000.0, substeps=4, q0=Q_START, motor_model="ideal", **kw):
    servos = ServoBank(XM, shape, motor_model=motor_model)
    return Plant(ROBOT, servos, rate_hz=rate, substeps=substeps, q0=q0, **kw)


def pinocchio_free_fall(q0, duration, h=1e-4):
    """Reference: Pinocchio ABA (τ = 0) + classical RK4 with step h; returns t (K,), q (K, 4) every h, from t = 0."""
    import pinocchio as pin
    model = pin.buildModelFromUrdf(str(config_path("robots", "omx_x.urdf")))
    data = model.createData()
    steps = int(round(duration / h))
    qs, _ = rk4(lambda q, v: pin.aba(model, data, q, v, np.zeros(model.nv)).copy(), q0, np.zeros(model.nv), h, steps)
    return np.arange(steps + 1) * h, np.vstack([np.asarray(q0, float)[None], qs])


@pytest.mark.parametrize("q_start", [Q_START, np.zeros(4)], ids=["issue_pose", "upright"])
def test_free_fall_matches_pinocchio_aba_rk4_within_1e_10_rad(q_start):
    """Seed 000 eq. 44 with τ = 0: the plant (RK4, h = 0.25 ms) against Pinocchio ABA + RK4 (h = 0.1 ms).
    Measured worst |Δq| = 8.0e-13 rad (issue pose, 98 ms to a stop) and 1.9e-12 rad (upright, 256 ms): the
    plant's own RK4 truncation; a second-order integrator at this step would be ~1e-6 rad off."""
    duration = 0.5
    t_ref, q_ref = pinocchio_free_fall(q_start, duration)
    inside = np.all((q_ref >= ROBOT.lower) & (q_ref <= ROBOT.upper), axis=1)
    # until a joint reaches a limit (the last reference sample still inside them)
    t_end = t_ref[np.argmin(inside) - 1] if not inside.all() else duration
    plant = make_plant(q0=q_start)
    errors = []
    while plant.time_s + plant.period_s <= t_end + 1e-12:
        plant.step(np.zeros(4))
        k = int(round(plant.time_s / 1e-4))
        errors.append(np.max(np.abs(plant.q - q_ref[k])))
    assert len(errors) >= 50                    # the comparison covered at least 50 ms
    assert max(errors) <= 1e-10
    assert np.max(np.abs(plant.q - q_start)) > 0.05       # it really fell


def test_holding_with_gravity_torque_drifts_less_than_1e_11_rad_in_2_s():
    """τ = G(q) (seed 000 eq. 44 at rest): q̈ = 0, so the arm stays; measured drift 5.8e-14 rad (rounding)."""
    plant = make_plant()
    kt = plant.servos.torque_constant
    for _ in range(2000):
        plant.step(ROBOT.gravity(plant.q) / kt)
    assert np.max(np.abs(plant.q - Q_START)) <= 1e-11


def test_joint_stop_holds_a_falling_joint_exactly_at_its_limit():
    """Plant stop model (module doc): q clamped into [lower, upper] after every substep, the outward velocity
    zeroed, the joint then held: it never passes the limit (measured overshoot 0) and rests on it exactly."""
    # joint2 at -1.4 falls towards its -1.5 stop under gravity with no torque
    q0 = np.array([0.0, -1.4, 0.0, 0.0])
    plant = make_plant(q0=q0)
    worst = 0.0
    for _ in range(1500):
        plant.step(np.zeros(4))
        q = plant.q
        worst = max(worst, np.max(ROBOT.lower - q), np.max(q - ROBOT.upper))
    assert worst <= 0.0
    assert plant.q[1] == ROBOT.lower[1]                                 # resting on the stop
    assert plant.dq[1] == 0.0


def test_joint_stop_reduced_dynamics_let_the_free_joints_move():
    # joint2 pinned on its stop: the other joints must still obey the reduced dynamics (joint4 swings)
    q0 = np.array([0.0, -1.5, 0.0, 0.0])
    plant = make_plant(q0=q0)
    plant.step(np.zeros(4))
    free = np.array([True, False, True, True])
    ddq = ROBOT.forward_dynamics(q0, np.zeros(4), np.zeros(4), free=free)
    T = plant.period_s
    assert plant.q[1] == pytest.approx(-1.5, abs=1e-12)
    # q(T) ≈ q0 + ½ q̈ T² for the free joints (start from rest)
    assert plant.q[[0, 2, 3]] - q0[[0, 2, 3]] == pytest.approx(0.5 * ddq[[0, 2, 3]] * T ** 2, rel=1e-2, abs=1e-10)


def test_joint_stop_releases_when_pushed_back_inward():
    q0 = np.array([0.0, -1.5, 0.0, 0.0])
    plant = make_plant(q0=q0)
    push = np.zeros(4)
    push[1] = 2.0                              # 3.56 N·m inward on joint2, more than gravity
    for _ in range(100):
        plant.step(push)
    assert plant.q[1] > -1.5 + 0.05


def test_batch_of_arms_equals_single_arm_runs():
    q0 = np.array([[0.0, -1.0, 1.0, 0.0], [0.3, 0.2, -0.4, 0.5], [0.0, -1.4, 0.0, 0.0]])
    goals = np.array([[0.0, 0.0, 0.0, 0.0], [0.5, -0.2, 0.1, 0.05], [0.0, 0.0, 0.0, 0.0]])
    batch = make_plant(shape=(3, 4), q0=q0)
    singles = [make_plant(q0=q0[b]) for b in range(3)]
    for _ in range(300):
        batch.step(goals)
        for b, p in enumerate(singles):
            p.step(goals[b])
    for b, p in enumerate(singles):
        np.testing.assert_array_equal(batch.q[b], p.q)
        np.testing.assert_array_equal(batch.dq[b], p.dq)


def test_payload_adds_gravity_load():
    plant = make_plant(payload_kg=0.5)
    kt = plant.servos.torque_constant
    for _ in range(200):
        plant.step(ROBOT.gravity(plant.q) / kt)          # nominal compensation, heavier plant: it sags
    assert np.max(np.abs(plant.q - Q_START)) > 1e-3
    assert plant.robot.payload_kg == 0.5


def test_viscous_and_coulomb_friction_remove_joint1_angular_momentum():
    """Joint1's axis is vertical, so gravity exerts no moment about it: its momentum p1 = (M q̇)_1 changes only
    by the motor torque (zero here) and friction, dp1/dt = −(b q̇1 + F_c sign q̇1); without friction it is
    conserved."""
    q0 = np.array([0.0, 0.3, 0.2, 0.1])
    kt = 1.78
    plant = make_plant(q0=q0, friction=True)
    plant.set_state(q0, [2.0, 0.0, 0.0, 0.0])
    hold = np.array([0.0, *(ROBOT.gravity(q0)[1:] / kt)])
    p0 = (ROBOT.mass_matrix(plant.q) @ plant.dq)[0]
    plant.step(hold)
    p1 = (ROBOT.mass_matrix(plant.q) @ plant.dq)[0]
    expected = -(XM.viscous_nm_s_per_rad * 2.0 + XM.coulomb_nm)
    assert (p1 - p0) / plant.period_s == pytest.approx(expected, rel=0.02)
    for _ in range(1999):
        plant.step(hold)
    assert abs(plant.dq[0]) < 1e-3                         # brought to rest
    free = make_plant(q0=q0)
    free.set_state(q0, [2.0, 0.0, 0.0, 0.0])
    for _ in range(200):
        free.step(hold)
    # measured rel. change 1e-14 over 0.2 s
    assert (ROBOT.mass_matrix(free.q) @ free.dq)[0] == pytest.approx(p0, rel=1e-12, abs=0)


@pytest.mark.parametrize("torque, moves", [(0.15, False), (0.30, True)])
def test_static_friction_holds_a_joint_below_coulomb_and_breaks_away_above(torque, moves):
    """Joint1 at rest, F_c = 0.221 N·m: 0.15 N·m does not move it at all (no creep); 0.30 N·m starts it with
    dp1/dt = 0.30 − 0.221 (momentum about the vertical axis, as above)."""
    q0 = np.array([0.0, 0.3, 0.2, 0.1])
    plant = make_plant(q0=q0, friction=True)
    goal = np.array([torque, *ROBOT.gravity(q0)[1:]]) / 1.78
    plant.step(goal)
    p1 = (ROBOT.mass_matrix(plant.q) @ plant.dq)[0]
    if moves:
        assert p1 / plant.period_s == pytest.approx(torque - XM.coulomb_nm, rel=0.02)
    else:
        for _ in range(499):
            plant.step(goal)
        assert plant.q[0] == 0.0 and plant.dq[0] == 0.0
        assert np.max(np.abs(plant.q - q0)) == 0.0              # the others stick too (net torque 0)


def test_dc_motor_plant_matches_a_stiff_solver_of_seed_001_eqs_1_2_33():
    """The coupled system L İ + R_a I + K_b q̇ = β(I* − I), M q̈ + C q̇ + G = K_m I, solved independently
    with scipy's Radau (stiff, tight tolerances) on the full state (q, q̇, I)."""
    import dataclasses
    from scipy.integrate import solve_ivp
    params = dataclasses.replace(XM, dc_motor=dataclasses.replace(XM.dc_motor, saturate_voltage=False))
    dc = Plant(ROBOT, ServoBank(params, (4,), motor_model="dc_motor"), rate_hz=1000, substeps=4, q0=Q_START)
    goal = ROBOT.gravity(Q_START) / 1.78 + np.array([0.05, 0.05, 0.02, 0.01])
    d = params.dc_motor
    r, ind, kb, beta = d.resistance_ohm, d.inductance_h, d.back_emf_v_s_per_rad, d.current_loop_gain_ohm

    def rhs(_t, x):
        q, dq, i = x[:4], x[4:8], x[8:]
        di = (beta * (goal - i) - r * i - kb * dq) / ind
        return np.concatenate([dq, ROBOT.forward_dynamics(q, dq, 1.78 * i), di])

    duration = 0.2
    ref = solve_ivp(rhs, (0.0, duration), np.concatenate([Q_START, np.zeros(8)]), method="Radau",
                    rtol=1e-10, atol=1e-12, t_eval=np.arange(1, 201) * 1e-3)
    errors = []
    for k in range(200):
        dc.step(goal)
        errors.append(np.max(np.abs(dc.q - ref.y[:4, k])))
    assert np.max(np.abs(dc.q - Q_START)) > 0.02           # it moved
    # measured 4.9e-7 rad, unchanged with the reference at rtol 1e-12: the plant's q̇-held electrical step
    assert max(errors) <= 5e-6


def test_dc_motor_saturated_current_follows_the_speed_torque_line():
    """Goal at the Current Limit with |u| <= 12 V: I = (12 − K_b q̇)/R_a (the motor's speed-torque line), so the
    joint cannot exceed 12/K_b = 5.09 rad/s (48.6 rpm; 46 rpm at 12 V with the friction current)."""
    q0 = np.array([-3.0, 0.3, 0.2, 0.1])
    plant = Plant(ROBOT, ServoBank(XM, (4,), motor_model="dc_motor"), rate_hz=1000, substeps=4, q0=q0)
    hold = np.array([3.0, *(ROBOT.gravity(q0)[1:] / 1.78)])
    d = XM.dc_motor
    speeds, gaps = [], []
    for _ in range(100):
        plant.step(hold)
        dq1, current = plant.dq[0], plant.report()[2][0]
        speeds.append(dq1)
        gaps.append(abs(current - (d.supply_voltage_v - d.back_emf_v_s_per_rad * dq1) / d.resistance_ohm))
    v = d.supply_voltage_v / d.back_emf_v_s_per_rad
    assert max(gaps) < 1e-7                                   # on the line: measured 2.0e-9 A
    assert speeds[0] > 0.1 and max(speeds) <= v * (1 + 1e-9)
    assert speeds[-1] > 0.9 * v


def test_bad_plant_parameters_raise_config_error():
    with pytest.raises(ConfigError, match="rate"):
        make_plant(rate=-1.0)
    with pytest.raises(ConfigError, match="substeps"):
        make_plant(substeps=0)
    with pytest.raises(ConfigError, match="outside the joint limits"):
        make_plant(q0=[0.0, 2.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="payload"):
        make_plant(payload_kg=-1.0)


def test_chain_map_robot_matches_rk4_around_the_public_forward_dynamics():
    """Seed 002's robot (absolute link angles: a chain_map) through the plant's mapped kernel path, against
    classical RK4 written around RobotModel.forward_dynamics (which applies the map itself)."""
    robot = load_robot("chen2003")
    assert robot.chain_map is not None
    servos = ServoBank(XM, (robot.n,))
    plant = Plant(robot, servos, rate_hz=1000.0, substeps=4, q0=[0.2, -0.3])
    goal = np.array([0.3, -0.2])
    tau = servos.torque_constant * goal
    for _ in range(200):
        plant.step(goal)
    qs, _ = rk4(lambda q, dq: robot.forward_dynamics(q, dq, tau), [0.2, -0.3], np.zeros(2), 0.25e-3, 800)
    assert plant.q == pytest.approx(qs[-1], abs=1e-9)
    assert np.max(np.abs(plant.q - [0.2, -0.3])) > 0.01


def test_batch_on_two_threads_equals_one_thread_bit_for_bit():
    rng = np.random.default_rng(3)
    q0 = rng.uniform(ROBOT.lower * 0.8, ROBOT.upper * 0.8, size=(6, 4))
    goals = rng.uniform(-0.5, 0.5, size=(6, 4))
    serial = make_plant(shape=(6, 4), q0=q0)
    threaded = make_plant(shape=(6, 4), q0=q0, threads=2)
    for _ in range(200):
        serial.step(goals)
        threaded.step(goals)
    np.testing.assert_array_equal(serial.q, threaded.q)
    np.testing.assert_array_equal(serial.dq, threaded.dq)


CHEN = load_robot("chen2003")


def chen_into_the_joint1_stop(periods=1000, push=2.0):
    """chen2003 (seed 002's robot, absolute link angles: a chain_map) from θ = (3.0, 3.0) rad at rest, joint 1
    pushed towards its upper stop θ1 = π (chen2003.yaml) with `push` A (3.56 N·m), joint 2 unforced; returns
    (plant, q (K, 2), dq (K, 2)) after every period."""
    plant = Plant(CHEN, ServoBank(XM, (CHEN.n,)), rate_hz=1000.0, substeps=4, q0=[3.0, 3.0])
    qs, dqs = [], []
    for _ in range(periods):
        plant.step(np.array([push, 0.0]))
        qs.append(plant.q)
        dqs.append(plant.dq)
    return plant, np.array(qs), np.array(dqs)


def test_chain_map_robot_stops_at_its_joint_limit_with_the_outward_velocity_zeroed():
    """Plant stop model for a chain_map robot (the same as the OM-X's, held in robot coordinates): after every
    substep θ is clamped into [lower, upper] (chen2003.yaml: θ1 in [−π, π]) and the outward velocity zeroed.
    Pushed outward, joint 1 reaches π (after 0.44 s here), never passes it, and then reads θ1 = π, θ̇1 = 0
    exactly at every period; pushed back inward it leaves the stop."""
    plant, q, dq = chen_into_the_joint1_stop()
    upper = CHEN.upper[0]
    assert upper == pytest.approx(np.pi, rel=0, abs=1e-15)
    contact = int(np.argmax(q[:, 0] >= upper))
    assert 300 < contact < 600                                # it got there (measured period 437)
    assert q[:, 0].max() <= upper                             # never beyond (measured overshoot 0)
    assert np.all(q[contact:, 0] == upper)                    # on the stop from the first contact
    assert np.all(dq[contact:, 0] == 0.0)                     # outward velocity zeroed, every period
    assert dq[contact - 1, 0] > 0.5                           # it arrived moving (measured 0.64 rad/s)
    for _ in range(300):
        plant.step(np.array([-2.0, 0.0]))                     # pushed back inward for 0.3 s
    assert plant.q[0] < upper - 0.03 and plant.dq[0] < 0.0


def test_chain_map_robot_free_joint_follows_the_reduced_dynamics_at_a_stop():
    """Plant module doc: a joint resting on a stop is held and the free joints follow
    M_ff q̈_f = (τ − C q̇ − G)_f. For chen2003 with θ1 held (θ̇1 = θ̈1 = 0) and τ2 = 0, seed 002's model gives
    D22 θ̈2 = D12 θ̇1² sin(θ1 − θ2) = 0: joint 2 coasts at the speed it had at contact. (Before the hold was solved
    in robot coordinates, `dynamics.forward_dynamics_mapped`, it kept accelerating at −0.57 rad/s², the
    unconstrained θ̈2.)"""
    _, q, dq = chen_into_the_joint1_stop()
    contact = int(np.argmax(q[:, 0] >= CHEN.upper[0]))
    assert dq[-1, 1] == pytest.approx(dq[contact + 1, 1], abs=1e-6)
