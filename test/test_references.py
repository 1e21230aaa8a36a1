"""References: the 4-5-6-7 polynomial (seed 000 §IV.A), steps, goal_duration moves and
JointTrajectory-style piecewise Hermite interpolation."""
import numpy as np
import pytest

from omx_control.references import (PolynomialMove, StepReference, TrajectoryReference, move_to,
                                    poly4567)


def test_poly4567_boundary_conditions_s0_s1_and_three_derivatives_vanish():
    """s(0)=0, s(1)=1, s', s'' vanish at both ends; s''' too (checked by finite differences)."""
    s, ds, dds = poly4567(np.array([0.0, 1.0]))
    assert s == pytest.approx([0.0, 1.0], abs=1e-15)
    assert ds == pytest.approx([0.0, 0.0], abs=1e-15)
    assert dds == pytest.approx([0.0, 0.0], abs=1e-15)
    # jerk s''' = 840τ − 5040τ² + 8400τ³ − 4200τ⁴ vanishes at both ends: over a one-sided step h
    # the change of s'' is 420 h² (so the difference quotient is 420 h)
    h = 1e-5
    _, _, a = poly4567(np.array([0.0, h, 1.0 - h, 1.0]))
    # measured rel. 4.0e-5 and 3.7e-5 (the next term, −1680 h³, and rounding)
    assert abs(a[1] - a[0]) / h == pytest.approx(420 * h, rel=1e-3)
    assert abs(a[3] - a[2]) / h == pytest.approx(420 * h, rel=1e-3)


def test_poly4567_midpoint_and_peak_velocity():
    """s(½) = ½ by symmetry; peak ds/dτ = 35/16 = 2.1875 at τ = ½."""
    s, ds, dds = poly4567(0.5)
    assert s == pytest.approx(0.5, abs=1e-15)
    assert ds == pytest.approx(35 / 16, abs=1e-12)
    assert dds == pytest.approx(0.0, abs=1e-12)


def test_polynomial_move_scales_derivatives_by_duration():
    """θ̇d = Δ s'(τ)/T, θ̈d = Δ s''(τ)/T² for the move of seed 000's verification trajectory."""
    q0 = np.zeros(4)
    q1 = np.array([np.pi / 4, np.pi / 4, -np.pi / 4, np.pi / 3])
    move = PolynomialMove(q0, q1, 2.0, t0=1.0)
    qd, dqd, ddqd = move.sample(2.0)
    assert qd == pytest.approx(q1 / 2)
    assert dqd == pytest.approx(q1 * 35 / 16 / 2.0)
    qd, dqd, ddqd = move.sample(np.array([0.0, 3.5]))
    assert qd[0] == pytest.approx(q0) and qd[1] == pytest.approx(q1)
    assert np.all(dqd == 0) and np.all(ddqd == 0)


def test_step_reference_is_constant_with_zero_derivatives():
    step = StepReference([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4])
    qd, dqd, ddqd = step.sample(np.linspace(0, 1, 5))
    assert qd.shape == (5, 4)
    assert qd[3] == pytest.approx([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4])
    assert not dqd.any() and not ddqd.any()


def test_goal_duration_zero_is_step_positive_is_4567_move():
    q0, q1 = np.zeros(2), np.array([1.0, -1.0])
    assert isinstance(move_to(q0, q1, 0.0, 5.0), StepReference)
    move = move_to(q0, q1, 0.5, 5.0)
    assert isinstance(move, PolynomialMove)
    assert move.sample(5.25)[0] == pytest.approx([0.5, -0.5])
    with pytest.raises(ValueError, match=">= 0"):
        move_to(q0, q1, -1.0)


def test_quintic_hermite_hits_points_with_given_velocities_and_accelerations():
    """Positions+velocities+accelerations: the reference passes each point with its θ̇ and θ̈."""
    times = [0.5, 1.0, 2.0]
    pos = [[0.2, -0.1], [0.5, 0.3], [0.0, 0.0]]
    vel = [[0.4, 0.0], [-0.2, 0.6], [0.0, 0.0]]
    acc = [[0.0, 1.0], [2.0, -1.0], [0.0, 0.0]]
    traj = TrajectoryReference(times, pos, vel, acc, t0=10.0)
    assert traj.degree == 5
    for k, t in enumerate(times):
        qd, dqd, ddqd = traj.sample(10.0 + t - 1e-12)
        # sampled 1e-12 s early: measured 6.0e-13 rad, 2.0e-12 rad/s, 1.7e-10 rad/s² (θ̇, θ̈, jerk × 1e-12 s)
        assert qd == pytest.approx(pos[k], rel=0, abs=1e-11)
        if k:  # inside segment k-1 at its end
            assert dqd == pytest.approx(vel[k], rel=0, abs=1e-10)
            assert ddqd == pytest.approx(acc[k], rel=0, abs=1e-8)


def test_quintic_hermite_derivatives_are_consistent():
    """θ̇d and θ̈d are the time derivatives of θd (central differences inside segments)."""
    traj = TrajectoryReference([1.0, 2.0], [[0.0], [1.0]], [[1.0], [0.0]], [[0.0], [3.0]])
    t = np.linspace(1.05, 1.95, 7)
    h = 1e-6
    qp, dqp, _ = traj.sample(t + h)
    qm, dqm, _ = traj.sample(t - h)
    _, dq, ddq = traj.sample(t)
    # measured 2.3e-10 and 1.9e-9 (h² truncation + rounding eps/h)
    assert (qp - qm) / (2 * h) == pytest.approx(dq, rel=0, abs=1e-8)
    assert (dqp - dqm) / (2 * h) == pytest.approx(ddq, rel=0, abs=1e-7)


def test_cubic_hermite_with_velocities_only():
    """Positions+velocities -> cubic: p(½) = (p0+p1)/2 + h(v0−v1)/8 on one segment."""
    traj = TrajectoryReference([0.0, 2.0], [[0.0], [1.0]], [[1.0], [0.0]])
    assert traj.degree == 3
    qd, dqd, _ = traj.sample(1.0)
    assert qd[0] == pytest.approx(0.5 + 2.0 * (1.0 - 0.0) / 8)
    assert traj.sample(0.0)[1][0] == pytest.approx(1.0)


def test_linear_interpolation_with_positions_only():
    traj = TrajectoryReference([1.0, 3.0], [[0.0, 2.0], [1.0, 0.0]])
    assert traj.degree == 1
    qd, dqd, ddqd = traj.sample(2.0)
    assert qd == pytest.approx([0.5, 1.0])
    assert dqd == pytest.approx([0.5, -1.0])
    assert ddqd == pytest.approx([0.0, 0.0])


def test_trajectory_starts_from_the_given_state_and_holds_the_last_point():
    """First point later than t0: the first segment starts at the current state; after the last
    point θd holds it at rest; before t0 θd rests at the start."""
    traj = TrajectoryReference([1.0], [[1.0, -1.0]], [[0.0, 0.0]], [[0.0, 0.0]], t0=5.0,
                               start=([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]))
    assert traj.sample(4.0)[0] == pytest.approx([0.0, 0.0])
    assert traj.sample(5.5)[0] == pytest.approx([0.5, -0.5])  # quintic with rest ends = s(½)=½
    qd, dqd, ddqd = traj.sample(7.0)
    assert qd == pytest.approx([1.0, -1.0]) and not dqd.any() and not ddqd.any()
    assert traj.final_position == pytest.approx([1.0, -1.0]) and traj.end_time == 6.0


@pytest.mark.parametrize("kwargs, reason", [
    (dict(time_from_start=[], positions=np.zeros((0, 2))), "no points"),
    (dict(time_from_start=[1.0, 1.0], positions=np.zeros((2, 2))), "increase strictly"),
    (dict(time_from_start=[-1.0], positions=np.zeros((1, 2))), ">= 0"),
    (dict(time_from_start=[1.0, np.nan], positions=np.zeros((2, 2))), "NaN"),
    (dict(time_from_start=[1.0], positions=[[np.inf, 0.0]]), "NaN or inf"),
    (dict(time_from_start=[1.0, 2.0], positions=np.zeros((3, 2))), "must be"),
    (dict(time_from_start=[1.0], positions=[[0.0, 0.0]], velocities=[[0.0]]), "shape"),
    (dict(time_from_start=[1.0], positions=[[0.0, 0.0]], accelerations=[[0.0, 0.0]]),
     "without velocities"),
])
def test_bad_trajectories_are_refused_with_the_reason(kwargs, reason):
    with pytest.raises(ValueError, match=reason):
        TrajectoryReference(**kwargs)


from omx_control.references import ReferenceSchedule  # noqa: E402

LOWER = np.array([-np.pi, -1.5, -1.5, -1.7])  # OM-X limits (PARAMETERS.md)
UPPER = np.array([np.pi, 1.5, 1.4, 1.97])
NAMES = ("joint1", "joint2", "joint3", "joint4")


def test_schedule_holds_first_position_then_steps_to_a_goal():
    schedule = ReferenceSchedule(LOWER, UPPER, NAMES)
    schedule.hold([0.1, 0.2, 0.3, 0.4], 0.0)
    assert schedule.sample(5.0)[0] == pytest.approx([0.1, 0.2, 0.3, 0.4])
    schedule.goal([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4], 1.0)
    qd, dqd, _ = schedule.sample(1.0)
    assert qd == pytest.approx([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4]) and not dqd.any()


def test_schedule_goal_duration_makes_a_4567_move_from_the_current_reference():
    schedule = ReferenceSchedule(LOWER, UPPER, NAMES, goal_duration=2.0)
    schedule.hold(np.zeros(4), 0.0)
    schedule.goal([0.4, 0.4, 0.4, 0.4], 10.0)
    assert schedule.sample(11.0)[0] == pytest.approx([0.2] * 4)   # s(½) = ½
    assert schedule.sample(12.0)[0] == pytest.approx([0.4] * 4)


def test_schedule_refuses_a_goal_outside_the_limits_and_keeps_the_current_one():
    schedule = ReferenceSchedule(LOWER, UPPER, NAMES)
    schedule.hold(np.zeros(4), 0.0)
    with pytest.raises(ValueError, match=r"joint3 at 1\.6000 rad, outside its limits \[-1\.5000, 1\.4000\]"):
        schedule.goal([0.0, 0.0, 1.6, 0.0], 1.0)
    assert schedule.sample(2.0)[0] == pytest.approx(np.zeros(4))


def test_schedule_trajectory_starts_from_the_current_reference():
    schedule = ReferenceSchedule(LOWER, UPPER, NAMES)
    schedule.hold([0.2, 0.0, 0.0, 0.0], 0.0)
    schedule.trajectory([1.0], [[0.4, 0.0, 0.0, 0.0]], [[0.0] * 4], [[0.0] * 4], 3.0, 3.0)
    assert schedule.sample(3.0)[0] == pytest.approx([0.2, 0, 0, 0])
    assert schedule.sample(3.5)[0] == pytest.approx([0.3, 0, 0, 0])
    with pytest.raises(ValueError, match="trajectory puts joint2"):
        schedule.trajectory([1.0], [[0.0, 2.0, 0.0, 0.0]], None, None, 4.0, 4.0)
    assert schedule.sample(4.0)[0] == pytest.approx([0.4, 0, 0, 0])


def test_schedule_refuses_a_trajectory_whose_interpolation_leaves_the_limits():
    """Points inside the limits, but a large velocity at the first point makes the cubic segment
    overshoot joint2's 1.5 rad limit between them."""
    schedule = ReferenceSchedule(LOWER, UPPER, NAMES)
    schedule.hold(np.zeros(4), 0.0)
    with pytest.raises(ValueError, match="trajectory path puts joint2"):
        schedule.trajectory([1.0, 2.0], [[0.0, 1.4, 0.0, 0.0], [0.0, 1.4, 0.0, 0.0]],
                            [[0.0, 3.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], None, 0.0, 0.0)
    assert schedule.sample(1.0)[0] == pytest.approx(np.zeros(4))
