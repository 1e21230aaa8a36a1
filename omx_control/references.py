"""Joint references: the 4-5-6-7 interpolating polynomial and moves built on it (seed 000 §IV.A).

All angles in rad, times in s. Functions broadcast over leading axes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def poly4567(tau):
    """The 4-5-6-7 polynomial s(τ) = −20τ⁷ + 70τ⁶ − 84τ⁵ + 35τ⁴ and its τ-derivatives.

    τ is normalised time, clipped to [0, 1] (rest before and after the move).
    Returns (s, ds/dτ, d²s/dτ²). s(0)=0, s(1)=1, and the first three derivatives vanish at both ends
    (Angeles, Fundamentals of Robotic Mechanical Systems, cited as [3] by seed 000).
    """
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    t3 = tau**3
    s = t3 * tau * (35.0 + tau * (-84.0 + tau * (70.0 - 20.0 * tau)))
    ds = t3 * (140.0 + tau * (-420.0 + tau * (420.0 - 140.0 * tau)))
    dds = tau**2 * (420.0 + tau * (-1680.0 + tau * (2100.0 - 840.0 * tau)))
    return s, ds, dds


@dataclass(frozen=True)
class PolynomialMove:
    """Joint move q0 → q1 over `duration` s along the 4-5-6-7 polynomial, starting at `t0` s."""

    q0: np.ndarray
    q1: np.ndarray
    duration: float
    t0: float = 0.0

    def __post_init__(self):
        if not self.duration > 0.0:
            raise ValueError(f"move duration must be > 0 s, got {self.duration}")
        object.__setattr__(self, "q0", np.asarray(self.q0, dtype=float))
        object.__setattr__(self, "q1", np.asarray(self.q1, dtype=float))

    def sample(self, t):
        """(θd, θ̇d, θ̈d) at time(s) t: shapes (..., n) for t of shape (...)."""
        t = np.asarray(t, dtype=float)
        s, ds, dds = poly4567((t - self.t0) / self.duration)
        delta = self.q1 - self.q0
        return (self.q0 + s[..., None] * delta,
                (ds / self.duration)[..., None] * delta,
                (dds / self.duration**2)[..., None] * delta)
