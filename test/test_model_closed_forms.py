"""The 2-DOF models against the closed forms of PARAMETERS.md (seed 001 eq. 36; seed 002 §4)."""
import numpy as np
import pytest

from omx_control.model import load_robot

TOL = 1e-9
RNG = np.random.default_rng(7)
ANGLES = RNG.uniform(-np.pi, np.pi, (200, 2))
RATES = RNG.uniform(-4, 4, (200, 2))

# Pelican (Kelly, Santibáñez, Loría 2005)
L1, LC1, LC2, M1, M2, I1, I2, G = 0.26, 0.0983, 0.0229, 6.5225, 2.0458, 0.1213, 0.0116, 9.8


def pelican_closed_form(q, dq):
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    m11 = M1 * LC1**2 + M2 * (L1**2 + LC2**2 + 2 * L1 * LC2 * c2) + I1 + I2
    m12 = M2 * (LC2**2 + L1 * LC2 * c2) + I2
    m22 = M2 * LC2**2 + I2
    h = M2 * L1 * LC2 * s2  # Christoffel symbols of this B
    c = np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])
    g = np.array([(M1 * LC1 + M2 * L1) * G * np.sin(q[0]) + M2 * LC2 * G * np.sin(q[0] + q[1]),
                  M2 * LC2 * G * np.sin(q[0] + q[1])])
    return np.array([[m11, m12], [m12, m22]]), c, g


def test_seed001_eq36_gravity_coefficients_with_g_9_8():
    """g(q) = [11.4961 sin q1 + 0.4591 sin(q1+q2), 0.4591 sin(q1+q2)] (seed 001 eq. 36)."""
    robot = load_robot("pelican")
    g = robot.gravity(ANGLES)
    q1, q12 = ANGLES[:, 0], ANGLES.sum(axis=1)
    assert np.abs(g[:, 0] - (11.4961 * np.sin(q1) + 0.4591 * np.sin(q12))).max() < 1e-4 * 12
    assert np.abs(g[:, 1] - 0.4591 * np.sin(q12)).max() < 1e-4


def test_pelican_b_c_g_equal_the_closed_forms():
    robot = load_robot("pelican")
    b, c, g = robot.dynamics_terms(ANGLES, RATES)
    for q, dq, bi, ci, gi in zip(ANGLES, RATES, b, c, g):
        eb, ec, eg = pelican_closed_form(q, dq)
        assert np.abs(bi - eb).max() <= TOL
        assert np.abs(ci - ec).max() <= TOL
        assert np.abs(gi - eg).max() <= TOL


def test_seed002_model_in_absolute_angles():
    """M = [[D11, D12 cos(θ1−θ2)], [D12 cos(θ1−θ2), D22]], C θ̇ = [D12 θ̇2² sin(θ1−θ2), −D12 θ̇1² sin(θ1−θ2)],
    D11 = 2.462, D22 = 0.362, D12 = 0.147 kg·m², no gravity (horizontal plane)."""
    robot = load_robot("chen2003")
    b, c, g = robot.dynamics_terms(ANGLES, RATES)
    d11, d22, d12 = 2.462, 0.362, 0.147
    for th, dth, bi, ci, gi in zip(ANGLES, RATES, b, c, g):
        cd, sd = np.cos(th[0] - th[1]), np.sin(th[0] - th[1])
        assert np.abs(bi - np.array([[d11, d12 * cd], [d12 * cd, d22]])).max() <= TOL
        assert np.abs(ci @ dth - np.array([d12 * dth[1] ** 2 * sd, -d12 * dth[0] ** 2 * sd])).max() <= TOL
        assert np.abs(gi).max() <= TOL


def test_payload_adds_a_point_mass_at_the_end_effector():
    """1 kg at the tip of seed 002's arm (l1 = l2 = 0.6 m assumed): D22 grows by m l2², D12 by m l1 l2."""
    robot = load_robot("chen2003")
    loaded = robot.with_payload(1.0)
    th = np.array([0.4, -0.3])
    db = loaded.mass_matrix(th) - robot.mass_matrix(th)
    cd = np.cos(th[0] - th[1])
    assert np.abs(db - np.array([[0.36, 0.36 * cd], [0.36 * cd, 0.36]])).max() <= TOL
    assert robot.with_payload(0.0) is robot
    assert loaded.payload_kg == 1.0


@pytest.mark.parametrize("name", ["omx_x", "pelican", "chen2003"])
def test_mass_matrix_is_symmetric_positive_definite(name):
    robot = load_robot(name)
    lower = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    upper = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    q = RNG.uniform(lower, upper, (300, robot.n))
    b = robot.mass_matrix(q)
    assert np.abs(b - np.swapaxes(b, 1, 2)).max() == 0.0
    assert np.linalg.eigvalsh(b).min() > 0.0
