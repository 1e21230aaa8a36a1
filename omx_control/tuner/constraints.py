"""The controller's sample-rate check (omx_control.stability) as a GA constraint, for a whole population.

`stability.loop_spectral_radius` takes one gain set (and batches poses); the GA needs P gain sets at a few
poses each generation. The discretisation e^{AT}, Γ(T) depends on the pose and the period only, so it is
computed once per pose here with the same pieces (`stability._zoh`, the same A, B and gain matrix K as there,
delay 0 — the lockstep loop the rollouts simulate); per generation only ρ(e^{AT} − Γ K) of P × poses 8 × 8
matrices remains (~20 µs a gain set). test_tuner.py checks equality with `stability.loop_spectral_radius`.

Poses: STEP_POSES points along the step from q0 to θd (start, goal and between, as issue 8 asks at 1 kHz).
"""
from __future__ import annotations

import numpy as np

from omx_control import stability
from omx_control.model import load_robot

STEP_POSES = 5


class SampledLoopCheck:
    """ρ of the sampled linearised loop of every gain set at the step's poses (max over the poses)."""

    def __init__(self, task, poses: int = STEP_POSES):
        robot = load_robot(task.robot)
        n = robot.n
        q0 = np.asarray(task.q0, dtype=float)
        self.poses = q0 + np.linspace(0.0, 1.0, poses)[:, None] * (task.goal - q0)
        mass_inv = np.linalg.inv(robot.mass_matrix(self.poses))
        self.dgravity = robot.gravity_jacobian(self.poses)
        a_c = np.zeros((poses, 2 * n, 2 * n))
        a_c[:, :n, n:] = np.eye(n)
        a_c[:, n:, :n] = -mass_inv @ self.dgravity
        b_c = np.zeros((poses, 2 * n, n))
        b_c[:, n:] = mass_inv
        self.a_d, self.b_now = stability._zoh(a_c, b_c, 1.0 / task.rate_hz)
        self.feedback = task.law in stability.GRAVITY_FEEDBACK_LAWS
        self.n = n

    def radius(self, kp, kd) -> np.ndarray:
        """max over the poses of ρ for kp, kd (P, n) -> (P,)."""
        kp, kd = np.atleast_2d(kp), np.atleast_2d(kd)
        count, n = kp.shape
        eye = np.eye(n)
        stiffness = kp[:, None, :, None] * eye                      # (P, 1, n, n) diag(kp)
        stiffness = np.broadcast_to(stiffness, (count, len(self.poses), n, n))
        if self.feedback:
            stiffness = stiffness - self.dgravity[None]
        damping = np.broadcast_to(kd[:, None, :, None] * eye, stiffness.shape)
        gain = np.concatenate([stiffness, damping], axis=-1)         # (P, poses, n, 2n)
        loop = self.a_d[None] - self.b_now[None] @ gain
        return np.abs(np.linalg.eigvals(loop)).max(axis=-1).max(axis=-1)
