"""The five control laws of DESIGN §5 on the OM-X model (seed 000 eq. 54, seed 001, seed 002 eqs. 2/5/7).

Expected torques are built with Pinocchio (`rnea`, `crba`, `computeCoriolisMatrix`, `computeGeneralizedGravity`
on the same URDF, omx_control.model.pinocchio_ref), not with the model calls the laws themselves make.
"""
import numpy as np
import pinocchio as pin
import pytest

from omx_control import laws
from omx_control.model import load_robot
from omx_control.model.pinocchio_ref import pinocchio_model

ROBOT = load_robot("omx_x")
PIN_MODEL, PIN_DATA = pinocchio_model(ROBOT)
KP = np.array([27.2611, 27.9522, 19.1607, 21.2494])   # seed 000 Table III, ISE row
KD = np.array([1.1672, 1.0416, 1.2212, 0.4937])
Q = np.array([0.3, -0.4, 0.5, -0.2])
DQ = np.array([0.2, -0.1, 0.4, 0.3])
QD = np.array([0.5, -0.2, 0.1, 0.3])
DQD = np.array([-0.1, 0.3, 0.2, -0.4])
DDQD = np.array([1.0, -2.0, 0.5, 3.0])


def pin_gravity(q):
    """G(q) N·m by Pinocchio (seed 000 eq. 47)."""
    return pin.computeGeneralizedGravity(PIN_MODEL, PIN_DATA, q).copy()


def pin_inverse_dynamics(q, dq, ddq):
    """M(q) q̈ + C(q, q̇) q̇ + G(q) N·m by Pinocchio's RNEA."""
    return pin.rnea(PIN_MODEL, PIN_DATA, q, dq, ddq).copy()


def pin_mass(q):
    return pin.crba(PIN_MODEL, PIN_DATA, q).copy()


def pin_coriolis(q, dq):
    """Pinocchio's C(q, q̇) (Ṁ − 2C skew; equal to the Christoffel C of seed 000 eqs. 48–49)."""
    return pin.computeCoriolisMatrix(PIN_MODEL, PIN_DATA, q, dq).copy()


def call(name, q=Q, dq=DQ, qd=QD, dqd=DQD, ddqd=DDQD, kp=KP, kd=KD):
    return laws.LAWS[name](ROBOT, q, dq, qd, dqd, ddqd, kp, kd)


def test_registry_holds_the_five_laws_of_design_section5():
    assert set(laws.LAWS) == {"pdgc", "pd_desired_gravity", "pd", "pd_feedforward",
                              "pd_feedforward_desired"}
    with pytest.raises(ValueError, match="unknown control law 'pid'.*pdgc"):
        laws.get_law("pid")


def test_seed000_eq54_pdgc_is_gravity_plus_kp_e_minus_kd_velocity():
    """u = G(θ) + Kp(θd − θ) − Kd θ̇; θ̇d and θ̈d do not enter."""
    expected = pin_gravity(Q) + KP * (QD - Q) - KD * DQ
    # measured |law − Pinocchio| <= 1.7e-16 N·m here and in the next two tests
    assert call("pdgc") == pytest.approx(expected, rel=0, abs=1e-13)
    assert call("pdgc", dqd=np.zeros(4), ddqd=np.zeros(4)) == pytest.approx(expected, rel=0, abs=1e-13)


def test_seed000_eq57_pdgc_at_rest_on_target_only_holds_gravity():
    """At θ = θd, θ̇ = 0 (the equilibrium of eq. 57) the command is exactly G(θ)."""
    u = call("pdgc", q=QD, dq=np.zeros(4))
    assert u == pytest.approx(pin_gravity(QD), rel=0, abs=1e-13)
    assert np.abs(u).max() > 0.05  # the OM-X does need gravity torque there


def test_seed001_pd_desired_gravity_compensates_at_the_goal_pose():
    """u = G(θd) + Kp e − Kd θ̇: gravity evaluated at θd, not at the measured θ."""
    expected = pin_gravity(QD) + KP * (QD - Q) - KD * DQ
    assert call("pd_desired_gravity") == pytest.approx(expected, rel=0, abs=1e-13)
    assert not np.allclose(pin_gravity(QD), pin_gravity(Q), atol=1e-3)


def test_seed002_eq2_pd_has_no_model_terms_and_matches_the_papers_sign_convention():
    """u = Kp e + Kd ė with e = θd − θ equals seed 002's τ = −Kp(θ − θd) − Kv(θ̇ − θ̇d)."""
    paper = -KP * (Q - QD) - KD * (DQ - DQD)
    assert call("pd") == pytest.approx(paper, rel=0, abs=1e-13)


def test_seed002_eq5_pd_feedforward_gives_the_error_dynamics_of_eq6():
    """With u of eq. 5 applied to the arm (Pinocchio ABA), M ë + C ė + Kv ė + Kp e = 0 (eq. 6, e = θ − θd;
    M, C by Pinocchio's CRBA and Coriolis matrix)."""
    u = call("pd_feedforward")
    ddq = pin.aba(PIN_MODEL, PIN_DATA, Q, DQ, u).copy()
    e, de, dde = Q - QD, DQ - DQD, ddq - DDQD
    residual = pin_mass(Q) @ dde + pin_coriolis(Q, DQ) @ de + KD * de + KP * e
    # measured |residual| = 1.9e-14 N·m (terms of ~1 N·m)
    assert residual == pytest.approx(np.zeros(4), abs=1e-12)


def test_seed002_eq5_is_pd_plus_m_theta_ddot_d_plus_c_theta_dot_d_plus_g():
    """Seed 002 eq. 5 term by term: Kp e + Kd ė + M(θ)θ̈d + C(θ, θ̇)θ̇d + G(θ) with M, C, G by Pinocchio."""
    expected = (KP * (QD - Q) + KD * (DQD - DQ) + pin_mass(Q) @ DDQD + pin_coriolis(Q, DQ) @ DQD
                + pin_gravity(Q))
    # measured |law − Pinocchio| = 1.8e-15 N·m
    assert call("pd_feedforward") == pytest.approx(expected, rel=0, abs=1e-13)


def test_seed002_eq5_on_the_reference_is_the_inverse_dynamics():
    """θ = θd, θ̇ = θ̇d: the PD part vanishes and u = M θ̈d + C θ̇d + G."""
    u = call("pd_feedforward", q=QD, dq=DQD)
    assert u == pytest.approx(pin_inverse_dynamics(QD, DQD, DDQD), rel=0, abs=1e-13)


def test_seed002_eq7_modified_feedforward_depends_on_the_reference_only():
    """u = Kp e + Kd ė + M(θd)θ̈d + C(θd, θ̇d)θ̇d + G(θd): the model part is the reference's own
    inverse dynamics, unchanged when the measured state changes."""
    expected = KP * (QD - Q) + KD * (DQD - DQ) + pin_inverse_dynamics(QD, DQD, DDQD)
    assert call("pd_feedforward_desired") == pytest.approx(expected, rel=0, abs=1e-13)
    other = call("pd_feedforward_desired", q=Q + 0.1, dq=DQ - 0.2)
    # measured 8.9e-16 N·m (rounding of the ~3 N·m PD terms)
    assert other - call("pd_feedforward_desired") == pytest.approx(-KP * 0.1 + KD * 0.2, rel=0, abs=1e-13)


def test_saturation_clips_each_joint_to_the_torque_limit():
    """Seed 000 §IV.B: |u| <= 4 N·m."""
    u = np.array([5.0, -7.5, 3.9, -0.1])
    # clipping is exact: equality, not a tolerance
    np.testing.assert_array_equal(laws.saturate(u, 4.0), [4.0, -4.0, 3.9, -0.1])
    np.testing.assert_array_equal(laws.saturate(u, np.array([1.0, 2.0, 3.0, 4.0])), [1.0, -2.0, 3.0, -0.1])
    step = laws.control_torque("pdgc", ROBOT, np.zeros(4), np.zeros(4),
                               np.array([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4]),
                               np.zeros(4), np.zeros(4), KP, KD, 4.0)
    np.testing.assert_array_equal(step, [4.0, -4.0, -4.0, -4.0])  # the paper's π/4 step saturates at t = 0


@pytest.mark.parametrize("name", sorted(laws.LAWS))
def test_batch_of_100_gain_sets_equals_one_by_one(name):
    """A GA population: (100, n) states and gains in one call give the per-individual torques."""
    rng = np.random.default_rng(0)
    batch = 100
    q = Q + 0.2 * rng.standard_normal((batch, 4))
    dq = DQ + 0.2 * rng.standard_normal((batch, 4))
    kp = KP * rng.uniform(0.5, 1.5, (batch, 4))
    kd = KD * rng.uniform(0.5, 1.5, (batch, 4))
    qd = np.broadcast_to(QD, (batch, 4))
    dqd = np.broadcast_to(DQD, (batch, 4))
    ddqd = np.broadcast_to(DDQD, (batch, 4))
    law = laws.LAWS[name]
    together = law(ROBOT, q, dq, qd, dqd, ddqd, kp, kd)
    assert together.shape == (batch, 4)
    for i in (0, 37, 99):
        single = law(ROBOT, q[i], dq[i], QD, DQD, DDQD, kp[i], kd[i])
        assert together[i] == pytest.approx(single, abs=1e-12)


@pytest.mark.parametrize("robot_name", ["omx_x", "chen2003"])
@pytest.mark.parametrize("name", ["pdgc", "pd_desired_gravity", "pd"])
def test_the_node_s_compiled_set_point_law_equals_the_numpy_law_bit_for_bit(name, robot_name):
    """laws.SetPointLaw (the controller's tick: set_point_torque_one, G from dynamics.gravity_one and the tuner's
    set_point_torque_lanes in one compiled call) = saturate(law(...)) exactly (seed 000 eq. 54, seed 001 eq. 11 at
    torque level, seed 002 eq. 2 with θ̇d = 0), at 500 random states inside and beyond the ±4 N·m limit, on the
    OM-X and on seed 002's robot (absolute link angles: G(θ) = Aᵀ G_c(A θ), the chain_map path); `pd` with θ̇d ≠ 0
    is left to the numpy law."""
    from omx_control import laws
    robot = load_robot(robot_name)
    n = robot.n
    rng = np.random.default_rng(7)
    compiled = laws.SetPointLaw(name, robot, 4.0)
    worst = 0.0
    for _ in range(500):
        q, dq, qd = rng.uniform(-1.5, 1.5, n), rng.normal(0.0, 2.0, n), rng.uniform(-1.5, 1.5, n)
        kp, kd = rng.uniform(0.1, 60.0, n), rng.uniform(0.01, 3.0, n)
        expected = laws.saturate(laws.LAWS[name](robot, q, dq, qd, np.zeros(n), np.zeros(n), kp, kd), 4.0)
        got = compiled(q, dq, qd, kp, kd)
        np.testing.assert_array_equal(got, expected)
        worst = max(worst, np.abs(expected).max())
    assert worst == 4.0                                         # the saturation was exercised
    assert compiled.handles(np.zeros(n)) and compiled.handles(np.ones(n)) == (name != "pd")


@pytest.mark.parametrize("name", ["pdgc", "pd_desired_gravity"])
def test_read_only_inputs_reach_the_compiled_kernels_as_the_warm_up_s_array_type(name):
    """Issue 11, the first command within one period: the controller warms its tick up with writable arrays, but its
    reference schedule hands out read-only θd (and message bytes are read-only views). numba keys a specialisation
    on the read-only flag, so the first real tick loaded a second one from the cache (measured: 5-15 ms inside the
    first joint_states callback). SetPointLaw and the model's batch API copy read-only input: after a writable call,
    read-only q, θ̇, θd add no specialisation of set_point_torque_one, set_point_torque_lanes or evaluate_batch,
    with the same torques."""
    from omx_control.model import dynamics
    robot = load_robot("omx_x")
    law = laws.SetPointLaw(name, robot, 4.0)
    q, dq, qd = np.array([0.1, -0.4, 0.3, 0.2]), np.array([0.5, -0.2, 0.1, 0.0]), np.array([0.7, -0.7, -0.7, -0.7])
    kp, kd = np.full(4, 3.0), np.full(4, 0.3)
    writable = law(q, dq, qd, kp, kd)
    robot.gravity(qd)
    before = (len(laws.set_point_torque_one.signatures), len(laws.set_point_torque_lanes.signatures),
              len(dynamics.evaluate_batch.signatures))
    frozen = []
    for x in (q, dq, qd):
        x = x.copy()
        x.flags.writeable = False
        frozen.append(x)
    np.testing.assert_array_equal(law(*frozen, kp, kd), writable)
    np.testing.assert_array_equal(robot.gravity(frozen[2]), robot.gravity(qd))
    assert (len(laws.set_point_torque_one.signatures), len(laws.set_point_torque_lanes.signatures),
            len(dynamics.evaluate_batch.signatures)) == before
