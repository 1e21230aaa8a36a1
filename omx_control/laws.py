"""Joint-space control laws of DESIGN §5: PD with gravity compensation and the seeds' PD family.

Every law is a pure function

    law(robot, q, dq, qd, dqd, ddqd, kp, kd) -> u

of the measured joint angles q (rad) and velocities dq (rad/s), the reference θd = qd (rad),
θ̇d = dqd (rad/s), θ̈d = ddqd (rad/s²) and the diagonal gains kp (N·m/rad) and kd (N·m·s/rad).
It returns the joint torque u (N·m) *before* saturation; `saturate` clips it to ±torque_limit.

Shapes: q, dq, qd, dqd, ddqd are (..., n); kp, kd are (n,) or (..., n) (one gain set per batch
row, as the GA tuner evaluates a population at once). The result is (..., n). `robot` is the
model of `omx_control.model.load_robot` (its dynamics accept a leading batch axis).

Sign convention (DESIGN §5): e = θd − θ, ė = θ̇d − θ̇, u = Kp e + Kd ė (+ model terms). Seed 002
writes e = θ − θd and τ = −Kp e − Kv ė: the same law.

The single-sample path (q of shape (n,)) costs a few numpy operations plus one model kernel call, so it
fits inside a 1–4 kHz joint_states callback.
"""
from __future__ import annotations

import numpy as np


def _matvec(matrix, vector):
    """(..., n, n) @ (..., n) -> (..., n)."""
    return np.matmul(matrix, vector[..., None])[..., 0]


def pdgc(robot, q, dq, qd, dqd, ddqd, kp, kd):
    """PD with gravity compensation, seed 000 eq. 54: u = G(θ) + Kp e − Kd θ̇.

    θ̇d and θ̈d are not used (the law is for set points; seed 000 eqs. 51–57 prove asymptotic
    stability for constant θd with any positive Kp, Kd).
    """
    return robot.gravity(q) + kp * (qd - q) - kd * dq


def pd_desired_gravity(robot, q, dq, qd, dqd, ddqd, kp, kd):
    """PD with desired gravity compensation, seed 001 (eq. 11 without the motor terms, i.e. the
    closed loop of its Comment 3): u = G(θd) + Kp e − Kd θ̇.

    The equilibrium is unique (and e = 0) when Kp_i > Σ_j max_q |∂g_i/∂q_j| (seed 001 eq. 23);
    `omx_control.model.gain_bounds.proportional_gain_bounds` gives that bound.
    """
    return robot.gravity(qd) + kp * (qd - q) - kd * dq


def pd(robot, q, dq, qd, dqd, ddqd, kp, kd):
    """Plain PD, seed 002 eq. 2: u = Kp e + Kd ė (no model terms).

    Under gravity the arm settles where Kp e = G(θ) (seed 002 eq. 3 with θ̇ = θ̈ = 0): the
    tracking error converges to a ball whose radius shrinks as the gains grow (seed 002 Theorem 1).
    """
    return kp * (qd - q) + kd * (dqd - dq)


def pd_feedforward(robot, q, dq, qd, dqd, ddqd, kp, kd):
    """PD plus feedforward, seed 002 eq. 5: u = Kp e + Kd ė + M(θ)θ̈d + C(θ, θ̇)θ̇d + G(θ).

    The model terms are evaluated at the *measured* state; the error dynamics become
    M ë + C ė + Kd ė + Kp e = 0 (seed 002 eq. 6): exponential convergence to zero (Theorem 2).
    """
    mass, coriolis, gravity = robot.dynamics_terms(q, dq)  # B, C, G in one kernel call
    feedforward = _matvec(mass, ddqd) + _matvec(coriolis, dqd) + gravity
    return kp * (qd - q) + kd * (dqd - dq) + feedforward


def pd_feedforward_desired(robot, q, dq, qd, dqd, ddqd, kp, kd):
    """Modified PD plus feedforward, seed 002 eq. 7: u = Kp e + Kd ė + M(θd)θ̈d + C(θd, θ̇d)θ̇d + G(θd).

    The model terms depend on the reference only (they could be computed off line, seed 002 §2.2):
    M(θd)θ̈d + C(θd, θ̇d)θ̇d + G(θd) is the inverse dynamics of the reference itself.
    """
    return kp * (qd - q) + kd * (dqd - dq) + robot.inverse_dynamics(qd, dqd, ddqd)


LAWS = {
    "pdgc": pdgc,
    "pd_desired_gravity": pd_desired_gravity,
    "pd": pd,
    "pd_feedforward": pd_feedforward,
    "pd_feedforward_desired": pd_feedforward_desired,
}
"""Law name (the controller's `control_law` parameter, DESIGN §5) -> law function."""

USES_ACCELERATION = frozenset({"pd_feedforward", "pd_feedforward_desired"})
"""Laws that use θ̈d (the others ignore it)."""


def saturate(u, torque_limit):
    """Clip the torque u (..., n) N·m to ±torque_limit (scalar or (n,) N·m, > 0), per joint.

    Seed 000 §IV.B: |u| ≤ 4 N·m (the XM430-W350 datasheet); DESIGN §5 default `torque_limit` 4.0.
    """
    return np.minimum(np.maximum(u, -torque_limit), torque_limit)   # = np.clip (NaN kept), half its cost


def get_law(name):
    """The law function registered as `name`; ValueError naming the known laws otherwise."""
    try:
        return LAWS[name]
    except KeyError:
        raise ValueError(f"unknown control law {name!r}; expected one of {', '.join(LAWS)}") from None


def control_torque(law, robot, q, dq, qd, dqd, ddqd, kp, kd, torque_limit):
    """Saturated torque (..., n) N·m of `law` (a name of LAWS or a law function)."""
    function = get_law(law) if isinstance(law, str) else law
    return saturate(function(robot, q, dq, qd, dqd, ddqd, kp, kd), torque_limit)
