"""The generic URDF branches and `chain_map` dynamics against Pinocchio's own URDF parser (issue 12, items 1–2).

Item 1. test/data/generic_5r.urdf is a synthetic 5R chain built to reach every branch of model/description.py and
model/dynamics.py that the shipped URDFs leave unused: joint origins with rpy ≠ 0, axes +z, −y, (0.6, 0, 0.8),
−x, −z, rotated `<inertial>` frames with full inertia tensors, massive fixed links (merged into their moving link)
and tilted gravity. The package's model (`load_robot` of test/data/generic_5r.yaml, as any robot) is compared with
`pinocchio.buildModelFromUrdf` of the same file: seed 000 eq. (39) B (crba), eqs. (48)–(49) C
(computeCoriolisMatrix), eq. (47) G and ∂G/∂q, eq. (44) τ (rnea) and q̈ (aba), the end-effector placement, and the
plant's free fall of this chain (the plant's own one-configuration kernel) against an RK4 rollout of aba.
Measured on the 1000 samples (Pinocchio 4.1.0): B 2.8e-16 kg·m², C 9.4e-16, G 4.4e-15 N·m, ∂G/∂q 8.0e-15,
rnea 8.9e-15 N·m, aba 4.9e-15 (relative), placement 1.1e-15; asserted at 1e-9. Negative tests show that a flipped
axis, a dropped rotation or a transposed joint frame is caught by the same checks (by ≥ 6e-5, mostly ≥ 1e-2).

Item 2. Seed 002's robot (config/robots/chen2003.yaml) uses absolute link angles θ, the URDF chain relative ones:
q_chain = A θ (the YAML's `chain_map`), so B_θ = Aᵀ B A, C_θ = Aᵀ C A, G_θ = Aᵀ G and τ_chain = A⁻ᵀ τ_θ
(chen2003.yaml and model/robot.py; PARAMETERS.md gives seed 002's model in absolute angles). Its inverse dynamics
are checked against Pinocchio rnea in test_model_dynamics.py (test_two_dof_models_match_pinocchio_in_chain_angles,
1e-9); here the forward dynamics are checked as their inverse and against Pinocchio aba of the mapped chain, and the
plant's free fall against an RK4 rollout of Pinocchio aba in chain coordinates (the map applied here from the YAML's
numbers, not through `to_chain` / `from_chain`). test/data/chen2003_vertical.yaml is the same robot with gravity in
its plane, so that G_θ = Aᵀ G ≠ 0 is exercised too (the shipped chen2003 is horizontal: G = 0).
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from helpers.rk4 import rk4

from omx_control.config import config_path
from omx_control.model import dynamics as dyn
from omx_control.model import load_robot
from omx_sim_driver.plant import Plant
from omx_sim_driver.servo import ServoBank, load_servo_params

DATA = Path(__file__).resolve().parent / "data"
GENERIC_YAML = DATA / "generic_5r.yaml"
N_SAMPLES = 1000
TOL = 1e-9


def pinocchio_from_yaml(yaml_path):
    """(model, data, spec): Pinocchio's URDF parser on the YAML's URDF, gravity (m/s²) from the YAML's numbers."""
    yaml_path = Path(yaml_path)
    spec = yaml.safe_load(yaml_path.read_text())
    model = pin.buildModelFromUrdf(str((yaml_path.parent / spec["urdf"]).resolve()))
    model.gravity.linear = np.array(spec["gravity"], dtype=float)
    assert tuple(model.names[1:]) == tuple(spec["joints"])
    assert model.nq == model.nv == len(spec["joints"])
    return model, model.createData(), spec


def full(upper_triangle):
    """crba fills the upper triangle only."""
    return np.triu(upper_triangle) + np.triu(upper_triangle, 1).T


@pytest.fixture(scope="module")
def generic():
    return load_robot(GENERIC_YAML)


@pytest.fixture(scope="module")
def reference():
    model, data, _ = pinocchio_from_yaml(GENERIC_YAML)
    return model, data


@pytest.fixture(scope="module")
def samples(generic):
    """1000 states inside the limits: q (rad), q̇ (rad/s, |q̇| ≤ 5), q̈ (±20 rad/s²), τ (±2 N·m); the batch is
    not a multiple of the kernels' chunk width, so the padded last chunk is covered too."""
    rng = np.random.default_rng(1212)
    shape = (N_SAMPLES, generic.n)
    return (rng.uniform(generic.lower, generic.upper, shape),
            rng.uniform(-generic.velocity_limit, generic.velocity_limit, shape),
            rng.uniform(-20.0, 20.0, shape), rng.uniform(-2.0, 2.0, shape))


# ----- worst errors against Pinocchio (shared by the checks and by the negative test) ---------------------------
def mass_matrix_error(robot, ref, q):
    model, data = ref
    return max(np.abs(b - full(pin.crba(model, data, qi))).max() for qi, b in zip(q, robot.mass_matrix(q)))


def coriolis_error(robot, ref, q, dq):
    model, data = ref
    return max(np.abs(c - pin.computeCoriolisMatrix(model, data, qi, vi)).max()
               for qi, vi, c in zip(q, dq, robot.coriolis(q, dq)))


def gravity_error(robot, ref, q):
    model, data = ref
    return max(np.abs(g - pin.computeGeneralizedGravity(model, data, qi)).max() for qi, g in zip(q, robot.gravity(q)))


def gravity_jacobian_error(robot, ref, q):
    model, data = ref
    return max(np.abs(d - pin.computeGeneralizedGravityDerivatives(model, data, qi)).max()
               for qi, d in zip(q, robot.gravity_jacobian(q)))


def inverse_dynamics_error(robot, ref, q, dq, ddq):
    model, data = ref
    return max(np.abs(t - pin.rnea(model, data, qi, vi, ai)).max()
               for qi, vi, ai, t in zip(q, dq, ddq, robot.inverse_dynamics(q, dq, ddq)))


def forward_dynamics_error(robot, ref, q, dq, tau):
    """Relative to the size of q̈: the distal joints reach several 1e3 rad/s² at ±2 N·m."""
    model, data = ref
    return max(np.abs(a - pin.aba(model, data, qi, vi, ti)).max() / max(1.0, np.abs(a).max())
               for qi, vi, ti, a in zip(q, dq, tau, robot.forward_dynamics(q, dq, tau)))


def placement_error(robot, ref, q):
    model, data = ref
    frame = model.getFrameId("end_effector_link")
    pos, rot = robot.frame_placement(q)
    worst = 0.0
    for qi, p, r in zip(q, pos, rot):
        pin.framesForwardKinematics(model, data, qi)
        placement = data.oMf[frame]
        worst = max(worst, np.abs(p - placement.translation).max(), np.abs(r - placement.rotation).max())
    return worst


# ----- item 1: the generic chain ---------------------------------------------------------------------------------
def test_synthetic_urdf_reaches_every_generic_branch(generic, reference):
    """The data really covers what the tests claim: every joint frame rotated (JOINT_ROTATED), axes +z, −y,
    general, −x, −z (description._joint_kinds), every link inertia non-diagonal in the link frame, the fixed
    bracket and tool masses merged (chain mass = Pinocchio's subtree masses), and Pinocchio picked the same joints."""
    model, _ = reference
    rot, neg, general = dyn.JOINT_ROTATED, dyn.JOINT_NEGATIVE, dyn.AXIS_GENERAL
    assert generic.chain.joint_kind.tolist() == [rot | 2, rot | neg | 1, rot | general, rot | neg | 0, rot | neg | 2]
    assert generic.chain.axis[2] == pytest.approx([0.6, 0.0, 0.8], abs=1e-15)
    off_diagonal = generic.chain.inertia[:, [0, 0, 1], [1, 2, 2]]
    assert np.all(np.abs(off_diagonal) > 1e-6)
    # 0.8, 1.2 + 0.15 (bracket), 0.9, 0.6, 0.35 + 0.1 (tool) kg, as Pinocchio's inertias merge them
    assert generic.chain.mass == pytest.approx([0.8, 1.35, 0.9, 0.6, 0.45], abs=1e-12)
    assert [model.inertias[i].mass for i in range(1, 6)] == pytest.approx(generic.chain.mass.tolist(), abs=1e-12)


def test_eq39_mass_matrix_matches_crba_on_1000_configurations(generic, reference, samples):
    """Seed 000 eq. (39), B = Σ m_i N_iᵀN_i + W_iᵀ R_i I_i R_iᵀ W_i, for rotated frames and general axes: ≤ 1e-9
    kg·m² against Pinocchio crba (measured 2.8e-16; B entries up to 0.24 kg·m²)."""
    q = samples[0]
    assert mass_matrix_error(generic, reference, q) <= TOL
    assert np.abs(generic.mass_matrix(q)).max() > 0.1          # not a vacuous comparison


def test_eq48_49_coriolis_matrix_matches_pinocchio_on_1000_samples(generic, reference, samples):
    """Seed 000 eqs. (48)–(49), C from the Christoffel symbols: the matrix itself equals Pinocchio's
    computeCoriolisMatrix (which also satisfies Ḃ = C + Cᵀ) and C q̇ = rnea(q, q̇, 0) − G; ≤ 1e-9 N·m·s/rad
    (measured 9.4e-16; |C| up to 0.69)."""
    model, data = reference
    q, dq = samples[:2]
    assert coriolis_error(generic, reference, q, dq) <= TOL
    c = generic.coriolis(q, dq)
    worst = max(np.abs(ci @ vi - (pin.rnea(model, data, qi, vi, np.zeros(5))
                                  - pin.computeGeneralizedGravity(model, data, qi))).max()
                for qi, vi, ci in zip(q, dq, c))
    assert worst <= TOL
    assert np.abs(c).max() > 0.1


def test_coriolis_vector_of_the_rollout_kernel_matches_rnea_on_1000_samples(generic, reference, samples):
    """dynamics._coriolis_vector (the tuner's rollout plant: h = C q̇ from ∂B/∂q without forming C, seed 000 eqs.
    (48)-(49)) on the generic chain, all 1000 samples as lanes of one chunk: h = rnea(q, q̇, 0) − G of Pinocchio
    ≤ 1e-9 N·m, and equal to the model's C q̇ to rounding (≤ 1e-14 N·m)."""
    model, data = reference
    q, dq = samples[:2]
    c = generic.chain
    ws = dyn._workspace(generic.n, np.empty(len(q)))
    lanes, e, o, cm, iw, jv, pw, db, dv, wk, lo = ws[:11]
    qw, dqw = np.ascontiguousarray(q.T), np.ascontiguousarray(dq.T)
    dyn._frames(lanes, c.joint_kind, c.joint_xyz, c.joint_rot, c.axis, c.com, c.inertia, qw, e, o, cm, iw, ws[13],
                ws[14], ws[15])
    dyn._jacobians(lanes, e, o, cm, iw, jv, pw)
    dyn._mass_matrix_derivative(lanes, c.mass, e, jv, pw, db, dv, wk)
    h = np.empty_like(qw)
    dyn._coriolis_vector(lanes, db, dqw, np.empty((generic.n, generic.n, len(q))), h)
    want = np.array([pin.rnea(model, data, qi, vi, np.zeros(5)) - pin.computeGeneralizedGravity(model, data, qi)
                     for qi, vi in zip(q, dq)])
    assert np.abs(h.T - want).max() <= TOL
    assert np.abs(h.T - np.einsum("nij,nj->ni", generic.coriolis(q, dq), dq)).max() <= 1e-14
    assert np.abs(want).max() > 0.1


def test_eq47_gravity_matches_pinocchio_under_tilted_gravity(generic, reference, samples):
    """Seed 000 eq. (47), G = −Σ m_i N_iᵀ g with g = (1.2, −0.9, −9.69) m/s²: ≤ 1e-9 N·m against
    computeGeneralizedGravity (measured 4.4e-15; |G| up to 6.6 N·m)."""
    q = samples[0]
    assert gravity_error(generic, reference, q) <= TOL
    assert np.abs(generic.gravity(q)).max() > 1.0


def test_gravity_jacobian_matches_pinocchio_derivatives_and_differences(generic, reference, samples):
    """∂G/∂q (seed 001's k_g, eq. 23) against computeGeneralizedGravityDerivatives at 1e-9 N·m/rad (measured
    8.0e-15), against central differences of Pinocchio's G (step 1e-6 rad) at 1e-6 (measured 1.4e-9, the
    differences' own rounding), and symmetric (G = ∂V/∂q; measured exactly 0)."""
    model, data = reference
    q = samples[0]
    assert gravity_jacobian_error(generic, reference, q) <= TOL
    dg = generic.gravity_jacobian(q[:100])
    h = 1e-6
    worst = 0.0
    for qi, d in zip(q[:100], dg):
        for k in range(5):
            step = np.zeros(5)
            step[k] = h
            column = (pin.computeGeneralizedGravity(model, data, qi + step)
                      - pin.computeGeneralizedGravity(model, data, qi - step)) / (2 * h)
            worst = max(worst, np.abs(d[:, k] - column).max())
    assert worst <= 1e-6
    assert np.abs(dg - np.swapaxes(dg, 1, 2)).max() <= 1e-12
    assert np.abs(dg).max() > 1.0


def test_eq44_inverse_dynamics_matches_rnea_on_1000_samples(generic, reference, samples):
    """Seed 000 eq. (44), τ = B q̈ + C q̇ + G: ≤ 1e-9 N·m against rnea (measured 8.9e-15)."""
    q, dq, ddq, _ = samples
    assert inverse_dynamics_error(generic, reference, q, dq, ddq) <= TOL


def test_eq44_forward_dynamics_matches_aba_on_1000_samples(generic, reference, samples):
    """Eq. (44) solved for q̈ = B⁻¹(τ − C q̇ − G): ≤ 1e-9 relative to max(1, |q̈|) against aba (measured 4.9e-15;
    |q̈| up to 2.4e3 rad/s²)."""
    q, dq, _, tau = samples
    assert forward_dynamics_error(generic, reference, q, dq, tau) <= TOL


def test_end_effector_placement_matches_pinocchio_frame(generic, reference, samples):
    """The URDF chain's forward kinematics (rotated mount, joint and end-effector frames): end_effector_link's
    position (m) and rotation against Pinocchio's oMf ≤ 1e-9 (measured 1.1e-15)."""
    assert placement_error(generic, reference, samples[0]) <= TOL


def test_single_configuration_calls_match_pinocchio_and_the_batch_rows(generic, reference, samples):
    """One configuration runs the compact L = 1 kernels (ONE_LANE), a batch the lane kernels: both against
    Pinocchio at 1e-9 (B, C, G, ∂G/∂q, rnea, aba, placement), and bit-identical to each other (dynamics.py)."""
    model, data = reference
    q, dq, ddq, tau = (s[:40] for s in samples)
    b, c, g = generic.dynamics_terms(q, dq)
    dg, tq = generic.gravity_jacobian(q), generic.inverse_dynamics(q, dq, ddq)
    acc = generic.forward_dynamics(q, dq, tau)
    pos, rot = generic.frame_placement(q)
    frame = model.getFrameId("end_effector_link")
    for i in range(len(q)):
        bi, ci, gi = generic.dynamics_terms(q[i], dq[i])
        one = dict(b=bi, c=ci, g=gi, dg=generic.gravity_jacobian(q[i]),
                   tau=generic.inverse_dynamics(q[i], dq[i], ddq[i]), acc=generic.forward_dynamics(q[i], dq[i], tau[i]))
        pi, ri = generic.frame_placement(q[i])
        pin.framesForwardKinematics(model, data, q[i])
        assert np.abs(one["b"] - full(pin.crba(model, data, q[i]))).max() <= TOL
        assert np.abs(one["c"] - pin.computeCoriolisMatrix(model, data, q[i], dq[i])).max() <= TOL
        assert np.abs(one["g"] - pin.computeGeneralizedGravity(model, data, q[i])).max() <= TOL
        assert np.abs(one["dg"] - pin.computeGeneralizedGravityDerivatives(model, data, q[i])).max() <= TOL
        assert np.abs(one["tau"] - pin.rnea(model, data, q[i], dq[i], ddq[i])).max() <= TOL
        assert (np.abs(one["acc"] - pin.aba(model, data, q[i], dq[i], tau[i])).max()
                <= TOL * max(1.0, np.abs(one["acc"]).max()))
        assert np.abs(pi - data.oMf[frame].translation).max() <= TOL
        assert np.abs(ri - data.oMf[frame].rotation).max() <= TOL
        for key, batch in dict(b=b[i], c=c[i], g=g[i], dg=dg[i], tau=tq[i], acc=acc[i]).items():
            np.testing.assert_array_equal(one[key], batch, err_msg=key)
        np.testing.assert_array_equal(pi, pos[i])
        np.testing.assert_array_equal(ri, rot[i])


# Deliberately wrong models: one URDF edit each (a flipped axis sign, a dropped joint or inertial rotation).
MUTATIONS = {
    "joint2_axis_0_1_0": ('<axis xyz="0 -1 0"/>', '<axis xyz="0 1 0"/>'),
    "joint3_axis_flipped": ('<axis xyz="0.6 0 0.8"/>', '<axis xyz="-0.6 0 -0.8"/>'),
    "joint3_axis_one_component_flipped": ('<axis xyz="0.6 0 0.8"/>', '<axis xyz="0.6 0 -0.8"/>'),
    "joint4_axis_1_0_0": ('<axis xyz="-1 0 0"/>', '<axis xyz="1 0 0"/>'),
    "joint5_axis_0_0_1": ('<axis xyz="0 0 -1"/>', '<axis xyz="0 0 1"/>'),
    "joint4_origin_rpy_dropped": ('rpy="0.6 -0.1 0.05"', 'rpy="0 0 0"'),
    "link3_inertial_rpy_dropped": ('rpy="0.5 0.3 -0.6"', 'rpy="0 0 0"'),
    "bracket_inertial_rpy_dropped": ('rpy="0.15 -0.25 0.45"', 'rpy="0 0 0"'),
}


@pytest.mark.parametrize("mutation", sorted(MUTATIONS))
def test_a_wrong_model_fails_the_same_checks(mutation, reference, samples, tmp_path):
    """The checks above can fail: the package loading a URDF with one sign or rotation wrong, compared with
    Pinocchio on the correct one by the same error functions, misses by ≥ 1e-5 (10⁴ × TOL). Measured worst
    errors on 100 samples: the smallest is the bracket's inertial rotation (B 5.9e-5, rnea 1.8e-3, aba 1.6e-3);
    the axis and joint-rpy edits miss B by 9e-3 … 0.19 and G by 0.16 … 13 N·m. An inertial rotation does not move
    a COM, so G and the placement stay exact there (which shows that the edit is the one intended)."""
    old, new = MUTATIONS[mutation]
    text = (DATA / "generic_5r.urdf").read_text()
    assert text.count(old) == 1
    (tmp_path / "wrong.urdf").write_text(text.replace(old, new))
    spec = yaml.safe_load(GENERIC_YAML.read_text())
    spec["urdf"] = "wrong.urdf"
    (tmp_path / "wrong.yaml").write_text(yaml.safe_dump(spec))
    wrong = load_robot(tmp_path / "wrong.yaml")
    q, dq, ddq, tau = (s[:100] for s in samples)
    errors = {"B": mass_matrix_error(wrong, reference, q), "C": coriolis_error(wrong, reference, q, dq),
              "rnea": inverse_dynamics_error(wrong, reference, q, dq, ddq),
              "aba": forward_dynamics_error(wrong, reference, q, dq, tau)}
    # every mutation changes the inertia seen by B (so rnea and aba too); the kinematic ones also move G
    for name in ("B", "rnea", "aba"):
        assert errors[name] >= 1e-5, (name, errors)
    if "inertial" in mutation:
        assert gravity_error(wrong, reference, q) <= TOL and placement_error(wrong, reference, q) <= TOL
    else:
        assert gravity_error(wrong, reference, q) >= 1e-3
        assert placement_error(wrong, reference, q) >= 1e-3


def test_a_transposed_joint_rotation_fails_the_same_checks(generic, reference, samples):
    """The kernel-level slip a URDF edit cannot express: every joint frame rotation used transposed (Rᵀ for R).
    Measured misses: B 0.19 kg·m², G 8.9 N·m, rnea 14 N·m."""
    chain = generic.chain
    wrong = replace(generic, chain=replace(chain, joint_rot=np.ascontiguousarray(np.swapaxes(chain.joint_rot, 1, 2))))
    q, dq, ddq, _ = (s[:100] for s in samples)
    assert mass_matrix_error(wrong, reference, q) >= 1e-3
    assert gravity_error(wrong, reference, q) >= 1e-3
    assert inverse_dynamics_error(wrong, reference, q, dq, ddq) >= 1e-3


# ----- item 2: chain_map (seed 002's absolute link angles) -------------------------------------------------------
CHAIN_MAP_ROBOTS = {"chen2003": config_path("robots", "chen2003.yaml"),
                    "chen2003_vertical": DATA / "chen2003_vertical.yaml"}


def chain_map_from_yaml(yaml_path):
    """A of q_chain = A θ, from the YAML's own numbers."""
    return np.array(yaml.safe_load(Path(yaml_path).read_text())["chain_map"], dtype=float)


def test_chen2003_yaml_and_test_variant_share_the_map_and_urdf():
    """The vertical variant differs from the shipped chen2003 only by its gravity vector."""
    shipped, variant = (load_robot(p) for p in CHAIN_MAP_ROBOTS.values())
    assert np.array_equal(chain_map_from_yaml(CHAIN_MAP_ROBOTS["chen2003"]), [[1.0, 0.0], [-1.0, 1.0]])
    assert np.array_equal(shipped.chain_map, variant.chain_map)
    assert shipped.urdf_path == variant.urdf_path
    assert np.array_equal(shipped.lower, variant.lower) and np.array_equal(shipped.upper, variant.upper)
    assert shipped.gravity_vector.tolist() == [0.0, 0.0, -9.81] and variant.gravity_vector.tolist() == [0.0, -9.81, 0.0]


def chain_map_states(robot, num, seed):
    rng = np.random.default_rng(seed)
    return (rng.uniform(robot.lower, robot.upper, (num, 2)),
            rng.uniform(-robot.velocity_limit, robot.velocity_limit, (num, 2)),
            rng.uniform(-robot.torque_limit, robot.torque_limit, (num, 2)))


@pytest.mark.parametrize("name", sorted(CHAIN_MAP_ROBOTS))
def test_chain_map_forward_dynamics_inverts_the_pinocchio_checked_inverse_dynamics(name):
    """Eq. (44) in θ: inverse_dynamics(θ, θ̇, forward_dynamics(θ, θ̇, τ)) = τ, i.e. Aᵀ B A θ̈ + Aᵀ C A θ̇ + Aᵀ G = τ
    with θ̈ = A⁻¹ B⁻¹ (A⁻ᵀ τ − C A θ̇ − G): ≤ 1e-9 relative to max(1, |τ|) on 1000 batched and 50 single states
    (measured 1.8e-15 chen2003, 7.1e-15 vertical). A round trip cannot see a wrong map by itself (B, C, G and the
    solve share it): the next test and the free fall compare with Pinocchio."""
    robot = load_robot(CHAIN_MAP_ROBOTS[name])
    q, dq, tau = chain_map_states(robot, 1000, 7)
    back = robot.inverse_dynamics(q, dq, robot.forward_dynamics(q, dq, tau))
    assert np.max(np.abs(back - tau) / np.maximum(1.0, np.abs(tau).max(axis=1, keepdims=True))) <= TOL
    for qi, vi, ti in zip(q[:50], dq[:50], tau[:50]):
        back = robot.inverse_dynamics(qi, vi, robot.forward_dynamics(qi, vi, ti))
        assert np.abs(back - ti).max() <= TOL * max(1.0, np.abs(ti).max())


@pytest.mark.parametrize("name", sorted(CHAIN_MAP_ROBOTS))
def test_chain_map_dynamics_match_aba_and_rnea_of_the_mapped_chain(name):
    """θ̈ = A⁻¹ aba(A θ, A θ̇, A⁻ᵀ τ) and τ = Aᵀ rnea(A θ, A θ̇, A θ̈) with A from the YAML: ≤ 1e-9 relative to
    max(1, |θ̈|), and 1e-9 N·m (measured aba 4.1e-15 chen2003, 4.9e-15 vertical; rnea 4.3e-14, 5.7e-14 N·m)."""
    path = CHAIN_MAP_ROBOTS[name]
    robot = load_robot(path)
    ref = pinocchio_from_yaml(path)[:2]
    a = chain_map_from_yaml(path)
    q, dq, tau = chain_map_states(robot, 1000, 8)
    assert chain_map_aba_error(robot, ref, a, q, dq, tau) <= TOL
    assert np.abs(robot.forward_dynamics(q, dq, tau)).max() > 1.0
    model, data = ref
    ddq = np.random.default_rng(9).uniform(-50.0, 50.0, q.shape)
    tau_ref = np.array([a.T @ pin.rnea(model, data, a @ qi, a @ vi, a @ ai) for qi, vi, ai in zip(q, dq, ddq)])
    assert np.abs(robot.inverse_dynamics(q, dq, ddq) - tau_ref).max() <= TOL


@pytest.mark.parametrize("name", sorted(CHAIN_MAP_ROBOTS))
@pytest.mark.parametrize("held", [0, 1])
def test_chain_map_held_joint_follows_the_reduced_dynamics_of_pinocchio_terms(name, held):
    """A joint held (free = False: θ̈_i = 0, a joint resting on a stop) is a constraint in robot coordinates: the
    free joint follows (B_θ)_ff θ̈_f = (τ − C_θ θ̇ − G_θ)_f with B_θ = Aᵀ crba(A θ) A and C_θ θ̇ + G_θ =
    Aᵀ rnea(A θ, A θ̇, 0) from Pinocchio (`dynamics.forward_dynamics_mapped`, which the plant integrates): ≤ 1e-9
    relative to max(1, |θ̈|) on 1000 states (measured 3e-15 to 1.2e-14), held joint exactly 0. Holding joint 2 in
    chain coordinates instead (θ̈_c,2 = θ̈2 − θ̈1 = 0) would move it, by up to 15.7 rad/s² here (measured; for
    joint 1 both holds coincide: its chain angle is θ1)."""
    path = CHAIN_MAP_ROBOTS[name]
    robot = load_robot(path)
    model, data = pinocchio_from_yaml(path)[:2]
    a = chain_map_from_yaml(path)
    q, dq, tau = chain_map_states(robot, 1000, 10)
    free = np.ones_like(q, dtype=bool)
    free[:, held] = False
    acc = robot.forward_dynamics(q, dq, tau, free)
    assert np.all(acc[:, held] == 0.0)
    f = 1 - held
    worst = 0.0
    for qi, vi, ti, ai in zip(q, dq, tau, acc):
        b = a.T @ pin.crba(model, data, a @ qi) @ a
        bias = a.T @ pin.rnea(model, data, a @ qi, a @ vi, np.zeros(2))
        worst = max(worst, abs(ai[f] - (ti[f] - bias[f]) / b[f, f]) / max(1.0, abs(ai[f])))
    assert worst <= TOL
    assert np.abs(acc[:, f]).max() > 1.0
    single = robot.forward_dynamics(q[0], dq[0], tau[0], free[0])
    assert np.array_equal(single, acc[0])


def chain_map_aba_error(robot, ref, a, q, dq, tau):
    """Worst |θ̈ − A⁻¹ aba(A θ, A θ̇, A⁻ᵀ τ)| / max(1, |θ̈|) of the robot's forward dynamics."""
    model, data = ref
    a_inv = np.linalg.inv(a)
    return max(np.abs(acc - a_inv @ pin.aba(model, data, a @ qi, a @ vi, a_inv.T @ ti)).max()
               / max(1.0, np.abs(acc).max()) for qi, vi, ti, acc in zip(q, dq, tau, robot.forward_dynamics(q, dq, tau)))


def pinocchio_rk4_in_chain_coordinates(yaml_path, theta0, dtheta0, h, steps, record_every):
    """Reference: classical RK4 (step h s) of Pinocchio aba with zero torque on the URDF chain, started at
    q = A θ0, q̇ = A θ̇0 (A = the YAML's chain_map, identity without one); returns θ, θ̇ = A⁻¹ (q, q̇) every
    `record_every` steps, shapes (steps // record_every, n)."""
    model, data, spec = pinocchio_from_yaml(yaml_path)
    a = np.array(spec["chain_map"], dtype=float) if spec.get("chain_map") is not None else np.eye(model.nv)
    a_inv = np.linalg.inv(a)
    zero = np.zeros(model.nv)
    xs, vs = rk4(lambda x, v: pin.aba(model, data, x, v, zero).copy(), a @ np.asarray(theta0, float),
                 a @ np.asarray(dtheta0, float), h, steps, record_every)
    return xs @ a_inv.T, vs @ a_inv.T


# robot: (YAML, θ0 rad, θ̇0 rad/s). The horizontal chen2003 coasts (G = 0: zero torque moves it only from a moving
# start); the vertical variant and the generic chain (no chain_map: A = I) fall from rest.
FREE_FALLS = {"chen2003": (CHAIN_MAP_ROBOTS["chen2003"], [0.2, -0.3], [2.0, -3.0]),
              "chen2003_vertical": (CHAIN_MAP_ROBOTS["chen2003_vertical"], [0.2, -0.3], [0.0, 0.0]),
              "generic_5r": (GENERIC_YAML, [0.3, -0.5, 0.8, -0.4, 0.6], [0.0] * 5)}


@pytest.mark.parametrize("name", sorted(FREE_FALLS))
def test_plant_free_fall_matches_pinocchio_rk4_of_the_mapped_chain(name):
    """Seed 000 eq. (44) with τ = 0 (B_θ = AᵀBA, C_θ = AᵀCA, G_θ = AᵀG for chen2003): the plant
    (omx_sim_driver.plant.Plant, 1 kHz, 4 RK4 substeps, zero goal current) against the Pinocchio RK4 rollout with
    the same step, 0.3 s: positions ≤ 1e-11 rad and velocities ≤ 1e-10 rad/s. Measured: 7.1e-15 rad, 2.1e-14 rad/s
    (chen2003, coasting); 1.4e-15 rad, 2.9e-15 rad/s (vertical); 1.3e-15 rad, 1.4e-14 rad/s (generic_5r, |q̇| up
    to 15 rad/s). RK4 in chain coordinates agrees with RK4 in θ to rounding because A is constant (RK4 commutes
    with a linear change of variables); a second-order (midpoint) integrator of the same step misses chen2003's
    reference by 4.9e-9 (coasting) and 2.1e-8 rad (vertical), far outside these bounds."""
    path, theta0, dtheta0 = FREE_FALLS[name]
    q_err, dq_err, plant = free_fall_errors(load_robot(path), path, theta0, dtheta0)
    assert q_err <= 1e-11
    assert dq_err <= 1e-10
    assert np.abs(plant.q - theta0).max() > 0.1          # it really moved
    assert np.abs(plant.dq - dtheta0).max() > 0.1        # and the dynamics, not just θ̇0, shaped the motion


def free_fall_errors(robot, reference_yaml, theta0, dtheta0, periods=300):
    """(worst |θ − θ_ref| rad, worst |θ̇ − θ̇_ref| rad/s, plant) of `robot` in the plant (1 kHz, 4 substeps, zero
    goal current) against the Pinocchio RK4 rollout of `reference_yaml`, sampled every period."""
    servos = ServoBank(load_servo_params("xm430_w350"), (robot.n,))
    plant = Plant(robot, servos, rate_hz=1000.0, substeps=4, q0=theta0, dq0=dtheta0)
    ref_q, ref_dq = pinocchio_rk4_in_chain_coordinates(reference_yaml, theta0, dtheta0, 0.25e-3, 4 * periods, 4)
    assert np.all((ref_q > robot.lower) & (ref_q < robot.upper))     # never at a stop: pure dynamics
    q_err = dq_err = 0.0
    for k in range(periods):
        plant.step(np.zeros(robot.n))
        q_err = max(q_err, np.abs(plant.q - ref_q[k]).max())
        dq_err = max(dq_err, np.abs(plant.dq - ref_dq[k]).max())
    return q_err, dq_err, plant


@pytest.mark.parametrize("name", sorted(CHAIN_MAP_ROBOTS))
def test_a_wrong_chain_map_fails_the_aba_and_free_fall_checks(name, tmp_path):
    """The checks can fail: the same robot with the map transposed (q_chain = Aᵀ θ, i.e. q2 = θ2 read as relative
    and q1 = θ1 − θ2) passes the round trip of eq. (44) but misses Pinocchio's aba of the true map and its free
    fall (measured: aba 13 relative, free fall 0.26 rad in 0.3 s; the true map: 1e-14)."""
    path = CHAIN_MAP_ROBOTS[name]
    spec = yaml.safe_load(path.read_text())
    spec["urdf"] = str((path.parent / spec["urdf"]).resolve())
    spec["chain_map"] = np.array(spec["chain_map"]).T.tolist()
    (tmp_path / "wrong_map.yaml").write_text(yaml.safe_dump(spec))
    wrong = load_robot(tmp_path / "wrong_map.yaml")
    q, dq, tau = chain_map_states(wrong, 200, 8)
    back = wrong.inverse_dynamics(q, dq, wrong.forward_dynamics(q, dq, tau))
    assert np.abs(back - tau).max() <= TOL * np.abs(tau).max()          # self-consistent: the round trip is blind
    assert chain_map_aba_error(wrong, pinocchio_from_yaml(path)[:2], chain_map_from_yaml(path), q, dq, tau) >= 1e-2
    theta0, dtheta0 = FREE_FALLS[name][1:]
    assert free_fall_errors(wrong, path, theta0, dtheta0)[0] >= 1e-3
