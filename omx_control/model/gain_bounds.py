"""Proportional-gain bounds for PD with desired gravity compensation (seed 001 §3-§4, comment 4).

    K_pi > Σ_j max_q |∂g_i/∂q_j|,  i = 1..n                    seed 001 eq. (23)  (eq. 12 with K_p = K_m R⁻¹ K̄_p)
    k_g ≥ n · max_{i,j,q} |∂g_i/∂q_j|,  λ_min(K_p) > k_g       seed 001 eq. (4)  (Kelly et al. 2005, Tomei 1991)

Each max is taken over the joint-limit box (not at one pose), element by element as the seed writes it: a
Sobol-like dense sample of the box, then a bounded local refinement (L-BFGS-B) of every element from its best
samples. Gains in N·m/rad, for the robot's own joint coordinates.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

_FINITE_SPAN = np.pi  # a joint without limits is periodic in gravity: one turn covers it


@dataclass(frozen=True)
class GravityBounds:
    """max_q |∂g_i/∂q_j| (n, n), the seed 001 eq. (23) per-joint bound (n,) and Kelly's k_g (eq. 4)."""

    jacobian_max: np.ndarray
    proportional: np.ndarray
    kelly_kg: float


def _box(robot):
    lower = np.where(np.isfinite(robot.lower), robot.lower, -_FINITE_SPAN)
    upper = np.where(np.isfinite(robot.upper), robot.upper, _FINITE_SPAN)
    return lower, upper


def gravity_jacobian_maxima(robot, samples: int = 4096, starts: int = 4, seed: int = 0) -> np.ndarray:
    """max over the joint-limit box of |∂g_i/∂q_j| for every (i, j): (n, n) N·m/rad."""
    lower, upper = _box(robot)
    n = robot.n
    rng = np.random.default_rng(seed)
    grid = lower + (upper - lower) * rng.random((samples, n))
    # The box's corners and centre are where sinusoidal gravity terms often peak: include them.
    corners = np.array(np.meshgrid(*[[lo, 0.5 * (lo + hi), hi] for lo, hi in zip(lower, upper)])).reshape(n, -1).T
    grid = np.vstack([grid, corners])
    values = np.abs(robot.gravity_jacobian(grid))          # (S, n, n)
    best = values.max(axis=0)
    bounds = list(zip(lower, upper))
    for i in range(n):
        for j in range(n):
            if best[i, j] == 0.0:
                continue
            for start in grid[np.argsort(values[:, i, j])[-starts:]]:
                res = minimize(lambda q: -abs(robot.gravity_jacobian(q)[i, j]), start, method="L-BFGS-B",
                               bounds=bounds, options={"ftol": 1e-15, "gtol": 1e-12})
                best[i, j] = max(best[i, j], -float(res.fun))
    return best


def gravity_bounds(robot, **kwargs) -> GravityBounds:
    """The bounds of seed 001 eqs. (23) and (4) for `robot` (a RobotModel)."""
    jac_max = gravity_jacobian_maxima(robot, **kwargs)
    return GravityBounds(jac_max, jac_max.sum(axis=1), float(robot.n * jac_max.max()))


def proportional_gain_bounds(robot, **kwargs) -> np.ndarray:
    """Seed 001 eq. (23): the per-joint lower bound of K_p (n,) N·m/rad; gains must exceed it strictly."""
    return gravity_bounds(robot, **kwargs).proportional
