"""The controller's sample-rate check (omx_control.stability) as a GA constraint, for a whole population.

`stability.loop_spectral_radius` takes one gain set (and batches poses); the GA needs P gain sets at a few
poses each generation. The discretisation e^{AT}, Γ(T) depends on the pose and the period only, so it is
computed once per pose here with the same pieces (`stability._zoh`, the same A, B and gain matrix K as there,
and `stability.delayed_loop` for the task's whole-period command delay, 0 in the lockstep loop); per generation
only the eigenvalues of P × poses loop matrices remain (8 × 8 at delay 0: ~20 µs a gain set). test_tuner.py checks equality with `stability.loop_spectral_radius`.

Poses: STEP_POSES points along the step from q0 to θd (start, goal and between, as issue 8 asks at 1 kHz).
"""
from __future__ import annotations

import numpy as np

from omx_control import stability
from omx_control.model import load_robot

STEP_POSES = 5


WORKSPACE_POINTS = 9
"""--stable-everywhere: grid points per joint over the limits of the joints that shape B and ∂G/∂q (all but the
first: the OM-X's joint 1 turns the arm about the vertical, which changes neither), 9³ = 729 poses."""


def workspace_poses(robot, points: int = WORKSPACE_POINTS) -> np.ndarray:
    """(points^(n-1), n) poses: a grid over the joint limits of joints 2..n, joint 1 at 0."""
    axes = [np.linspace(robot.lower[i], robot.upper[i], points) for i in range(1, robot.n)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, robot.n - 1)
    return np.concatenate([np.zeros((len(grid), 1)), grid], axis=1)


class _Poses:
    """The discretised linearised plant at a set of poses (the pieces `stability.loop_spectral_radius` builds)."""

    def __init__(self, robot, poses, period):
        n = robot.n
        self.poses = poses
        mass_inv = np.linalg.inv(robot.mass_matrix(poses))
        self.dgravity = robot.gravity_jacobian(poses)
        a_c = np.zeros((len(poses), 2 * n, 2 * n))
        a_c[:, :n, n:] = np.eye(n)
        a_c[:, n:, :n] = -mass_inv @ self.dgravity
        b_c = np.zeros((len(poses), 2 * n, n))
        b_c[:, n:] = mass_inv
        self.a_d, self.b_now = stability._zoh(a_c, b_c, period)


class SampledLoopCheck:
    """ρ of the sampled linearised loop of every gain set at the step's poses (max over the poses); with
    `everywhere`, also over a grid of the whole workspace (`workspace_poses`), evaluated only for the gain sets that
    pass at the step's poses (most that fail do so there already)."""

    def __init__(self, task, poses: int = STEP_POSES, everywhere: bool = False):
        robot = load_robot(task.robot)
        q0 = np.asarray(task.q0, dtype=float)
        period = 1.0 / task.rate_hz
        self.step = _Poses(robot, q0 + np.linspace(0.0, 1.0, poses)[:, None] * (task.goal - q0), period)
        self.poses = self.step.poses
        self.grid = _Poses(robot, workspace_poses(robot), period) if everywhere else None
        self.feedback = task.law in stability.GRAVITY_FEEDBACK_LAWS
        self.delay = int(task.delay_periods)           # whole periods, as the rollouts simulate
        self.n = robot.n

    def radius(self, kp, kd) -> np.ndarray:
        """max over the poses of ρ for kp, kd (P, n) -> (P,)."""
        kp, kd = np.atleast_2d(kp), np.atleast_2d(kd)
        radius = self._radius(self.step, kp, kd)
        if self.grid is not None:
            passed = np.flatnonzero(radius < 1.0)
            for a in range(0, len(passed), 16):             # 16 gain sets x 729 poses at a time (memory)
                rows = passed[a:a + 16]
                radius[rows] = np.maximum(radius[rows], self._radius(self.grid, kp[rows], kd[rows]))
        return radius

    def _radius(self, at, kp, kd) -> np.ndarray:
        """max over the poses of `at` of ρ for kp, kd (P, n) -> (P,)."""
        count, n = kp.shape
        if count == 0:
            return np.zeros(0)
        eye = np.eye(n)
        stiffness = kp[:, None, :, None] * eye                      # (P, 1, n, n) diag(kp)
        stiffness = np.broadcast_to(stiffness, (count, len(at.poses), n, n))
        if self.feedback:
            stiffness = stiffness - at.dgravity[None]
        damping = np.broadcast_to(kd[:, None, :, None] * eye, stiffness.shape)
        gain = np.concatenate([stiffness, damping], axis=-1)         # (P, poses, n, 2n)
        loop = stability.delayed_loop(at.a_d[None], at.b_now[None], gain, self.delay)
        return np.abs(np.linalg.eigvals(loop)).max(axis=-1).max(axis=-1)
