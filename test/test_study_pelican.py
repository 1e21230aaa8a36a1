"""Seed 001 on the Pelican: `omx_study pelican` (§5, eqs. 23, 4, 37, 38, Figs. 1–2) and `omx_study robustness`
(Proposition 2, eq. 28), plus the voltage-level law of eq. (11) they run through the DC-motor servo model."""
import json

import numpy as np
import pytest

from omx_control import laws
from omx_control.cli.study import main
from omx_control.model import load_robot
from omx_control.studies import pelican
from omx_sim_driver.servo import ServoBank, load_servo_params

ROBOT = load_robot("pelican")
PARAMS = load_servo_params("pelican_motors")
MOTORS = pelican.load_motors(PARAMS)
# PARAMETERS.md, Pelican (Kelly, Santibáñez, Loría 2005) with g = 9.8
M1, M2, L1, LC1, LC2, G = 6.5225, 2.0458, 0.26, 0.0983, 0.0229, 9.8


def pelican_gravity(q):
    """g(q) of seed 001 eq. (36), written out from the link data."""
    s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
    return np.array([(M1 * LC1 + M2 * L1) * G * s1 + M2 * LC2 * G * s12, M2 * LC2 * G * s12])


@pytest.fixture(scope="module")
def pelican_result(tmp_path_factory):
    return pelican.run_pelican(tmp_path_factory.mktemp("pelican"))


@pytest.fixture(scope="module")
def robustness_result(tmp_path_factory):
    return pelican.run_robustness(tmp_path_factory.mktemp("robustness"))


# ------------------------------------------------------------------------------------------------ eq. (11)
def test_eq11_voltage_law_is_kp_bar_error_minus_kd_bar_velocity_plus_R_Km_inv_gravity():
    q, dq, qd = np.array([0.3, -0.2]), np.array([0.5, -1.0]), np.array([0.6, 0.4])
    kp_v, kd_v = pelican.GAINS_37.kp_v, pelican.GAINS_37.kd_v
    r, km = MOTORS.resistance_ohm, MOTORS.torque_constant
    expected = kp_v * (qd - q) - kd_v * dq + r / km * pelican_gravity(qd)
    volts = laws.pd_desired_gravity_voltage(ROBOT, q, dq, qd, 0.0, 0.0, kp_v, kd_v, km, r)
    assert volts == pytest.approx(expected, rel=1e-12, abs=1e-9)
    batch = laws.pd_desired_gravity_voltage(ROBOT, np.stack([q, q]), np.stack([dq, dq]), qd, 0.0, 0.0,
                                            np.stack([kp_v, kp_v]), kd_v, km, np.stack([r, r]))
    assert batch.shape == (2, 2) and batch[1] == pytest.approx(expected, rel=1e-12, abs=1e-9)


def test_eq11_through_the_eq33_current_loop_gives_the_eq16_torque_with_kp_km_rinv_kp_bar():
    """Comment 3: at rest, the DC motor behind u = β(I* − I) with I* = v/β produces τ = K_p q̃ + g(q_d)."""
    q, qd = np.array([0.1, 0.2]), pelican.GAINS_37.qd
    r, km, beta = MOTORS.resistance_ohm, MOTORS.torque_constant, MOTORS.loop_gain_ohm
    volts = laws.pd_desired_gravity_voltage(ROBOT, q, np.zeros(2), qd, 0.0, 0.0, pelican.GAINS_37.kp_v,
                                            pelican.GAINS_37.kd_v, km, r)
    servos = ServoBank(PARAMS, 2, motor_model="dc_motor")
    servos.write_goal_current(volts / beta)
    for _ in range(10):                                    # 10 ms ≫ L/(R_a + β) ≈ 14 µs
        tau = servos.motor_torque(1e-3, np.zeros(2))
    kp = km / r * pelican.GAINS_37.kp_v
    assert kp == pytest.approx(pelican.PAPER_KP_37, abs=1e-4)              # (14.1143, 3.2780) of §5
    assert tau == pytest.approx(kp * (qd - q) + pelican_gravity(qd), rel=1e-9)


# ------------------------------------------------------------------------------------------------ §5, pelican
def test_seed001_eq23_bounds_and_eq4_kelly_kg_from_the_model(pelican_result):
    bounds = pelican_result.data["bounds"]
    assert bounds["joint1"]["model"] == pytest.approx(12.4143, abs=1e-3)
    assert bounds["joint2"]["model"] == pytest.approx(0.9182, abs=1e-3)
    # measured 23.9104 with g = 9.8 (eq. 36); the paper's 23.94 is Kelly et al.'s, 0.12 % above
    assert bounds["k_g (eq. 4)"]["model"] == pytest.approx(23.9104, abs=1e-3)
    assert bounds["k_g (eq. 4)"]["model"] == pytest.approx(23.94, rel=pelican.KG_TOL_REL)


def test_seed001_gains_37_38_map_to_torque_level_kp_kd_of_comment3(pelican_result):
    gains = pelican_result.data["gains"]
    assert gains["(37)"]["Kp_Nm_rad"] == pytest.approx([14.1143, 3.2780], abs=1e-4)
    assert gains["(38)"]["Kp_Nm_rad"] == pytest.approx([30.0, 30.0], rel=3e-3)      # measured 30.045, 30.076
    assert gains["(38)"]["Kd_Nm_s_rad"] == pytest.approx([7.0, 3.0], rel=0.02)      # measured 7.020, 3.032
    assert gains["(37)"]["eq23_holds"] and not gains["(37)"]["kg_criterion_holds"]
    assert gains["(38)"]["eq23_holds"] and gains["(38)"]["kg_criterion_holds"]
    assert min(gains["(37)"]["Kd_eq13"] + gains["(38)"]["Kd_eq13"]) > 0             # eq. 13


def test_seed001_fig1_asymptotic_convergence_with_both_gain_sets(pelican_result):
    runs = pelican_result.data["runs"]
    for name in ("(37)", "(38)"):
        assert runs[name]["final_error_rad"] <= 1e-3
    assert runs["(38)"]["settling_time_s"] < runs["(37)"]["settling_time_s"]        # "(38) responds faster"


def test_seed001_fig2_peak_torques_within_15_4_and_equal_for_both_sets(pelican_result):
    runs = pelican_result.data["runs"]
    p37, p38 = np.array(runs["(37)"]["peak_torque_Nm"]), np.array(runs["(38)"]["peak_torque_Nm"])
    assert np.all(p37 <= [15.0, 4.0]) and np.all(p38 <= [15.0, 4.0])
    assert p37 == pytest.approx([13.08, 3.18], abs=0.02)
    assert p38 == pytest.approx([13.18, 3.33], abs=0.02)
    assert np.all(np.abs(p37 - p38) / p38 <= 0.10)                                 # measured 0.7 %, 4.3 %


def test_pelican_study_passes_and_writes_figs_1_2(pelican_result):
    assert pelican_result.passed, pelican_result.report()
    names = {f.name for f in pelican_result.files}
    assert {"pelican_figs1_2.csv", "pelican_fig1_errors.png", "pelican_fig2_torques.png"} <= names
    csv = next(f for f in pelican_result.files if f.suffix == ".csv").read_text().splitlines()
    assert len(csv) == 5002 and csv[0].startswith("t_s,err1_37_rad")


# ------------------------------------------------------------------------------------------ Prop. 2, eq. 28
def test_eq28_equilibria_solver_finds_the_three_roots_below_the_bound():
    qd = pelican.QD_UPPER
    kp = pelican.BELOW_BOUND_KP
    roots = pelican.equilibria(ROBOT, kp, qd, pelican_gravity(qd))          # exact compensation: ε g_e = g(q_d)
    assert len(roots) == 3
    for r in roots:
        assert kp * r == pytest.approx(pelican_gravity(qd - r) - pelican_gravity(qd), abs=1e-9)
    assert roots[0] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert pelican.hessian_min_eig(ROBOT, kp, qd, roots[0]) < 0            # eq. 30 not PD: a saddle
    unique = pelican.equilibria(ROBOT, MOTORS.torque_gain(pelican.GAINS_37.kp_v), qd, pelican_gravity(qd))
    assert len(unique) == 1 and unique[0] == pytest.approx([0.0, 0.0], abs=1e-12)


def test_prop2_simulated_final_error_equals_eq28_equilibrium_and_is_unique(robustness_result):
    assert robustness_result.passed, robustness_result.report()
    csv = next(f for f in robustness_result.files if f.suffix == ".csv").read_text().splitlines()
    assert len(csv) == 2002 and csv[0].split(",")[:3] == ["t_s", "err1_case0_rad", "err2_case0_rad"]
    assert any(f.name == "robustness_errors.png" for f in robustness_result.files)
    cases = robustness_result.data["cases"]
    unique = [c for name, c in cases.items() if not name.startswith("below bound")]
    assert len(unique) == 11
    for c in unique:
        assert c["eq23_holds"] and len(c["equilibria_rad"]) == 1
        assert c["sim_minus_solved_rad"] <= 1e-4
    all3 = cases["(37) g_e 1.1 g, K_me 0.9 K_m, R_e 1.1 R"]
    assert all3["epsilon"] == pytest.approx([1.1 / 0.9] * 2, rel=1e-12)
    assert all3["simulated_error_rad"] == pytest.approx([-0.08571, -0.04398], abs=1e-4)
    # a 10 % error in g_e and in R give the same ε g_e(q_d), hence the same equilibrium
    assert cases["(37) g_e = 1.1 g(q_d)"]["simulated_error_rad"] == pytest.approx(
        cases["(37) R_e = 1.1 R"]["simulated_error_rad"], abs=1e-9)
    # Comment 5: with r_a ≫ R_a a 10 % error in R_a is negligible; ignoring R_a (torque control, §4.3) costs 0.8 mrad
    assert max(map(abs, cases["(37) R_ae = 1.1 R_a (Comment 5)"]["simulated_error_rad"])) < 1e-4
    assert cases["(37) R_e = r_a: I* = K_m^-1 tau* (§4.3)"]["simulated_error_rad"] == pytest.approx(
        [0.00081, 0.00020], abs=1e-5)


def test_prop2_below_the_bound_equilibria_are_not_unique_and_the_arm_stops_short(robustness_result):
    below = {name: c for name, c in robustness_result.data["cases"].items() if name.startswith("below bound")}
    assert len(below) == 2
    for c in below.values():
        assert not c["eq23_holds"]
        assert len(c["equilibria_rad"]) == 3 and sum(c["equilibria_within_limits"]) == 2
        assert c["sim_minus_solved_rad"] <= 1e-4
        assert abs(c["simulated_error_rad"][0]) > 0.5                       # measured 0.802 and 1.103 rad
    exact = below["below bound: Kp = (6, 3.278), q_d = (0.8 pi, 0), exact"]
    assert exact["equilibria_stable"][0] is False                          # q̃ = 0 exists but is a saddle
    assert exact["simulated_error_rad"] == pytest.approx([0.80229, 0.05725], abs=1e-4)


# ----------------------------------------------------------------------------------------------------- CLI
def test_omx_study_pelican_json_has_the_table_numbers_and_checks(tmp_path, capsys):
    assert main(["pelican", "--json", "--no-plot", "--duration", "3", "--output-dir", str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["study"] == "pelican" and doc["passed"] is True
    assert doc["results"]["bounds"]["joint1"]["paper"] == 12.4143
    assert doc["results"]["runs"]["(37)"]["final_error_rad"] <= 1e-3
    assert all(c["passed"] for c in doc["checks"]) and len(doc["checks"]) == 17
    assert (tmp_path / "pelican_figs1_2.csv").is_file() and not (tmp_path / "pelican_fig1_errors.png").exists()


def test_omx_study_robustness_bad_argument_exits_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["robustness", "--rate", "0"])
    assert exit_info.value.code == 2
    assert "expected a number > 0" in capsys.readouterr().err
