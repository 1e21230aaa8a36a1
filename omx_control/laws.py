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

import numba as nb
import numpy as np

from omx_control.model import dynamics as _dyn


def _drop_stale_kernel_cache() -> None:
    """`set_point_torque_one` embeds the model's gravity kernels (omx_control/model/dynamics.py)."""
    from omx_control.kernel_cache import drop_stale_kernel_cache
    drop_stale_kernel_cache(__file__, [_dyn.__file__])


_drop_stale_kernel_cache()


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


# ----------------------------------------------------------------------------------- compiled set-point laws
# The GA tuner's rollout kernel (omx_control.tuner.rollout) runs the whole closed loop in numba and calls the
# law below on every control sample. It is the same arithmetic as `pdgc`, `pd_desired_gravity` and `pd` +
# `saturate` above, operation for operation (IEEE, no fastmath), so for a set point (θ̇d = θ̈d = 0) it gives the
# numpy laws' torques bit for bit (finite inputs); test/test_tuner.py checks that against the functions the node
# calls. The gravity term is an argument: the rollout evaluates G(θ) once per sample and shares it with the
# plant's first Heun stage (the arm's and the controller's model agree unless a payload is simulated).

SET_POINT_LAWS = {"pdgc": 0, "pd_desired_gravity": 1, "pd": 2}
"""Laws the compiled set-point path implements -> law code of `set_point_torque_lanes`."""


@nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def set_point_torque_lanes(law_code, gravity, q, dq, qd, kp, kd, torque_limit, out, count):
    """Saturated torque of a set-point law for a chunk of L arms in lane layout (arrays (n, L)).

    law_code 0 pdgc (seed 000 eq. 54): u = G(θ) + Kp e − Kd θ̇, `gravity` = G(θ) (n, L);
    1 pd_desired_gravity (seed 001): u = G(θd) + Kp e − Kd θ̇, `gravity` = G(θd) (n, L);
    2 pd (seed 002 eq. 2) with θ̇d = 0: u = Kp e + Kd (0 − θ̇), `gravity` unused.
    q, dq (n, L) rad, rad/s; qd (n,) rad; kp, kd (n, L) per lane; torque_limit (n,) N·m; out (n, L) N·m;
    only the first `count` lanes are computed.
    """
    n = q.shape[0]
    for i in range(n):
        lim = torque_limit[i]
        for l in range(count):
            if law_code == 2:
                u = kp[i, l] * (qd[i] - q[i, l]) + kd[i, l] * (0.0 - dq[i, l])
            else:
                u = gravity[i, l] + kp[i, l] * (qd[i] - q[i, l]) - kd[i, l] * dq[i, l]
            out[i, l] = min(max(u, -lim), lim)      # `saturate`: np.minimum(np.maximum(u, −lim), lim)


@nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def _times_map(mapped, a, x, out, transposed):
    """out = A x (transposed: Aᵀ x) for a robot with a chain_map A (mapped), else out = x; (n,) arrays."""
    n = x.shape[0]
    for i in range(n):
        if not mapped:
            out[i] = x[i]
            continue
        acc = 0.0
        for j in range(n):
            acc += (a[j, i] if transposed else a[i, j]) * x[j]
        out[i] = acc


@nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def set_point_torque_one(law_code, q, dq, qd, kp, kd, torque_limit, out, lanes, ws, mapped, a_map, kind, joint_xyz,
                         joint_rot, axis, mass, com, inertia, gravity):
    """`set_point_torque_lanes` for one arm, G computed here by the model's kernel (`dynamics.gravity_one`): one
    compiled call per control sample. q, dq, qd, kp, kd (n,) in robot coordinates (rad, rad/s, N·m/rad,
    N·m·s/rad); torque_limit (n,) N·m; out (n,) N·m; lanes (6, n, 1) and ws = dynamics.make_workspace(n) scratch.
    mapped: the robot's angles θ map to the chain's by q_c = A θ (a_map = A, `RobotModel.chain_map`), so
    G(θ) = Aᵀ G_c(A θ) (congruence, as `RobotModel.gravity`); the rest are the chain's arrays in
    `RobotModel._args()` order and the gravity vector (3,) m/s²."""
    n = q.shape[0]
    g, qc = lanes[0, :, 0], lanes[5, :, 0]          # scratch: G, then the chain angles, before the law uses them
    if law_code != 2:
        gc = lanes[4, :, 0]
        _times_map(mapped, a_map, q if law_code == 0 else qd, qc, False)   # pdgc: G(θ); pd_desired_gravity: G(θd)
        _dyn.gravity_one(qc, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, ws, gc)
        _times_map(mapped, a_map, gc, g, True)
    for i in range(n):
        lanes[1, i, 0], lanes[2, i, 0], lanes[3, i, 0], lanes[4, i, 0] = q[i], dq[i], kp[i], kd[i]
    set_point_torque_lanes(law_code, lanes[0], lanes[1], lanes[2], qd, lanes[3], lanes[4], torque_limit, lanes[5], 1)
    for i in range(n):
        out[i] = lanes[5, i, 0]


class SetPointLaw:
    """One control sample of a set-point law through `set_point_torque_lanes`, the compiled law the tuner's rollouts
    run: the controller node answers joint_states with it, so the node and the tuner share one implementation
    (issue 8). `law` a SET_POINT_LAWS name; `torque_limit` N·m, scalar or (n,). Call with q, dq, qd (n,) rad,
    rad/s, kp, kd (n,): the saturated torque (n,) N·m (a new array); `robot` gives G(θ) (pdgc) or G(θd)
    (pd_desired_gravity). `pd` is left to the numpy law when θ̇d ≠ 0 (a trajectory): `handles(dqd)`.

    One compiled call a sample (`set_point_torque_one`, G from the model's kernel on scratch made here): 10.4 µs
    against 17.3 µs for `RobotModel.gravity` + the lane law, and 83 against 95 µs with the caches cold as in the
    loop (medians of 10 interleaved rounds here; issue 11: the callback is what separates the controller from an
    echo node)."""

    def __init__(self, law, robot, torque_limit):
        self.code = SET_POINT_LAWS[law]
        self.robot = robot
        n = robot.n
        self.torque_limit = np.ascontiguousarray(np.broadcast_to(np.asarray(torque_limit, float), (n,)))
        self._lanes = np.empty((6, n, 1))                 # gravity, q, dq, kp, kd, out as (n, 1) lanes
        self._ws = _dyn.make_workspace(n)
        self._out = np.empty(n)
        self._mapped = robot.chain_map is not None
        self._a_map = np.ascontiguousarray(robot.chain_map if self._mapped else np.eye(n), dtype=float)
        self._model = (*robot._args(), robot.gravity_vector)
        # the inputs copied: one array type for the kernel whatever the caller's flags are (a read-only θd was a
        # second numba specialisation, ~10 ms at the first tick)
        self._in = tuple(np.empty(n) for _ in range(5))

    def handles(self, dqd) -> bool:
        return self.code != SET_POINT_LAWS["pd"] or not np.any(dqd)

    def __call__(self, q, dq, qd, kp, kd):
        q_, dq_, qd_, kp_, kd_ = self._in
        q_[:], dq_[:], qd_[:], kp_[:], kd_[:] = q, dq, qd, kp, kd
        set_point_torque_one(self.code, q_, dq_, qd_, kp_, kd_, self.torque_limit, self._out, self._lanes, self._ws,
                             self._mapped, self._a_map, *self._model)
        return self._out.copy()


# ------------------------------------------------------------------------------------------- voltage-level law
def pd_desired_gravity_voltage(robot, q, dq, qd, dqd, ddqd, kp, kd, torque_constant, resistance_ohm):
    """Seed 001 eq. (11) at the armature, without its −r_a I term: v = K̄p q̃ − K̄d q̇ + R K_m⁻¹ g(q_d), volts.

    kp = K̄p (V/rad), kd = K̄d (V·s/rad), torque_constant = K_m = N K_a (N·m/A at the joint), resistance_ohm =
    R = R_a + r_a (Ω); (n,) or (..., n). q̃ = θd − θ as everywhere here; θ̇d, θ̈d are not used (set points).
    A current amplifier u = β(I* − I) (seed 001 eq. 33) with β = r_a supplies −r_a I itself: the goal current
    that makes the armature voltage equal (11) is I* = v / β. With estimates R_e, K_me and a robot whose gravity
    is g_e this is the controller of seed 001 Proposition 2.

    It is `pd_desired_gravity` scaled by R K_m⁻¹ with the torque-level gains K_p = K_m R⁻¹ K̄p and
    K_d = K_m R⁻¹ K̄d of seed 001 Comment 3 (one implementation of the law), and is computed that way.
    """
    scale = np.asarray(resistance_ohm, dtype=float) / np.asarray(torque_constant, dtype=float)   # V/(N·m)
    return scale * pd_desired_gravity(robot, q, dq, qd, dqd, ddqd, kp / scale, kd / scale)
