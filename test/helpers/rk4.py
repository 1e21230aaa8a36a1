"""The tests' reference integrator: classical RK4 (4th order, fixed step) of q̈ = accel(q, q̇), one implementation
for every reference rollout (Pinocchio aba in test_plant and test_model_generic_urdf, a RobotModel's forward
dynamics in test_plant). Independent of omx_sim_driver.plant, whose RK4 it checks."""
from __future__ import annotations

from typing import Callable

import numpy as np


def rk4(accel: Callable[[np.ndarray, np.ndarray], np.ndarray], q0, dq0, h: float, steps: int,
        record_every: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """`steps` RK4 steps of h s from (q0 rad, dq0 rad/s); returns (q, q̇) after every `record_every` steps, shapes
    (steps // record_every, n) (the start itself not included)."""
    q, v = np.array(q0, dtype=float), np.array(dq0, dtype=float)
    qs, vs = [], []
    for k in range(1, steps + 1):
        a1 = accel(q, v)
        a2 = accel(q + h / 2 * v, v + h / 2 * a1)
        a3 = accel(q + h / 2 * (v + h / 2 * a1), v + h / 2 * a2)
        a4 = accel(q + h * (v + h / 2 * a2), v + h * a3)
        q = q + h / 6 * (v + 2 * (v + h / 2 * a1) + 2 * (v + h / 2 * a2) + (v + h * a3))
        v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        if k % record_every == 0:
            qs.append(q.copy())
            vs.append(v.copy())
    return np.array(qs), np.array(vs)
