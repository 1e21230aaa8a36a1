"""Seed 000 §II.B: B, C, G of the systematic Euler–Lagrange derivation against Pinocchio (independent reference)."""
import numpy as np
import pinocchio as pin
import pytest

from omx_control.model import load_robot
from omx_control.model.pinocchio_ref import pinocchio_model
from omx_control.references import PolynomialMove

N_SAMPLES = 1000
TOL = 1e-9


@pytest.fixture(scope="module")
def omx():
    return load_robot("omx_x")


@pytest.fixture(scope="module")
def reference(omx):
    return pinocchio_model(omx)


@pytest.fixture(scope="module")
def samples(omx):
    rng = np.random.default_rng(2024)
    q = rng.uniform(omx.lower, omx.upper, (N_SAMPLES, omx.n))
    dq = rng.uniform(-omx.velocity_limit, omx.velocity_limit, (N_SAMPLES, omx.n))
    return q, dq


def test_eq39_mass_matrix_matches_crba_on_1000_configurations(omx, reference, samples):
    model, data = reference
    q, _ = samples
    b = omx.mass_matrix(q)
    worst = 0.0
    for qi, bi in zip(q, b):
        ref = pin.crba(model, data, qi)
        ref = np.triu(ref) + np.triu(ref, 1).T
        worst = max(worst, np.abs(bi - ref).max())
    assert worst <= TOL


def test_eq48_49_coriolis_times_velocity_matches_rnea_on_1000_samples(omx, reference, samples):
    model, data = reference
    q, dq = samples
    _, c, _ = omx.dynamics_terms(q, dq)
    worst = 0.0
    for qi, dqi, ci in zip(q, dq, c):
        ref = pin.rnea(model, data, qi, dqi, np.zeros(omx.n)) - pin.computeGeneralizedGravity(model, data, qi)
        worst = max(worst, np.abs(ci @ dqi - ref).max())
    assert worst <= TOL


def test_eq47_gravity_matches_pinocchio_on_1000_configurations(omx, reference, samples):
    model, data = reference
    q, _ = samples
    g = omx.gravity(q)
    worst = max(np.abs(gi - pin.computeGeneralizedGravity(model, data, qi)).max() for qi, gi in zip(q, g))
    assert worst <= TOL


def test_eq47_gravity_of_one_configuration_on_its_workspace_equals_the_batch_kernel_and_pinocchio(omx, reference,
                                                                                                 samples):
    """dynamics.gravity_one (the controller's per-sample G, on a workspace made once) = RobotModel.gravity of the
    batch kernel bit for bit, and Pinocchio within TOL, at 1000 configurations with one workspace reused."""
    from omx_control.model import dynamics
    model, data = reference
    q, _ = samples
    ws, g = dynamics.make_workspace(omx.n), np.empty(omx.n)
    batch = omx.gravity(q)
    worst = 0.0
    for qi, gi in zip(q, batch):
        dynamics.gravity_one(qi, *omx._args(), omx.gravity_vector, ws, g)
        np.testing.assert_array_equal(g, gi)
        worst = max(worst, np.abs(g - pin.computeGeneralizedGravity(model, data, qi)).max())
    assert worst <= TOL


def test_eq50_bdot_minus_2c_is_skew_symmetric(omx, samples):
    """Ḃ = Σ_k ∂B/∂q_k q̇_k by central differences along q̇ (step 1e-6 s), then N = Ḃ − 2C, N + Nᵀ = 0."""
    q, dq = samples
    h = 1e-6
    bdot = (omx.mass_matrix(q + h * dq) - omx.mass_matrix(q - h * dq)) / (2 * h)
    c = omx.coriolis(q, dq)
    n_mat = bdot - 2 * c
    # central differences are accurate to ~1e-10 here; the skew part is exact
    assert np.abs(n_mat + np.swapaxes(n_mat, 1, 2)).max() <= 1e-8
    # and exactly (no differences): Ḃ + Ḃᵀ... Ḃ is symmetric, so N + Nᵀ = 2(Ḃ − C − Cᵀ); C + Cᵀ = Ḃ by eq. (49)
    c_sym = c + np.swapaxes(c, 1, 2)
    assert np.abs(c_sym - bdot).max() <= 1e-8


def test_gravity_jacobian_matches_pinocchio_derivatives(omx, reference, samples):
    model, data = reference
    q, _ = samples
    dg = omx.gravity_jacobian(q[:200])
    worst = max(np.abs(d - pin.computeGeneralizedGravityDerivatives(model, data, qi)).max()
                for qi, d in zip(q[:200], dg))
    assert worst <= TOL


def test_forward_dynamics_matches_aba(omx, reference, samples):
    model, data = reference
    q, dq = samples
    tau = np.random.default_rng(1).uniform(-4, 4, q.shape)
    ddq = omx.forward_dynamics(q, dq, tau)
    # accelerations reach 1e4 rad/s² on joint 4 (M44 ≈ 5e-4 kg·m²): compare relative to their size
    worst = max(np.abs(a - pin.aba(model, data, qi, dqi, ti)).max() / max(1.0, np.abs(a).max())
                for qi, dqi, ti, a in zip(q, dq, tau, ddq))
    assert worst <= 1e-12


def test_held_joint_forward_dynamics_is_the_reduced_system(omx, samples):
    """A joint held at a stop (free = False) has q̈ = 0; the free joints satisfy B_ff q̈_f = (τ − Cq̇ − G)_f."""
    q, dq = samples[0][7], samples[1][7]
    tau = np.array([0.5, -1.0, 0.3, 0.1])
    free = np.array([True, False, True, True])
    ddq = omx.forward_dynamics(q, dq, tau, free=free)
    b, c, g = omx.dynamics_terms(q, dq)
    f = free
    expected = np.linalg.solve(b[np.ix_(f, f)], (tau - c @ dq - g)[f])
    assert ddq[1] == 0.0
    assert np.abs(ddq[f] - expected).max() <= 1e-9 * max(1.0, np.abs(expected).max())


def test_single_and_batched_calls_agree(omx, samples):
    q, dq = samples
    b, c, g = omx.dynamics_terms(q[:5], dq[:5])
    for i in range(5):
        bi, ci, gi = omx.dynamics_terms(q[i], dq[i])
        assert np.array_equal(bi, b[i]) and np.array_equal(ci, c[i]) and np.array_equal(gi, g[i])


def test_fig3_verification_trajectory_torques_match_rnea(omx, reference):
    """Seed 000 §IV.A / Fig. 3: 4-5-6-7 move from θ_init to θ_init + (π/4, π/4, −π/4, π/3) (DH angles) in 2 s;
    B θ̈ + C θ̇ + G against Pinocchio RNEA at 1 kHz: ≤ 1e-9 N·m."""
    model, data = reference
    kin = omx.kinematics
    q0 = kin.from_dh(kin.theta_offset)
    q1 = kin.from_dh(kin.theta_offset + np.array([np.pi / 4, np.pi / 4, -np.pi / 4, np.pi / 3]))
    assert np.allclose(q1, [np.pi / 4, -np.pi / 4, np.pi / 4, -np.pi / 3])
    t = np.linspace(0.0, 2.0, 2001)
    qd, dqd, ddqd = PolynomialMove(q0, q1, 2.0).sample(t)
    tau = omx.inverse_dynamics(qd, dqd, ddqd)
    ref = np.array([pin.rnea(model, data, a, b, c) for a, b, c in zip(qd, dqd, ddqd)])
    assert np.abs(tau - ref).max() <= TOL
    assert np.abs(tau).max() > 0.1  # the check is not vacuous: gravity torques of the order of 0.5 N·m


@pytest.mark.parametrize("name", ["pelican", "chen2003"])
def test_two_dof_models_match_pinocchio_in_chain_angles(name):
    robot = load_robot(name)
    model, data = pinocchio_model(robot)
    rng = np.random.default_rng(5)
    for _ in range(50):
        q, dq, ddq = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), rng.uniform(-9, 9, 2)
        qc, dqc = robot.to_chain(q), robot.to_chain(dq)
        tau_chain = pin.rnea(model, data, qc, dqc, robot.to_chain(ddq))
        tau = robot.inverse_dynamics(q, dq, ddq)
        # generalised forces map as τ_θ = Aᵀ τ_q (identity for the Pelican)
        a = np.eye(2) if robot.chain_map is None else robot.chain_map
        assert np.abs(tau - a.T @ tau_chain).max() <= TOL
