"""Joint references θd(t), θ̇d(t), θ̈d(t) for the control laws.

- `poly4567`, `PolynomialMove`: the 4-5-6-7 interpolating polynomial and moves built on it
  (seed 000 §IV.A); `StepReference`: a set point (seed 000 §IV.B's step); `move_to`: the
  controller's `goal_duration` rule (0 = step, > 0 = 4-5-6-7 move).
- `TrajectoryReference`: JointTrajectory-style points, quintic / cubic Hermite / linear between
  them depending on whether accelerations / velocities are given.
- `ReferenceSchedule`: the controller's current reference and the rules for replacing it.

Every reference has `sample(t) -> (θd, θ̇d, θ̈d)`, `final_position` and `end_time`. All angles in
rad, times in s; `sample` broadcasts over leading axes of t.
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

    @property
    def final_position(self):
        """θd at the end of the move, (n,) rad."""
        return self.q1

    @property
    def end_time(self):
        """Time (s) after which the reference is at rest."""
        return self.t0 + self.duration


@dataclass(frozen=True)
class StepReference:
    """Constant set point θd = q for all t: the step of seed 000 §IV.B (θ̇d = θ̈d = 0)."""

    q: np.ndarray
    t0: float = 0.0

    def __post_init__(self):
        q = np.array(self.q, dtype=float)
        q.flags.writeable = False
        zeros = np.zeros_like(q)
        zeros.flags.writeable = False
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "_rest", (q, zeros, zeros))

    def sample(self, t):
        """(θd, θ̇d, θ̈d) at time(s) t: shapes (..., n) for t of shape (...). A scalar t returns the same
        read-only arrays every call (a controller tick allocates nothing here)."""
        if type(t) is float:
            return self._rest
        shape = np.shape(t) + self.q.shape
        qd = np.broadcast_to(self.q, shape)
        zeros = np.zeros(shape)
        return qd, zeros, zeros

    @property
    def final_position(self):
        return self.q

    @property
    def end_time(self):
        return self.t0


def move_to(q0, q1, duration, t0=0.0):
    """Reference for a joint goal q1 (rad) reached from q0 (rad) at time t0 (s).

    duration = 0 -> a step (StepReference, the paper's set point); duration > 0 -> a 4-5-6-7
    polynomial move of that many seconds (the controller's `goal_duration`, seed 000 §IV.A).
    """
    if duration == 0.0:
        return StepReference(q1, t0)
    if not duration > 0.0:
        raise ValueError(f"goal duration must be >= 0 s, got {duration}")
    return PolynomialMove(q0, q1, duration, t0)


def _hermite_coefficients(p0, v0, a0, p1, v1, a1, h):
    """Quintic Hermite coefficients (6, n) in s = (t − t_k)/h ∈ [0, 1] matching position,
    velocity and acceleration at both ends of a segment of length h s."""
    dp = p1 - p0
    v0h, v1h = v0 * h, v1 * h
    a0h, a1h = a0 * h * h, a1 * h * h
    return np.stack([
        p0,
        v0h,
        0.5 * a0h,
        10.0 * dp - 6.0 * v0h - 4.0 * v1h - 0.5 * (3.0 * a0h - a1h),
        -15.0 * dp + 8.0 * v0h + 7.0 * v1h + 0.5 * (3.0 * a0h - 2.0 * a1h),
        6.0 * dp - 3.0 * (v0h + v1h) - 0.5 * (a0h - a1h),
    ])


def _cubic_coefficients(p0, v0, p1, v1, h):
    """Cubic Hermite coefficients (6, n) (top two zero): position and velocity at both ends."""
    dp = p1 - p0
    v0h, v1h = v0 * h, v1 * h
    zero = np.zeros_like(p0)
    return np.stack([p0, v0h, 3.0 * dp - 2.0 * v0h - v1h, -2.0 * dp + v0h + v1h, zero, zero])


def _linear_coefficients(p0, p1):
    """Linear interpolation coefficients (6, n): positions only."""
    zero = np.zeros_like(p0)
    return np.stack([p0, p1 - p0, zero, zero, zero, zero])


class TrajectoryReference:
    """Piecewise-polynomial reference through JointTrajectory-style points.

    Points k = 0..m−1 at absolute times t0 + time_from_start[k] s with positions (m, n) rad and
    optionally velocities (m, n) rad/s and accelerations (m, n) rad/s². Between two points the
    reference is, like ros2_controllers' joint_trajectory_controller:
      positions + velocities + accelerations -> quintic Hermite (continuous θd, θ̇d, θ̈d);
      positions + velocities                 -> cubic Hermite (continuous θd, θ̇d);
      positions only                         -> linear (θ̈d = 0 inside a segment).
    If the first point is later than t0 and a `start` state (q, dq, ddq) is given, the first
    segment runs from that state at t0 (bumpless start from where the arm is). Before the first
    point the reference rests at it; after the last point it holds the last position at rest.
    Invalid input raises ValueError naming what is wrong.
    """

    def __init__(self, time_from_start, positions, velocities=None, accelerations=None,
                 t0=0.0, start=None):
        times = np.asarray(time_from_start, dtype=float).reshape(-1)
        positions = np.asarray(positions, dtype=float)
        if times.size == 0:
            raise ValueError("trajectory has no points")
        if positions.ndim != 2 or positions.shape[0] != times.size or positions.shape[1] == 0:
            raise ValueError(f"trajectory positions must be (points={times.size}, joints), "
                             f"got shape {positions.shape}")
        if not np.all(np.isfinite(times)):
            raise ValueError("trajectory time_from_start contains NaN or inf")
        if times[0] < 0.0:
            raise ValueError(f"trajectory time_from_start must be >= 0 s, first is {times[0]}")
        if np.any(np.diff(times) <= 0.0):
            k = int(np.argmax(np.diff(times) <= 0.0))
            raise ValueError(f"trajectory time_from_start must increase strictly: point {k + 1} at "
                             f"{times[k + 1]} s is not after point {k} at {times[k]} s")
        if not np.all(np.isfinite(positions)):
            raise ValueError("trajectory positions contain NaN or inf")

        def optional(values, what):
            if values is None:
                return None
            values = np.asarray(values, dtype=float)
            if values.shape != positions.shape:
                raise ValueError(f"trajectory {what} must have the shape of positions "
                                 f"{positions.shape}, got {values.shape}")
            if not np.all(np.isfinite(values)):
                raise ValueError(f"trajectory {what} contain NaN or inf")
            return values

        velocities = optional(velocities, "velocities")
        accelerations = optional(accelerations, "accelerations")
        if accelerations is not None and velocities is None:
            raise ValueError("trajectory accelerations given without velocities")
        n = positions.shape[1]
        zeros = np.zeros_like(positions)
        if start is not None and times[0] > 0.0:
            q_start, dq_start, ddq_start = (np.broadcast_to(np.asarray(x, dtype=float), (n,))
                                            for x in start)
            times = np.concatenate([[0.0], times])
            positions = np.vstack([q_start, positions])
            velocities = None if velocities is None else np.vstack([dq_start, velocities])
            accelerations = None if accelerations is None else np.vstack([ddq_start, accelerations])
            zeros = np.zeros_like(positions)
        self.t0 = float(t0)
        self.times = self.t0 + times
        self.positions = positions
        self.velocities = zeros if velocities is None else velocities
        self.accelerations = zeros if accelerations is None else accelerations
        self.degree = 5 if accelerations is not None else 3 if velocities is not None else 1
        self._coefficients = self._segments()

    def _segments(self):
        m = self.times.size
        if m == 1:
            return np.zeros((0, 6, self.positions.shape[1]))
        h = np.diff(self.times)[:, None]
        p, v, a = self.positions, self.velocities, self.accelerations
        if self.degree == 5:
            c = _hermite_coefficients(p[:-1], v[:-1], a[:-1], p[1:], v[1:], a[1:], h)
        elif self.degree == 3:
            c = _cubic_coefficients(p[:-1], v[:-1], p[1:], v[1:], h)
        else:
            c = _linear_coefficients(p[:-1], p[1:])
        return np.moveaxis(c, 0, 1)  # (m − 1, 6, n)

    @property
    def final_position(self):
        return self.positions[-1]

    @property
    def end_time(self):
        return float(self.times[-1])

    def sample(self, t):
        """(θd, θ̇d, θ̈d) at time(s) t: shapes (..., n) for t of shape (...)."""
        t = np.asarray(t, dtype=float)
        if self.times.size == 1:
            return StepReference(self.positions[0]).sample(t)
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.times.size - 2)
        h = self.times[k + 1] - self.times[k]
        s = (t - self.times[k]) / h
        inside = (t >= self.times[0]) & (t <= self.times[-1])
        s = np.clip(s, 0.0, 1.0)[..., None]
        c = self._coefficients[k]  # (..., 6, n)
        qd = c[..., 0, :] + s * (c[..., 1, :] + s * (c[..., 2, :] + s * (c[..., 3, :] + s * (
            c[..., 4, :] + s * c[..., 5, :]))))
        dqd = c[..., 1, :] + s * (2.0 * c[..., 2, :] + s * (3.0 * c[..., 3, :] + s * (
            4.0 * c[..., 4, :] + s * 5.0 * c[..., 5, :])))
        ddqd = 2.0 * c[..., 2, :] + s * (6.0 * c[..., 3, :] + s * (12.0 * c[..., 4, :] + s * 20.0
                                                                    * c[..., 5, :]))
        h = h[..., None]
        rest = ~inside[..., None]
        dqd = np.where(rest, 0.0, dqd / h)
        ddqd = np.where(rest, 0.0, ddqd / (h * h))
        return qd, dqd, ddqd


class ReferenceSchedule:
    """The reference a controller tracks, and the rules for replacing it (DESIGN §5, issue 4).

    - `hold(q, t)`: rest at q from t (the first measured position: a bumpless start);
    - `goal(q_goal, t)`: a step to q_goal (goal_duration 0) or a 4-5-6-7 move from the current θd;
    - `trajectory(...)`: a TrajectoryReference starting from the current (θd, θ̇d, θ̈d);
    - `sample(t)`: (θd, θ̇d, θ̈d), each (n,).
    Goals outside [lower, upper] (rad) raise ValueError naming the joint; the current reference
    then stays. Times are seconds on the controller's clock (sample stamps).
    """

    def __init__(self, lower, upper, joint_names, goal_duration=0.0):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.joint_names = tuple(joint_names)
        self.goal_duration = float(goal_duration)
        self.active = None

    def check_limits(self, q, what):
        """ValueError naming the first joint of q (..., n) rad outside [lower, upper]."""
        q = np.asarray(q, dtype=float)
        for i, name in enumerate(self.joint_names):
            bad = q[..., i][(q[..., i] < self.lower[i]) | (q[..., i] > self.upper[i])]
            if bad.size:
                raise ValueError(f"{what} puts {name} at {bad.flat[0]:.4f} rad, outside its limits "
                                 f"[{self.lower[i]:.4f}, {self.upper[i]:.4f}] rad")

    def hold(self, q, t):
        self.active = StepReference(np.array(q, dtype=float), t)

    def sample(self, t):
        return self.active.sample(t)

    def goal(self, q_goal, t):
        """Replace the reference by a move to q_goal (n,) rad starting at t s."""
        q_goal = np.asarray(q_goal, dtype=float)
        if not np.all(np.isfinite(q_goal)):
            raise ValueError("goal contains NaN or inf")
        self.check_limits(q_goal, "goal")
        q_now = self.active.sample(t)[0] if self.active is not None else q_goal
        self.active = move_to(q_now, q_goal, self.goal_duration, t)
        return self.active

    def trajectory(self, time_from_start, positions, velocities, accelerations, t_start, t_now):
        """Replace the reference by a trajectory whose time_from_start counts from t_start s; the
        first segment starts from the current reference sampled at t_start (rad, rad/s, rad/s²)."""
        positions = np.asarray(positions, dtype=float)
        if positions.ndim == 2 and positions.shape[-1] == self.lower.size:
            self.check_limits(positions, "trajectory")          # the points first: cheap, before any fitting
        start = self.active.sample(max(t_start, t_now)) if self.active is not None else None
        reference = TrajectoryReference(time_from_start, positions, velocities, accelerations,
                                        t0=t_start, start=start)
        self.check_limits(reference.positions, "trajectory")
        # Hermite segments can overshoot their points: check the path too (1 ms grid, <= 20000)
        span = reference.end_time - reference.times[0]
        grid = np.linspace(reference.times[0], reference.end_time,
                           int(min(max(span / 1e-3, 2), 20000)) + 1)
        self.check_limits(reference.sample(grid)[0], "trajectory path")
        self.active = reference
        return reference
