"""Batched closed-loop rollouts of seed 000's π/4 step: a population of gain sets at once (the GA's fitness).

Two engines, one plant:

* `fast` (the tuner's): one numba kernel runs the whole rollout of every gain set of a population, split in
  chunks over numba's threads (each chunk: the model's lane layout, one SIMD lane per gain set). Per control
  sample k (period T = 1/rate, zero-order hold):
    1. B, G and h = C θ̇ of the arm at (θ_k, θ̇_k) from the model's own lane kernels (omx_control.model.dynamics;
       h from ∂B/∂q by `_coriolis_vector`, without forming C);
    2. u_k = sat(law) with `omx_control.laws.set_point_torque_lanes` (the node's law, same arithmetic); the goal
       current u_k / k_t through the servo's clamp (and LSB with quantize), `omx_sim_driver.servo.
       ideal_joint_torque`; the joint torque τ_k is held over the period (ideal motor, DESIGN §6), or with
       `dc_motor` the servo's electrical step `omx_sim_driver.servo.dc_step` gives the mean torque and its back-EMF
       slope per integration step, as `ServoBank.motor_torque` does for the Plant;
    3. one step (or `substeps` steps) of M θ̈ + C θ̇ + G = τ_k (seed 000 eq. 44) over T (`INTEGRATORS`): k1 = θ̈
       at the sample reuses step 1's B, h, G — the law's G(θ_k) is the plant's first stage —, k2 = θ̈ at the
       predictor; then the joint limits as the plant applies them: a joint resting on a stop and pushed outward
       at the start of a step is held over it (reduced dynamics of the free joints, `_hold_at_stops`), and after
       the step an inelastic stop (clamp, outward velocity 0).
  `verlet` (default) evaluates the model once per period, `heun` twice. Measured on the five Table III sets at
  4 kHz against the RK4 reference below: verlet within 0.15 % (J0; 0.04 % the other indices), heun 0.03 %
  (test_tuner.py allows 0.5 %). Early abort (`_chunk`): an arm whose running criterion passes a threshold
  stops; the GA uses it for offspring that cannot survive.
* `plant`: the driver's own code in a Python loop over the samples: `omx_sim_driver.plant.Plant` (classical
  RK4, `substeps` per period, any motor model, hard stops with held joints) with an `omx_sim_driver.servo.
  ServoBank`, and the numpy law + saturation of `omx_control.laws` exactly as `omx_controller` calls them.
  It is the accuracy reference (rate 4 kHz, 5 substeps = RK4 at 20 kHz), the per-individual baseline of
  bench/bench_tuner.py, and the cross-check of the fast engine's `dc_motor` (test_tuner.py).

Indices (DESIGN §7, seed 000 Tables II/IV) follow `omx_control.metrics.performance_indices` over the samples
t_k = k T, k = 0..N (N = duration · rate) with e = θd − θ, ė = −θ̇ (set point) and ë = np.gradient(ė)
(second-order central differences, one-sided at the ends), trapezoidal rule: the fast kernel accumulates the
same sums while it runs (test: equal to metrics' on the recorded signals to 1e-9).

Joint limits as the driver's Plant: a joint resting on a stop and pushed outward is held (reduced dynamics of the
free joints), decided once per period at the sample (the Plant decides per substep, with the same rule); a joint
reaching a stop is clamped with its outward velocity zeroed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from omx_control import laws, metrics
from omx_control.kernel_cache import drop_stale_kernel_cache
from omx_control.model import dynamics as _dyn
from omx_control.model import load_robot
from omx_sim_driver.servo import (ServoBank, dc_motor_substeps, dc_step, ideal_joint_torque, load_servo_params,
                                  quantized_reading)

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

INDEX_NAMES = ("IAE", "ISE", "ITAE", "ITSE", "L", "L_de", "J0")
"""Columns of the kernel's index array (ONI = L / ISE is derived)."""

PAPER_STEP = np.array([math.pi / 4, -math.pi / 4, -math.pi / 4, -math.pi / 4])
"""Seed 000's step θd = θ_init + π/4 in DH angles: q = 0 -> (π/4, −π/4, −π/4, −π/4) URDF (DESIGN §7)."""


def _drop_stale_kernel_cache() -> None:
    """This module's kernel has the model, law and servo kernels it calls compiled in (omx_control.kernel_cache)."""
    from omx_sim_driver import servo
    drop_stale_kernel_cache(__file__, [m.__file__ for m in (_dyn, laws, servo)])


_drop_stale_kernel_cache()


# ------------------------------------------------------------------------------------------------ the kernel
HEUN, VERLET = 0, 1
INTEGRATORS = {"heun": HEUN, "verlet": VERLET}
"""Integrators of the fast engine, with τ_k held over the period h = T:
heun   — Heun (RK2): k1 = θ̈(θ_k, θ̇_k), k2 = θ̈(θ_k + h θ̇_k, θ̇_k + h k1),
         θ_{k+1} = θ_k + h/2 (θ̇_k + θ̇_k + h k1), θ̇_{k+1} = θ̇_k + h/2 (k1 + k2). Two model evaluations per period
         (the first shared with the law's G(θ_k)).
verlet — velocity Verlet with Heun's velocity corrector: θ_{k+1} = θ_k + h θ̇_k + h²/2 k1,
         k2 = θ̈(θ_{k+1}, θ̇_k + h k1), θ̇_{k+1} = θ̇_k + h/2 (k1 + k2). k2's evaluation is at the next sample's
         position, so its B(θ_{k+1}), G(θ_{k+1}) and ∂B/∂q serve the next period's k1 and the law (only C·θ̇
         is redone at θ̇_{k+1}): one model evaluation per period. Second order like Heun (test_tuner.py)."""

@nb.njit(**_JIT)
def _bcg(lanes, ws, q, dq, h, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity):
    """B (ws[20]), ∂B/∂q (ws[7]), G (ws[22]) and h = C q̇ (into h (n, ≥ L)) at q, dq (n, ≥ L) for the first
    L = len(lanes) lanes, by the model's lane kernels (the plant needs C only times q̇: `_coriolis_vector`)."""
    (_, e, o, cm, iw, jv, pw, db, dv, wk, lo, rhs, y, r, rj, rq, qw, dqw, tw, fw, bw, cw, gw, dgw, aw) = ws
    _dyn._frames(lanes, kind, joint_xyz, joint_rot, axis, com, inertia, q, e, o, cm, iw, r, rj, rq)
    _dyn._jacobians(lanes, e, o, cm, iw, jv, pw)
    _dyn._mass_matrix(lanes, mass, e, jv, pw, bw)
    _dyn._mass_matrix_derivative(lanes, mass, e, jv, pw, db, dv, wk)
    _dyn._coriolis_vector(lanes, db, dq, lo, h)
    _dyn._gravity(lanes, mass, gravity, jv, gw)


@nb.njit(**_JIT)
def _gravity_only(lanes, ws, q, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity):
    """G (ws[22]) at q (n, ≥ L) for the first L = len(lanes) lanes."""
    (_, e, o, cm, iw, jv, pw, db, dv, wk, lo, rhs, y, r, rj, rq, qw, dqw, tw, fw, bw, cw, gw, dgw, aw) = ws
    _dyn._frames(lanes, kind, joint_xyz, joint_rot, axis, com, inertia, q, e, o, cm, iw, r, rj, rq)
    _dyn._jacobians(lanes, e, o, cm, iw, jv, pw)
    _dyn._gravity(lanes, mass, gravity, jv, gw)


@nb.njit(**_JIT)
def _accel(lanes, ws, tau, h, out):
    """θ̈ = B⁻¹ (τ − h − G) into out (n, ≥ L), h = C θ̇ (n, ≥ L), with the B, G left in ws by `_bcg`."""
    (_, e, o, cm, iw, jv, pw, db, dv, wk, lo, rhs, y, r, rj, rq, qw, dqw, tw, fw, bw, cw, gw, dgw, aw) = ws
    _dyn._bias_rhs(lanes, tau, h, gw, rhs)
    _dyn._solve_spd(lanes, bw, rhs, fw, out, lo, y)


@nb.njit(**_JIT)
def _swap_lanes(a, b, arrays2, arrays1, db, bw):
    """Exchange lanes a and b of every per-lane array (the last axis is the lane)."""
    for arr in arrays2:
        for i in range(arr.shape[0]):
            arr[i, a], arr[i, b] = arr[i, b], arr[i, a]
    for arr in arrays1:
        arr[a], arr[b] = arr[b], arr[a]
    n = bw.shape[0]
    for i in range(n):
        for j in range(n):
            bw[i, j, a], bw[i, j, b] = bw[i, j, b], bw[i, j, a]
            for m in range(n):
                db[i, j, m, a], db[i, j, m, b] = db[i, j, m, b], db[i, j, m, a]


@nb.njit(**_JIT)
def _hold_at_stops(lanes, ws, tau, q, dq, hq, k1, lower, upper):
    """The plant's held joints (omx_sim_driver.plant._integrate_arms): a joint resting on a stop (θ at the bound,
    θ̇ not away from it) whose θ̈ in k1 points outward is held for the period — θ̇ = 0, θ̈ = 0 in every stage (the
    free mask ws[19], False there) — and the free joints follow the reduced dynamics B_ff θ̈_f = (τ − h − G)_f
    (`_dyn._solve_spd`); k1 is solved again until the held set no longer changes (each joint changes at most
    once: it only gets held). Returns whether any joint is held (the caller frees them after the period).
    B, ∂B/∂q, G in ws are at θ_k; h = C θ̇ is redone if a held joint's θ̇ was not already 0."""
    L = len(lanes)
    n = q.shape[0]
    fw, db = ws[19], ws[7]
    held = False
    for _it in range(n):
        changed = False
        moved = False
        for i in range(n):
            for l in range(L):
                if fw[i, l] and ((q[i, l] <= lower[i] and dq[i, l] <= 0.0 and k1[i, l] < 0.0)
                                 or (q[i, l] >= upper[i] and dq[i, l] >= 0.0 and k1[i, l] > 0.0)):
                    fw[i, l] = False
                    moved = moved or dq[i, l] != 0.0
                    dq[i, l] = 0.0
                    changed = True
        if not changed:
            break
        held = True
        if moved:
            _dyn._coriolis_vector(lanes, db, dq, ws[10], hq)
        _accel(lanes, ws, tau, hq, k1)
    return held


CHUNKS_PER_THREAD = 1
"""Chunks of the population per numba thread (see FastRollout.__call__)."""

ABORT_EVERY = 16
"""Samples between the checks of the running criterion against the abort threshold."""


@nb.njit(**_JIT)
def _chunk(lo_arm, hi_arm, width, integrator, kp, kd, q0, qd, g_qd, h, steps, law_code, torque_limit, kt, i_limit,
           lsb, pos_res, vel_res, quantize, lower, upper, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity,
           mismatch, mass_c, com_c, inertia_c, out, rec_q, rec_dq, rec_u, record, abort_codes, abort_above, delay,
           tau_hold, dc, motor, saturate, nsub):
    """Rollouts of arms lo_arm..hi_arm-1 in one chunk of `width` lanes.

    Motor: τ (the torque k_t I* the clamped goal current I* commands) acts at once and is held over the period
    (ideal), or with `dc` the servo's electrical state follows `omx_sim_driver.servo.dc_step` (motor = (R_a, L,
    K_b, β, V_supply) per joint, V used when `saturate`) from the present current of each lane, q̇ held at the
    start of each of the `nsub` integration steps: the step's torque is k_t × the mean current, less the back-EMF
    damping k_t |∂I/∂q̇| (q̇ − q̇_start) in the predictor stage, and the present current then follows q̇ along that
    slope — `ServoBank.motor_torque` / `follow_velocity` as the Plant calls them once per substep.

    Command delay: the joint torque of sample k acts over period k + delay (whole periods; `delay` 0 is the
    lockstep loop); before the first one arrives, tau_hold (n,) (the law's holding torque at q0) acts, as the
    command in force before the step.

    Early abort (exact for the GA's elitist survival): an arm with abort_codes[arm] = c >= 0 whose running
    integral of index c (a lower bound of its final value: every integrand is >= 0) exceeds abort_above[arm]
    stops (arms of one call may watch different indices: `omx_tuner --all` rolls the five criteria's offspring
    out together); its row gets the partial indices, J0 = 0 and column 7 = 1 (aborted). Aborted lanes are
    swapped to the end and the lane loops shrink to the arms still running."""
    n = q0.shape[0]
    count = hi_arm - lo_arm
    if count <= 0:
        return
    ws = _dyn._workspace(n, np.empty(width))
    wsc = _dyn._workspace(n, np.empty(width))          # the controller's model (payload mismatch only)
    fw, db, bw, gw = ws[19], ws[7], ws[20], ws[22]
    act = count                                        # lanes still running: 0..act-1
    lanes = np.empty(act)
    kpl, kdl = np.empty((n, width)), np.empty((n, width))
    _dyn._load(kp, lo_arm, count, kpl)
    _dyn._load(kd, lo_arm, count, kdl)
    q, dq = np.empty((n, width)), np.empty((n, width))
    qp, dqp = np.empty((n, width)), np.empty((n, width))
    k1, k2 = np.empty((n, width)), np.empty((n, width))
    hq = np.empty((n, width))                          # h = C θ̇ of the last model evaluation
    u, tau, glaw = np.zeros((n, width)), np.empty((n, width)), np.empty((n, width))
    ring = np.empty((delay + 1, n, width))            # delay > 0: τ of the last delay + 1 samples, by k % (delay+1)
    for j in range(delay + 1):
        for i in range(n):
            for l in range(width):
                ring[j, i, l] = tau_hold[i]
    acting = tau
    cur = np.zeros((n, width))                         # dc: present current per lane, A (ServoBank starts at 0)
    drive, pred = np.empty((n, width)), np.empty((n, width))   # dc: the period's mean torque, the predictor's
    damp, slope, v0 = np.empty((n, width)), np.empty((n, width)), np.empty((n, width))
    de_prev, de_cur = np.zeros((n, width)), np.zeros((n, width))
    # what the controller sees (and the indices are computed on): the state, or its quantized report
    qr, dqr = (np.empty((n, width)), np.empty((n, width))) if quantize else (q, dq)
    own_gravity = mismatch or quantize      # the law's G(θ) is not the plant's G at the true state
    for i in range(n):
        for l in range(width):
            q[i, l] = q0[i]
            dq[i, l] = 0.0
            fw[i, l] = True
            glaw[i, l] = g_qd[i]
    # per lane running sums of the integrands (trapezoid: interior weight 1, ends 1/2, times T at the end)
    s_iae, s_ise, s_itae, s_itse = np.zeros(width), np.zeros(width), np.zeros(width), np.zeros(width)
    s_l, s_lde = np.zeros(width), np.zeros(width)
    bad = np.zeros(width)
    a_sum, q_sum, v_sum = np.zeros(width), np.zeros(width), np.zeros(width)    # per-lane sums over the joints
    arm = np.empty(width)                              # arm index (float: swapped with the other lane arrays)
    for l in range(width):
        arm[l] = lo_arm + min(l, count - 1)
    sums = (s_iae, s_ise, s_itae, s_itse, s_l, s_lde)
    watched = False
    for s in range(lo_arm, hi_arm):
        watched = watched or abort_codes[s] >= 0
    for k in range(steps + 1):
        if watched and k % ABORT_EVERY == 0 and 0 < k < steps:
            l = 0
            while l < act:
                s = int(arm[l])
                code = abort_codes[s]
                if code >= 0 and h * sums[code][l] > abort_above[s]:
                    for c in range(6):
                        out[s, c] = h * sums[c][l]
                    out[s, 6] = 0.0
                    out[s, 7] = 1.0
                    act -= 1
                    if l != act:
                        _swap_lanes(l, act, (q, dq, kpl, kdl, de_prev, de_cur, gw, cur),
                                    (s_iae, s_ise, s_itae, s_itse, s_l, s_lde, bad, arm), db, bw)
                        if delay > 0:
                            for j in range(delay + 1):
                                for i in range(n):
                                    held = ring[j, i, l]
                                    ring[j, i, l] = ring[j, i, act]
                                    ring[j, i, act] = held
                    continue        # lane l now holds another arm
                l += 1
            if act == 0:
                return
            if act != len(lanes):
                lanes = np.empty(act)
        L = act
        if quantize:
            for i in range(n):
                for l in range(L):
                    qr[i, l] = quantized_reading(q[i, l], pos_res)
                    dqr[i, l] = quantized_reading(dq[i, l], vel_res)
        # sample k: θ_k, θ̇_k; the law (and the plant's first stage) at this state
        if k < steps:
            if integrator == HEUN or k == 0:
                _bcg(lanes, ws, q, dq, hq, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity)
            else:       # VERLET: B, G (and ∂B/∂q) of θ_k are those of the last evaluation; C θ̇ at the new θ̇_k
                _dyn._coriolis_vector(lanes, db, dq, ws[10], hq)
            if law_code == 0:
                if own_gravity:
                    _gravity_only(lanes, wsc, qr, kind, joint_xyz, joint_rot, axis, mass_c, com_c, inertia_c,
                                  gravity)
                    laws.set_point_torque_lanes(law_code, wsc[22], qr, dqr, qd, kpl, kdl, torque_limit, u, L)
                else:
                    laws.set_point_torque_lanes(law_code, gw, q, dq, qd, kpl, kdl, torque_limit, u, L)
            else:
                laws.set_point_torque_lanes(law_code, glaw, qr, dqr, qd, kpl, kdl, torque_limit, u, L)
            for i in range(n):
                for l in range(L):
                    tau[i, l] = ideal_joint_torque(u[i, l] / kt[i], kt[i], i_limit[i], lsb, quantize)
            if delay > 0:       # τ_k waits: the one acting now is τ_{k−delay} ((k + 1) ≡ k − delay mod delay + 1)
                newest = ring[k % (delay + 1)]
                for i in range(n):
                    for l in range(L):
                        newest[i, l] = tau[i, l]
                acting = ring[(k + 1) % (delay + 1)]
        # indices at sample k (e = θd − θ, ė = −θ̇); ë of sample k−1 by np.gradient's formulas. Joint loops outside,
        # lane loops inside (they vectorise); each lane's sums over the joints are added in joint order as before.
        weight = 0.5 if (k == 0 or k == steps) else 1.0
        tk = k * h
        for l in range(L):
            a_sum[l] = 0.0
            q_sum[l] = 0.0
            v_sum[l] = 0.0
        for i in range(n):
            qdi = qd[i]
            for l in range(L):
                e = qdi - qr[i, l]
                a_sum[l] += abs(e)
                q_sum[l] += e * e
                v_sum[l] += dqr[i, l] * dqr[i, l]
        for l in range(L):
            s_iae[l] += weight * a_sum[l]
            s_ise[l] += weight * q_sum[l]
            s_itae[l] += weight * tk * a_sum[l]
            s_itse[l] += weight * tk * q_sum[l]
            s_lde[l] += weight * math.sqrt(v_sum[l])
            bad[l] = max(bad[l], 0.0 if (q_sum[l] < 1e300 and v_sum[l] < 1e300) else 1.0)
        if k == steps:
            for l in range(L):
                out[int(arm[l]), 6] = metrics.J0_WEIGHT * q_sum[l]
        if k >= 1:
            # ë at sample k−1: central (k−1 ≥ 1) or forward (k−1 = 0) difference of ė
            for l in range(L):
                a_sum[l] = 0.0                    # Σ ë² (scratch)
                v_sum[l] = 0.0                    # Σ ė² at k−1
            for i in range(n):
                for l in range(L):
                    de_new = -dqr[i, l]
                    if k == 1:
                        dde = (de_new - de_cur[i, l]) / h
                    else:
                        dde = (de_new - de_prev[i, l]) / (2.0 * h)
                    a_sum[l] += dde * dde
                    v_sum[l] += de_cur[i, l] * de_cur[i, l]
            w = 0.5 if k == 1 else 1.0
            for l in range(L):
                s_l[l] += w * math.sqrt(v_sum[l] + a_sum[l])
            if k == steps:      # last sample: backward difference
                for l in range(L):
                    a_sum[l] = 0.0
                    v_sum[l] = 0.0
                for i in range(n):
                    for l in range(L):
                        de_new = -dqr[i, l]
                        dde = (de_new - de_cur[i, l]) / h
                        a_sum[l] += dde * dde
                        v_sum[l] += de_new * de_new
                for l in range(L):
                    s_l[l] += 0.5 * math.sqrt(v_sum[l] + a_sum[l])
        for i in range(n):
            for l in range(L):
                de_prev[i, l] = de_cur[i, l]
                de_cur[i, l] = -dqr[i, l]
        if record:
            for l in range(L):
                s = int(arm[l])
                for i in range(n):
                    rec_q[s, k, i] = qr[i, l]
                    rec_dq[s, k, i] = dqr[i, l]
                    rec_u[s, k, i] = u[i, l]       # at k = N: the last command, held
        if k == steps:
            break
        # the period with τ_k held, in nsub steps of hs = h / nsub: k1 at the start of each (at the sample: B, h, G
        # from above; at a later one a new evaluation (heun) or the last predictor's B, G with C θ̇ redone (verlet)),
        # k2 after the predictor
        hs = h / nsub
        for sub in range(nsub):
            if sub > 0:
                if integrator == HEUN:
                    _bcg(lanes, ws, q, dq, hq, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity)
                else:
                    _dyn._coriolis_vector(lanes, db, dq, ws[10], hq)
            torque = acting
            if dc:
                r_a, ind, kb, beta, v_sup = motor
                for i in range(n):
                    for l in range(L):
                        i_end, i_mean, di_dv = dc_step(cur[i, l], acting[i, l] / kt[i], dq[i, l], r_a[i], ind[i],
                                                       kb[i], beta[i], v_sup[i], hs, saturate)
                        cur[i, l] = i_end
                        slope[i, l] = di_dv
                        drive[i, l] = kt[i] * i_mean
                        damp[i, l] = -kt[i] * di_dv
                        v0[i, l] = dq[i, l]
                torque = drive
            _accel(lanes, ws, torque, hq, k1)
            held = _hold_at_stops(lanes, ws, torque, q, dq, hq, k1, lower, upper)
            if integrator == HEUN:
                for i in range(n):
                    for l in range(L):
                        qp[i, l] = q[i, l] + hs * dq[i, l]
                        dqp[i, l] = dq[i, l] + hs * k1[i, l]
            else:           # VERLET: the new position θ_k + h θ̇_k + h²/2 θ̈_k is where k2 is evaluated
                for i in range(n):
                    for l in range(L):
                        qn = q[i, l] + hs * dq[i, l] + 0.5 * hs * hs * k1[i, l]
                        qp[i, l] = min(max(qn, lower[i]), upper[i])
                        dqp[i, l] = dq[i, l] + hs * k1[i, l]
            _bcg(lanes, ws, qp, dqp, hq, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity)
            if dc:          # the predictor stage's torque: the mean less the back-EMF damping of its velocity change
                for i in range(n):
                    for l in range(L):
                        pred[i, l] = drive[i, l] - damp[i, l] * (dqp[i, l] - v0[i, l])
                torque = pred
            _accel(lanes, ws, torque, hq, k2)
            for i in range(n):
                for l in range(L):
                    if integrator == HEUN:
                        qn = q[i, l] + 0.5 * hs * (dq[i, l] + dqp[i, l])
                    else:
                        qn = q[i, l] + hs * dq[i, l] + 0.5 * hs * hs * k1[i, l]
                    vn = dq[i, l] + 0.5 * hs * (k1[i, l] + k2[i, l])
                    if qn < lower[i]:                   # inelastic hard stop, as the plant
                        qn = lower[i]
                        if vn < 0.0:
                            vn = 0.0
                    elif qn > upper[i]:
                        qn = upper[i]
                        if vn > 0.0:
                            vn = 0.0
                    q[i, l] = qn
                    dq[i, l] = vn
            if dc:              # ServoBank.follow_velocity: the current follows q̇ along the slope of its equilibrium
                for i in range(n):
                    for l in range(L):
                        cur[i, l] += slope[i, l] * (dq[i, l] - v0[i, l])
            if held:
                for i in range(n):
                    for l in range(L):
                        fw[i, l] = True
    for l in range(L):
        s = int(arm[l])
        out[s, 0] = h * s_iae[l]
        out[s, 1] = h * s_ise[l]
        out[s, 2] = h * s_itae[l]
        out[s, 3] = h * s_itse[l]
        out[s, 4] = h * s_l[l]
        out[s, 5] = h * s_lde[l]
        out[s, 7] = 0.0
        if bad[l] != 0.0 or not (out[s, 6] < 1e300):
            for c in range(7):
                out[s, c] = np.inf


@nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", parallel=True)
def rollout_kernel(integrator, kp, kd, q0, qd, g_qd, h, steps, law_code, torque_limit, kt, i_limit, lsb, pos_res,
                   vel_res, quantize,
                   lower, upper, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, mismatch, mass_c, com_c,
                   inertia_c, chunks, width, out, rec_q, rec_dq, rec_u, record, abort_codes, abort_above, delay,
                   tau_hold, dc, motor, saturate, nsub):
    """All rollouts of a population (kp, kd (P, n)) split into `chunks` chunks of `width` lanes on numba's
    threads; indices into out (P, 8) (INDEX_NAMES, then the aborted flag), and with `record` θ and u into
    rec_q, rec_u (P, N+1, n). abort_codes/abort_above, delay/tau_hold, dc/motor/saturate, nsub: see `_chunk`."""
    num = kp.shape[0]
    for c in nb.prange(chunks):
        lo_arm = c * width
        hi_arm = min(num, lo_arm + width)
        _chunk(lo_arm, hi_arm, width, integrator, kp, kd, q0, qd, g_qd, h, steps, law_code, torque_limit, kt,
               i_limit, lsb, pos_res, vel_res, quantize, lower, upper, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity,
               mismatch, mass_c, com_c, inertia_c, out, rec_q, rec_dq, rec_u, record, abort_codes, abort_above,
               delay, tau_hold, dc, motor, saturate, nsub)


# --------------------------------------------------------------------------------------------- the Python face
MAX_DELAY_PERIODS = 10
"""Largest command delay a task simulates (the controller's fallback gains are verified up to 10 periods)."""
MAX_SUBSTEPS = 100
"""Most integration steps per control period a task asks for (`StepTask.substeps`)."""


def auto_substeps(motor_model: str, rate_hz: float) -> int:
    """Integration steps per control period that the motor model needs: 1 for the ideal motor (within 0.15 % of
    20 kHz RK4 at 4 kHz); dc_motor: `servo.dc_motor_substeps` (steps of at most 50 µs: 5 at 4 kHz, 20 at 1 kHz), at
    most MAX_SUBSTEPS."""
    if motor_model != "dc_motor":
        return 1
    return min(MAX_SUBSTEPS, dc_motor_substeps(rate_hz))


def holding_torque(task, robot) -> np.ndarray:
    """(n,) N·m: the task's law at rest at q0 with θd = q0, saturated — the command in force before the step (what a
    delayed loop applies until the step's first command acts)."""
    q0 = np.asarray(task.q0, dtype=float)
    zero = np.zeros_like(q0)
    return laws.control_torque(task.law, robot, q0, zero, q0, zero, zero, zero, zero, task.torque_limit_nm)



@dataclass(frozen=True)
class StepTask:
    """What a rollout simulates: seed 000's π/4 step by default (DESIGN §7, issue 8).

    rate_hz: control rate (ZOH); duration_s: t_f; step_rad: the step (added to q0 on every joint in DH angles,
    i.e. (s, −s, −s, −s) in URDF angles for the OM-X); torque_limit_nm: |u| bound; law: a SET_POINT_LAWS name;
    payload_kg: point mass at the end effector of the *plant* (the controller keeps the nominal model);
    delay_periods: whole periods between a sample and the period its command acts in (0: the lockstep driver; 1:
    ros2_control's read → update → write cycle, the command of one update written at the next; the law's holding
    torque at q0 acts until the first one does);
    motor_model: the servo's (`ideal` or `dc_motor`, both engines); quantize: the driver's `quantize` — the
    controller and the indices see the servo's reports (4096 pulses/rev, 0.229 rpm), goal currents in 2.69 mA LSB;
    substeps: integration steps per control period (the driver's `substeps`; its auto value at 4 kHz is 1, 5 for
    dc_motor in lockstep). The
    ideal motor needs 1 (within 0.15 % of 20 kHz RK4). dc_motor needs 5 at 4 kHz for L: the back-EMF damping of the
    voltage-saturated motor, K_t K_b / R_a = 0.80 N·m·s/rad, is stiff on the light wrist joint, and at one step per
    period joint 4's velocity after the first period is −4.69 rad/s against −2.72 (L 5 % high, the integral indices
    0.05 %)."""

    robot: str = "omx_x"
    rate_hz: float = 4000.0
    duration_s: float = 1.0
    step_rad: float = math.pi / 4
    torque_limit_nm: float = 4.0
    law: str = "pdgc"
    payload_kg: float = 0.0
    motor_model: str = "ideal"
    quantize: bool = False
    servo: str = "xm430_w350"
    q0: tuple = field(default=(0.0, 0.0, 0.0, 0.0))
    delay_periods: int = 0
    substeps: int = 1

    @property
    def steps(self) -> int:
        return int(round(self.duration_s * self.rate_hz))

    @property
    def goal(self) -> np.ndarray:
        """θd (n,) rad in URDF angles: q0 + step · (1, −1, −1, −1) (the DH → URDF signs of DESIGN §4)."""
        signs = np.array([1.0, -1.0, -1.0, -1.0])
        return np.asarray(self.q0, dtype=float) + self.step_rad * signs

    def times(self) -> np.ndarray:
        return np.arange(self.steps + 1) / self.rate_hz


def check_task(task: StepTask) -> None:
    """ValueError with the reason when the task cannot be simulated."""
    if task.law not in laws.SET_POINT_LAWS:
        raise ValueError(f"law {task.law!r}: the tuner simulates set-point laws {', '.join(laws.SET_POINT_LAWS)}"
                         " (for a step, pd_feedforward equals pdgc and pd_feedforward_desired equals "
                         "pd_desired_gravity)")
    if not (math.isfinite(task.rate_hz) and task.rate_hz > 0):
        raise ValueError(f"rate must be > 0 Hz, got {task.rate_hz}")
    if not (math.isfinite(task.duration_s) and task.duration_s > 0) or task.steps < 2:
        raise ValueError(f"duration must be > 0 s and give >= 2 samples at the rate, got {task.duration_s}")
    if not (math.isfinite(task.torque_limit_nm) and task.torque_limit_nm > 0):
        raise ValueError(f"torque limit must be > 0 N·m, got {task.torque_limit_nm}")
    if not (math.isfinite(task.payload_kg) and task.payload_kg >= 0):
        raise ValueError(f"payload must be >= 0 kg, got {task.payload_kg}")
    if not (isinstance(task.substeps, (int, np.integer)) and 1 <= task.substeps <= MAX_SUBSTEPS):
        raise ValueError(f"substeps must be a whole number 1..{MAX_SUBSTEPS}, got {task.substeps}")
    if not (isinstance(task.delay_periods, (int, np.integer)) and 0 <= task.delay_periods <= MAX_DELAY_PERIODS):
        raise ValueError(f"delay must be a whole number of periods 0..{MAX_DELAY_PERIODS}, got {task.delay_periods}")
    robot = load_robot(task.robot)
    if robot.n != 4 or robot.chain_map is not None:
        raise ValueError(f"robot {robot.name!r}: the tuner's step is defined for the 4-joint OM-X chain")
    if not robot.within_limits(task.goal):
        raise ValueError(f"step {task.step_rad} rad puts the goal {np.round(task.goal, 4).tolist()} rad outside "
                         "the joint limits")


@dataclass
class Rollouts:
    """Result of a population's rollouts: indices dict of (P,) arrays (INDEX_NAMES + ONI); with record, the
    time (N+1,), θ (P, N+1, n), the commanded torque u (P, N+1, n) and θ̇ (P, N+1, n)."""

    indices: dict
    t: np.ndarray | None = None
    q: np.ndarray | None = None
    u: np.ndarray | None = None
    dq: np.ndarray | None = None


class FastRollout:
    """The fused Heun kernel for one task (model arrays prepared once). `threads` numba threads (default all)."""

    def __init__(self, task: StepTask, threads: int | None = None, integrator: str = "verlet"):
        check_task(task)
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
        self.integrator = integrator
        self.task = task
        self.threads = nb.config.NUMBA_NUM_THREADS if threads is None else max(1, min(int(threads),
                                                                                     nb.config.NUMBA_NUM_THREADS))
        nominal = load_robot(task.robot)
        self.nominal = nominal
        self.plant_robot = nominal.with_payload(task.payload_kg) if task.payload_kg else nominal
        servo = ServoBank(load_servo_params(task.servo), (nominal.n,), motor_model=task.motor_model,
                          quantize=task.quantize)
        self.kt = np.ascontiguousarray(servo.torque_constant, dtype=float)
        self.i_limit = np.ascontiguousarray(servo.current_limit_a, dtype=float)
        units = servo.units
        self.lsb = float(units.current_a_per_lsb) if units is not None else 1.0
        self.pos_res = float(units.position_rad_per_pulse) if units is not None else 1.0
        self.vel_res = float(units.velocity_rad_s_per_lsb) if units is not None else 1.0
        n = nominal.n
        self.torque_limit = np.full(n, float(task.torque_limit_nm))
        self.qd = np.ascontiguousarray(task.goal)
        self.q0 = np.ascontiguousarray(np.asarray(task.q0, dtype=float))
        self.g_qd = np.ascontiguousarray(nominal.gravity(self.qd))
        c, cn = self.plant_robot.chain, nominal.chain
        self._chain = (c.joint_kind, c.joint_xyz, c.joint_rot, c.axis, c.mass, c.com, c.inertia,
                       self.plant_robot.gravity_vector)
        self._nominal = (cn.mass, cn.com, cn.inertia)
        self.lower = np.ascontiguousarray(self.plant_robot.lower, dtype=float)
        self.upper = np.ascontiguousarray(self.plant_robot.upper, dtype=float)
        # the dc_motor's electrical parameters as the ServoBank has them per joint (zeros: ideal motor, unused;
        # V_supply None: not saturated)
        self.dc = task.motor_model == "dc_motor"
        electrical = servo.dc_motor_arrays if self.dc else (None,) * 5
        self.saturate = electrical[4] is not None
        self.motor = tuple(np.zeros(n) if x is None else np.ascontiguousarray(x, dtype=float) for x in electrical)
        hold = holding_torque(task, nominal)              # the goal current's servo path, as in the kernel
        self.tau_hold = np.ascontiguousarray([ideal_joint_torque(hold[i] / self.kt[i], self.kt[i], self.i_limit[i],
                                                                 self.lsb, bool(task.quantize)) for i in range(n)])

    def __call__(self, kp, kd, record: bool = False, abort_index=None, abort_above=None) -> Rollouts:
        """Rollouts of kp, kd (P, n). abort_index (an INDEX_NAMES criterion, or one per arm, None for an arm that
        runs to the end) and abort_above (P,): stop an arm once its running index exceeds its threshold
        (indices["aborted"] = 1, partial values, J0 = 0)."""
        kp = np.ascontiguousarray(np.atleast_2d(np.asarray(kp, dtype=float)))
        kd = np.ascontiguousarray(np.atleast_2d(np.asarray(kd, dtype=float)))
        if kp.shape != kd.shape or kp.shape[1] != self.nominal.n:
            raise ValueError(f"kp and kd must be (P, {self.nominal.n}), got {kp.shape} and {kd.shape}")
        num, n = kp.shape
        task = self.task
        steps = task.steps
        # several chunks per thread: rollouts stopped early leave chunks of unequal cost, and numba's threads
        # take the next chunk when done (measured best at CHUNKS_PER_THREAD chunks of >= 16 lanes)
        chunks = max(1, min(self.threads * CHUNKS_PER_THREAD, num // 16))
        width = (-(-num // chunks) + 7) // 8 * 8           # lanes per chunk, a multiple of the SIMD width
        chunks = -(-num // width)
        out = np.zeros((num, len(INDEX_NAMES) + 1))
        rec_shape = (num, steps + 1, n) if record else (0, 1, n)
        rec_q, rec_dq, rec_u = np.zeros(rec_shape), np.zeros(rec_shape), np.zeros(rec_shape)
        codes, above = abort_codes(abort_index, num, record), np.full(num, np.inf)
        if np.any(codes >= 0):
            above = np.array(np.broadcast_to(np.asarray(abort_above, dtype=float), (num,)))     # own, writeable
        nb.set_num_threads(max(1, min(self.threads, chunks)))
        rollout_kernel(INTEGRATORS[self.integrator], kp, kd, self.q0, self.qd, self.g_qd, 1.0 / task.rate_hz,
                       steps, laws.SET_POINT_LAWS[task.law], self.torque_limit, self.kt, self.i_limit, self.lsb,
                       self.pos_res, self.vel_res, bool(task.quantize), self.lower, self.upper, *self._chain, bool(task.payload_kg),
                       *self._nominal, chunks, width, out, rec_q, rec_dq, rec_u, bool(record), codes, above,
                       int(task.delay_periods), self.tau_hold, self.dc, self.motor, self.saturate,
                       int(task.substeps))
        indices = {name: out[:, j].copy() for j, name in enumerate(INDEX_NAMES)}
        indices["aborted"] = out[:, len(INDEX_NAMES)] != 0.0
        with np.errstate(invalid="ignore", divide="ignore"):
            indices["ONI"] = indices["L"] / indices["ISE"]
        if not record:
            return Rollouts(indices)
        return Rollouts(indices, task.times(), rec_q, rec_u, rec_dq)


def abort_codes(abort_index, num: int, record: bool = False) -> np.ndarray:
    """The kernel's abort_codes (num,) int64: the INDEX_NAMES column each arm's early abort watches, −1 for none.
    abort_index: None (no arm stops early; also whenever the run is recorded), one criterion for every arm, or a
    sequence of num criteria or None."""
    if abort_index is None or record:
        return np.full(num, -1, dtype=np.int64)
    names = [abort_index] * num if isinstance(abort_index, str) else list(abort_index)
    if len(names) != num:
        raise ValueError(f"abort_index: {len(names)} criteria for {num} arms")
    unknown = sorted({str(x) for x in names if x is not None and x not in INDEX_NAMES})
    if unknown:
        raise ValueError(f"abort_index {', '.join(unknown)}: not one of {', '.join(INDEX_NAMES)}")
    return np.array([-1 if x is None else INDEX_NAMES.index(x) for x in names], dtype=np.int64)


def plant_rollout(task: StepTask, kp, kd, substeps: int | None = None, record: bool = False) -> Rollouts:
    """The driver's and the controller's own code, batched over the population in a Python loop over the
    samples: Plant (RK4, `substeps` per period, default the task's) + ServoBank + `laws.control_torque` of the
    numpy law, ZOH.
    Indices by `metrics.performance_indices` on the samples (ė = −θ̇ measured, as the Table IV test)."""
    check_task(task)
    substeps = task.substeps if substeps is None else substeps
    kp = np.atleast_2d(np.asarray(kp, dtype=float))
    kd = np.atleast_2d(np.asarray(kd, dtype=float))
    from omx_sim_driver.plant import Plant
    nominal = load_robot(task.robot)
    num, n = kp.shape
    servos = ServoBank(load_servo_params(task.servo), (num, n), motor_model=task.motor_model,
                       quantize=task.quantize)
    plant = Plant(nominal, servos, rate_hz=task.rate_hz, substeps=substeps, q0=np.asarray(task.q0, float),
                  payload_kg=task.payload_kg)
    law = laws.get_law(task.law)
    qd = np.array(np.broadcast_to(task.goal, (num, n)))      # writeable: numba warns on read-only views
    zero = np.zeros((num, n))
    steps = task.steps
    qs, dqs, us = np.empty((steps + 1, num, n)), np.empty((steps + 1, num, n)), np.zeros((steps + 1, num, n))
    limit = task.torque_limit_nm
    pending = [np.broadcast_to(holding_torque(task, nominal), (num, n))] * task.delay_periods   # commands on the way
    for k in range(steps + 1):
        q, dq, _current, _effort = plant.report()      # what the driver publishes (quantized with quantize)
        qs[k], dqs[k] = q, dq
        if k == steps:
            break
        u = laws.saturate(law(nominal, q, dq, qd, zero, zero, kp, kd), limit)
        us[k] = u
        pending.append(u)
        plant.step(pending.pop(0) / servos.torque_constant)
    us[steps] = us[steps - 1]
    t = task.times()
    e = np.moveaxis(task.goal - qs, 0, 1)
    with np.errstate(all="ignore"):
        got = metrics.performance_indices(t, e, de=-np.moveaxis(dqs, 0, 1))
    indices = {name: np.asarray(got[name], dtype=float) for name in (*INDEX_NAMES, "ONI")}
    if not record:
        return Rollouts(indices)
    return Rollouts(indices, t, np.moveaxis(qs, 0, 1), np.moveaxis(us, 0, 1), np.moveaxis(dqs, 0, 1))


def choose_engine(engine: str = "auto") -> str:
    """The engine `auto` stands for: the fast kernel (every motor model; the plant engine is its cross-check)."""
    return "fast" if engine == "auto" else engine


def make_evaluator(task: StepTask, engine: str = "auto", threads: int | None = None, integrator: str = "verlet"):
    """A function (kp (P, n), kd (P, n), record=False) -> Rollouts for the task: the fast kernel (engine 'fast' or
    'auto') or the plant engine (engine='plant')."""
    engine = choose_engine(engine)
    if engine == "fast":
        return FastRollout(task, threads, integrator)
    if engine == "plant":
        check_task(task)
        return lambda kp, kd, record=False: plant_rollout(task, kp, kd, record=record)
    raise ValueError(f"engine must be fast, plant or auto, got {engine!r}")
