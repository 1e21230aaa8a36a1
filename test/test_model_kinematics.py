"""Seed 000 §II.A: forward kinematics eq. (6) and inverse kinematics eqs. (7)-(24) of the OpenMANIPULATOR-X."""
import numpy as np
import pinocchio as pin
import pytest

from omx_control.model import load_robot

N_SAMPLES = 1000


@pytest.fixture(scope="module")
def omx():
    return load_robot("omx_x")


@pytest.fixture(scope="module")
def configurations(omx):
    return np.random.default_rng(11).uniform(omx.lower, omx.upper, (N_SAMPLES, omx.n))


def test_eq6_fk_matches_urdf_chain_frame_placement_to_1e9_m(omx, configurations):
    model = pin.buildModelFromUrdf(str(omx.urdf_path))
    data = model.createData()
    frame = model.getFrameId("end_effector_link")
    position, pitch = omx.fk(configurations)
    worst_p = worst_pitch = 0.0
    for q, p, th in zip(configurations, position, pitch):
        pin.framesForwardKinematics(model, data, q)
        placement = data.oMf[frame]
        worst_p = max(worst_p, np.abs(placement.translation - p).max())
        # DESIGN §4: pitch = rotation about the arm-plane normal, positive tilting the gripper down:
        # the EE x axis is (cos θ1 cos pitch, sin θ1 cos pitch, −sin pitch)
        x_axis = placement.rotation[:, 0]
        worst_pitch = max(worst_pitch, abs(np.arctan2(-x_axis[2], np.hypot(x_axis[0], x_axis[1])) - th)
                          if abs(th) < np.pi / 2 - 1e-6 else 0.0)
    # measured 1.7e-16 m, 4.4e-16 rad, 8.9e-16 rad
    assert worst_p <= 1e-14
    assert worst_pitch <= 1e-14
    assert np.allclose(pitch, configurations[:, 1:].sum(axis=1), rtol=0, atol=1e-13)


def test_fk_of_upright_pose_is_the_urdf_zero(omx):
    """q = 0 (seed 000 Fig. 1): EE at x = 0.012 + 0.024 + 0.124 + 0.126, z = 0.017 + 0.0595 + 0.128."""
    position, pitch = omx.fk(np.zeros(4))
    assert np.allclose(position, [0.286, 0.0, 0.2045], rtol=0, atol=1e-15)       # measured 5.6e-17 m
    assert pitch == 0.0


def test_table1_rounded_dh_is_within_half_a_millimetre(omx, configurations):
    """Seed 000 Table I (a2 = 0.13, d1 = 0.077) against the exact URDF chain once the base offset is added."""
    kin = omx.kinematics
    table = kin.__class__(kin.base_offset, 0.077, 0.13, 0.124, 0.126, kin.theta_offset, kin.theta_sign)
    exact, _ = omx.fk(configurations)
    rounded, _ = table.fk(configurations)
    # 0.5 mm from d1 (0.077 vs 0.0765) plus up to 0.23 mm from a2 (0.13 vs 0.13023): 0.525 mm at worst here
    assert np.abs(exact - rounded).max() <= 0.55e-3


def test_dh_conversion_round_trip(omx, configurations):
    kin = omx.kinematics
    assert np.allclose(kin.from_dh(kin.to_dh(configurations)), configurations, atol=1e-15)
    # θ2 = θ0 − q2, θ3 = −q3 − θ0, θ4 = −q4 (DESIGN §4)
    th = kin.to_dh(np.array([0.1, 0.2, 0.3, 0.4]))
    theta0 = np.arctan2(0.128, 0.024)
    assert np.allclose(th, [0.1, theta0 - 0.2, -0.3 - theta0, -0.4], atol=1e-15)


def _elbow_of(omx, q):
    return "up" if omx.kinematics.to_dh(q)[2] <= 0.0 else "down"


# The IK's singular set (seed 000 eqs. 7, 16): θ1 = atan2(Y, X) is undefined with the end effector on the joint-1
# axis, and the two elbow branches of eq. (16) merge with the elbow fully stretched or folded (sin θ3 = 0).
SINGULAR_REACH_M = 1e-2        # |horizontal distance of the end effector from the joint-1 axis| <= 1 cm
SINGULAR_SIN_THETA3 = 1e-2     # |sin θ3| <= 0.01: elbow within 0.57° of stretched / folded


def _singular(omx, q):
    kin = omx.kinematics
    dh = kin.to_dh(q)
    reach = kin.a4 * np.cos(dh[1:].sum()) + kin.a3 * np.cos(dh[1] + dh[2]) + kin.a2 * np.cos(dh[1])
    return abs(reach) <= SINGULAR_REACH_M or abs(np.sin(dh[2])) <= SINGULAR_SIN_THETA3, reach


def test_eq7_24_ik_inverts_fk_on_the_matching_branch(omx, configurations):
    """For every q of 1000 uniform over the joint limits and outside the singular set above,
    ik(fk(q), elbow_of(q)) never raises and reaches the pose: |fk(ik) − fk(q)| <= 1e-13 m / rad (measured
    1.3e-15); for q reaching forward (eq. 7's θ1 = atan2(Y, X) is q1's) it returns q itself within 1e-11 rad
    (measured 1.6e-13). Leaning back (reach < 0) the IK may return the mirror pose through the forward azimuth
    (documented in DHKinematics.ik), on the requested elbow branch."""
    position, pitch = omx.fk(configurations)
    forward = backward = 0
    worst_joint = worst_task = 0.0
    for q, p, th in zip(configurations, position, pitch):
        singular, reach = _singular(omx, q)
        if singular:
            continue
        elbow = _elbow_of(omx, q)
        solution = omx.ik(p, th, elbow=elbow)                     # must not raise
        p2, th2 = omx.fk(solution)
        worst_task = max(worst_task, np.abs(p2 - p).max(), abs(np.angle(np.exp(1j * (th2 - th)))))
        assert _elbow_of(omx, solution) == elbow
        if reach > 0:
            worst_joint = max(worst_joint, np.abs(np.angle(np.exp(1j * (solution - q)))).max())
            forward += 1
        else:
            backward += 1
    assert worst_task <= 1e-13
    assert worst_joint <= 1e-11
    assert forward >= 700 and backward >= 200                     # measured 741 and 224 of 1000


def test_ik_solutions_reach_the_target_for_every_reachable_pose(omx, configurations):
    """Whatever branch the IK returns (arm leaning back: θ1 + π), fk(ik(x)) = x. Every pose fk(q) is reached
    on at least one elbow branch (q's own); the other branch may need a joint beyond its limits (the IK then
    says so): 321 of the 600 (pose, elbow) pairs are reached here, 21 poses on both branches."""
    position, pitch = omx.fk(configurations)
    reached = 0
    for p, th in zip(position[:300], pitch[:300]):
        branches = 0
        for elbow in ("up", "down"):
            try:
                q = omx.ik(p, th, elbow=elbow)
            except ValueError as exc:
                assert "limits" in str(exc)
                continue
            p2, th2 = omx.fk(q)
            assert np.abs(p2 - p).max() <= 1e-13                       # measured 1.7e-16 m
            assert abs(np.angle(np.exp(1j * (th2 - th)))) <= 1e-13     # measured 1.1e-15 rad
            reached += 1
            branches += 1
        assert branches >= 1
    assert reached == 321


def test_ik_on_the_base_axis_uses_eq11_or_theta1_zero(omx):
    """cos θ1 = 0 (target on the y axis) needs eq. (11); a target above the base takes θ1 = 0."""
    q = np.array([np.pi / 2, -0.3, 0.2, 0.4])
    p, th = omx.fk(q)
    assert np.allclose(omx.ik(p, th, elbow=_elbow_of(omx, q)), q, rtol=0, atol=1e-13)   # measured 7.2e-16 rad
    above = omx.kinematics.base_offset + np.array([0.0, 0.0, 0.40])
    q_above = omx.ik(above, -np.pi / 2, elbow="up")
    assert q_above[0] == 0.0
    assert np.allclose(omx.fk(q_above)[0], above, rtol=0, atol=1e-14)                   # measured 1.4e-17 m


@pytest.mark.parametrize("position, pitch, reason", [
    ([0.6, 0.0, 0.2], 0.0, "out of reach"),
    ([np.nan, 0.0, 0.2], 0.0, "not finite"),
    ([0.2, 0.0, np.inf], 0.0, "not finite"),
    ([0.2, 0.0, 0.1], np.nan, "not finite"),
])
def test_ik_rejects_unreachable_nan_and_out_of_limit_targets(omx, position, pitch, reason):
    with pytest.raises(ValueError, match=reason):
        omx.ik(position, pitch)


def test_ik_rejects_a_reachable_target_outside_the_joint_limits(omx):
    """fk of q2 = 1.892 rad > 1.5 rad (joint2's upper limit), reaching down in front of the base: the pose
    exists, but every branch needs joint2 past its limit, so the IK must refuse it and say so."""
    q = np.array([0.088, 1.892, -1.509, 2.32])
    p, th = omx.fk(q)
    for elbow in ("up", "down"):
        with pytest.raises(ValueError, match=r"joint2 at 1\.\d+ rad, outside its limits"):
            omx.ik(p, th, elbow=elbow)


def test_ik_rejects_bad_elbow_and_shape(omx):
    with pytest.raises(ValueError, match="elbow"):
        omx.ik([0.2, 0.0, 0.2], 0.0, elbow="sideways")
    with pytest.raises(ValueError, match="3 numbers"):
        omx.ik([0.2, 0.0], 0.0)


@pytest.mark.parametrize("name", ["pelican", "chen2003"])
def test_planar_ik_inverts_fk(name):
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = rng.uniform(-3.0, 3.0, 2)
        chain = robot.to_chain(q)
        if abs(np.sin(chain[1])) < 1e-2 or abs(chain[1]) > np.pi:
            continue
        p, _ = robot.fk(q)
        elbow = "up" if chain[1] >= 0 else "down"
        solution = robot.ik(p, elbow=elbow)
        # measured 7.8e-16 m and 1.3e-14 rad (|sin q2| down to 1e-2)
        assert np.allclose(robot.fk(solution)[0], p, rtol=0, atol=1e-13)
        assert np.allclose(np.angle(np.exp(1j * (robot.to_chain(solution) - chain))), 0.0, rtol=0, atol=1e-12)
