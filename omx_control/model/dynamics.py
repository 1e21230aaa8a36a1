"""Euler–Lagrange dynamics of a serial revolute chain, by seed 000's systematic derivation (§II.B).

    tau = B(q) q̈ + C(q, q̇) q̇ + G(q)                                     seed 000 eq. (44)

* B from eq. (39): B = Σ_i m_i N_iᵀ N_i + W_iᵀ R_i I_i R_iᵀ W_i, with N_i the COM (linear) Jacobian of link i,
  eq. (26) (column j: e_j × r_ji), and W_i its angular Jacobian, eqs. (33)-(37) (column j: e_j), all in the world
  frame; R_i I_i R_iᵀ is eq. (39)'s Q_z I_i Q_zᵀ for a general axis.
* C from the Christoffel symbols, eqs. (48)-(49): c_ij = Σ_k c_ijk q̇_k (eq. 48 prints q̇_i; the sum runs over k),
  c_ijk = ½ (∂b_ij/∂q_k + ∂b_ik/∂q_j − ∂b_jk/∂q_i). ∂B/∂q_k is exact, not finite-differenced: for a revolute
  chain ∂e_j/∂q_k = e_k × e_j (k < j) and ∂c_i/∂q_k = e_k × (c_i − o_k) (k ≤ i), so every column of N_i and W_i
  and every rotated inertia has a closed-form derivative. With this C, Ḃ − 2C is skew-symmetric (eq. 50).
* G from eq. (47): G = ∂V/∂q with V = −Σ_i m_i gᵀ c_i (eq. 41), i.e. G = −Σ_i m_i N_iᵀ g, and its Jacobian
  ∂G/∂q (used by the gain bounds of seed 001 eq. 23) from the same derivatives of N_i.

The kernels are numba-compiled and work on one configuration; the `*_batch` kernels loop them over a leading
batch axis (tuner rollouts, benchmarks). `RobotModel` (robot.py) is the public face; the free functions here take
the packed `Chain` arrays. q in rad, q̇ in rad/s, torques in N·m, B in kg·m².
"""
from __future__ import annotations

import numba as nb
import numpy as np

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@nb.njit(**_JIT)
def make_workspace(n):
    """Scratch arrays for one configuration of an n-joint chain (kernels never allocate in their loops)."""
    return (np.empty((n, 3)),      # 0 e: joint axes, world
            np.empty((n, 3)),      # 1 o: joint origins, world
            np.empty((n, 3)),      # 2 c: link COMs, world
            np.empty((n, 3, 3)),   # 3 iw: link inertias about the COM, world
            np.empty((n, 3, n)),   # 4 jv: COM Jacobians N_i (seed 000 eq. 26)
            np.empty((n, 3, n)),   # 5 pw: iw_i e_j (inertia times the angular Jacobian columns, eq. 33)
            np.empty((n, n, n)),   # 6 db: db[k] = dB/dq_k
            np.empty((3, n)),      # 7 dv: dN_i/dq_k
            np.empty((n, 3)),      # 8 wk: e_k x e_j
            np.empty((n, n)),      # 9 Cholesky factor / Coriolis scratch
            np.empty(n),           # 10 right-hand side
            np.empty(n),           # 11 forward substitution
            np.empty((3, 3)),      # 12 link rotation
            np.empty((3, 3)),      # 13 joint frame rotation
            np.empty((3, 3)),      # 14 joint rotation
            np.empty(n, dtype=np.int64))   # 15 free-joint index


@nb.njit(**_JIT)
def _axis_rotation(u, angle, out):
    """Rodrigues: rotation by `angle` rad about the unit vector u."""
    c, s = np.cos(angle), np.sin(angle)
    v = 1.0 - c
    out[0, 0] = c + u[0] * u[0] * v
    out[0, 1] = u[0] * u[1] * v - u[2] * s
    out[0, 2] = u[0] * u[2] * v + u[1] * s
    out[1, 0] = u[1] * u[0] * v + u[2] * s
    out[1, 1] = c + u[1] * u[1] * v
    out[1, 2] = u[1] * u[2] * v - u[0] * s
    out[2, 0] = u[2] * u[0] * v - u[1] * s
    out[2, 1] = u[2] * u[1] * v + u[0] * s
    out[2, 2] = c + u[2] * u[2] * v


# Joint kinds (Chain.joint_kind): axis code 0/1/2 = ±x/±y/±z of the joint frame (sign in JOINT_NEGATIVE), 3 = any
# other axis; JOINT_ROTATED = the joint frame is rotated in its parent (URDF origin rpy ≠ 0). URDF axes are almost
# always coordinate axes and rpy zero: the kinematics then skips two 3×3 products per joint.
AXIS_GENERAL = 3
JOINT_NEGATIVE = 4
JOINT_ROTATED = 8


@nb.njit(**_JIT)
def _frames(q, kind, joint_xyz, joint_rot, axis, com, inertia, ws):
    """World-frame kinematics of every link (seed 000 eqs. 27-32 for any axes): fills ws e, o, c, iw and leaves
    the last link's rotation in ws[12]. The last link's origin is o[n-1]."""
    e, o, c, iw, r, rj, rq = ws[0], ws[1], ws[2], ws[3], ws[12], ws[13], ws[14]
    n = q.shape[0]
    r[:] = 0.0
    r[0, 0] = r[1, 1] = r[2, 2] = 1.0
    px = py = pz = 0.0
    for i in range(n):
        jx, jy, jz = joint_xyz[i, 0], joint_xyz[i, 1], joint_xyz[i, 2]
        px, py, pz = (px + r[0, 0] * jx + r[0, 1] * jy + r[0, 2] * jz,
                      py + r[1, 0] * jx + r[1, 1] * jy + r[1, 2] * jz,
                      pz + r[2, 0] * jx + r[2, 1] * jy + r[2, 2] * jz)
        o[i, 0], o[i, 1], o[i, 2] = px, py, pz
        k = kind[i]
        if k & JOINT_ROTATED:
            for a in range(3):
                for b in range(3):
                    rj[a, b] = (r[a, 0] * joint_rot[i, 0, b] + r[a, 1] * joint_rot[i, 1, b]
                                + r[a, 2] * joint_rot[i, 2, b])
        else:
            for a in range(3):
                rj[a, 0], rj[a, 1], rj[a, 2] = r[a, 0], r[a, 1], r[a, 2]
        code = k & 3
        if code == AXIS_GENERAL:
            for a in range(3):
                e[i, a] = rj[a, 0] * axis[i, 0] + rj[a, 1] * axis[i, 1] + rj[a, 2] * axis[i, 2]
            _axis_rotation(axis[i], q[i], rq)
            for a in range(3):
                for b in range(3):
                    r[a, b] = rj[a, 0] * rq[0, b] + rj[a, 1] * rq[1, b] + rj[a, 2] * rq[2, b]
        else:
            # rotation about a coordinate axis: the other two columns turn in their plane, column `code` stays
            sign = -1.0 if k & JOINT_NEGATIVE else 1.0
            cq, sq = np.cos(q[i]), sign * np.sin(q[i])
            for a in range(3):
                x, y, z = rj[a, 0], rj[a, 1], rj[a, 2]
                if code == 0:
                    e[i, a] = sign * x
                    r[a, 0], r[a, 1], r[a, 2] = x, cq * y + sq * z, cq * z - sq * y
                elif code == 1:
                    e[i, a] = sign * y
                    r[a, 0], r[a, 1], r[a, 2] = cq * x - sq * z, y, cq * z + sq * x
                else:
                    e[i, a] = sign * z
                    r[a, 0], r[a, 1], r[a, 2] = cq * x + sq * y, cq * y - sq * x, z
        for a in range(3):
            c[i, a] = o[i, a] + r[a, 0] * com[i, 0] + r[a, 1] * com[i, 1] + r[a, 2] * com[i, 2]
        # iw = r I rᵀ, through rj as scratch for r I
        for a in range(3):
            for b in range(3):
                rj[a, b] = r[a, 0] * inertia[i, 0, b] + r[a, 1] * inertia[i, 1, b] + r[a, 2] * inertia[i, 2, b]
        for a in range(3):
            for b in range(a, 3):
                val = rj[a, 0] * r[b, 0] + rj[a, 1] * r[b, 1] + rj[a, 2] * r[b, 2]
                iw[i, a, b] = val
                iw[i, b, a] = val


@nb.njit(**_JIT)
def _jacobians(ws):
    """N_i (seed 000 eq. 26, column j: e_j × (c_i − o_j), j ≤ i) and pw_i (column j: iw_i e_j)."""
    e, o, c, iw, jv, pw = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5]
    n = e.shape[0]
    jv[:] = 0.0
    pw[:] = 0.0
    for i in range(n):
        for j in range(i + 1):
            rx, ry, rz = c[i, 0] - o[j, 0], c[i, 1] - o[j, 1], c[i, 2] - o[j, 2]
            ex, ey, ez = e[j, 0], e[j, 1], e[j, 2]
            jv[i, 0, j] = ey * rz - ez * ry
            jv[i, 1, j] = ez * rx - ex * rz
            jv[i, 2, j] = ex * ry - ey * rx
            for a in range(3):
                pw[i, a, j] = iw[i, a, 0] * ex + iw[i, a, 1] * ey + iw[i, a, 2] * ez


@nb.njit(**_JIT)
def _mass_matrix(mass, ws, out):
    """B = Σ_i m_i N_iᵀ N_i + W_iᵀ I_i^w W_i, seed 000 eq. (39); W_i's columns are the axes e_j, j ≤ i."""
    e, jv, pw = ws[0], ws[4], ws[5]
    n = mass.shape[0]
    out[:] = 0.0
    for i in range(n):
        m = mass[i]
        for a in range(i + 1):
            for b in range(a, i + 1):
                out[a, b] += (m * (jv[i, 0, a] * jv[i, 0, b] + jv[i, 1, a] * jv[i, 1, b] + jv[i, 2, a] * jv[i, 2, b])
                              + e[a, 0] * pw[i, 0, b] + e[a, 1] * pw[i, 1, b] + e[a, 2] * pw[i, 2, b])
    for a in range(n):
        for b in range(a):
            out[a, b] = out[b, a]


@nb.njit(**_JIT)
def _gravity(mass, gravity, ws, out):
    """G = −Σ_i m_i N_iᵀ g, seed 000 eqs. (41), (47)."""
    jv = ws[4]
    n = mass.shape[0]
    out[:] = 0.0
    for i in range(n):
        for j in range(i + 1):
            out[j] -= mass[i] * (jv[i, 0, j] * gravity[0] + jv[i, 1, j] * gravity[1] + jv[i, 2, j] * gravity[2])


@nb.njit(**_JIT)
def _djv(ws, i, k):
    """∂N_i/∂q_k into ws dv (3, n), k ≤ i: column j is e_k × N_i[:, j] for k < j, e_j × N_i[:, k] for j ≤ k."""
    e, jv, dv = ws[0], ws[4], ws[7]
    for j in range(i + 1):
        if k < j:
            ax, ay, az = e[k, 0], e[k, 1], e[k, 2]
            bx, by, bz = jv[i, 0, j], jv[i, 1, j], jv[i, 2, j]
        else:
            ax, ay, az = e[j, 0], e[j, 1], e[j, 2]
            bx, by, bz = jv[i, 0, k], jv[i, 1, k], jv[i, 2, k]
        dv[0, j] = ay * bz - az * by
        dv[1, j] = az * bx - ax * bz
        dv[2, j] = ax * by - ay * bx


@nb.njit(**_JIT)
def _mass_matrix_derivative(mass, ws):
    """ws db[k] = ∂B/∂q_k, eq. (39) differentiated term by term.

    Linear part: m_i (∂N_iᵀ N_i + N_iᵀ ∂N_i). Angular part: with de_j/dq_k = e_k × e_j (k < j) and
    d(iw)/dq_k = S(e_k) iw − iw S(e_k) (k ≤ i), d(e_aᵀ iw e_b)/dq_k reduces to
    −[a ≤ k] (e_k × e_a)·(iw e_b) − [b ≤ k] (iw e_a)·(e_k × e_b).
    """
    e, jv, pw, db, dv, wk = ws[0], ws[4], ws[5], ws[6], ws[7], ws[8]
    n = mass.shape[0]
    db[:] = 0.0
    # b_ab depends only on q_k for k > min(a, b): turning an earlier joint moves every vector of b_ab rigidly.
    for k in range(1, n):
        for j in range(k):
            wk[j, 0] = e[k, 1] * e[j, 2] - e[k, 2] * e[j, 1]
            wk[j, 1] = e[k, 2] * e[j, 0] - e[k, 0] * e[j, 2]
            wk[j, 2] = e[k, 0] * e[j, 1] - e[k, 1] * e[j, 0]
        for i in range(k, n):
            _djv(ws, i, k)
            m = mass[i]
            for a in range(k):
                for b in range(a, i + 1):
                    val = (m * (dv[0, a] * jv[i, 0, b] + dv[1, a] * jv[i, 1, b] + dv[2, a] * jv[i, 2, b]
                                + jv[i, 0, a] * dv[0, b] + jv[i, 1, a] * dv[1, b] + jv[i, 2, a] * dv[2, b])
                           - wk[a, 0] * pw[i, 0, b] - wk[a, 1] * pw[i, 1, b] - wk[a, 2] * pw[i, 2, b])
                    if b < k:
                        val -= pw[i, 0, a] * wk[b, 0] + pw[i, 1, a] * wk[b, 1] + pw[i, 2, a] * wk[b, 2]
                    db[k, a, b] += val
        for a in range(n):
            for b in range(a):
                db[k, a, b] = db[k, b, a]


@nb.njit(**_JIT)
def _coriolis(ws, dq, out):
    """C of seed 000 eqs. (48)-(49) from db[k] = ∂B/∂q_k: c_ij = Σ_k ½(∂b_ij/∂q_k + ∂b_ik/∂q_j − ∂b_jk/∂q_i) q̇_k
    = ½ (Ḃ_ij + u_ji − u_ij) with Ḃ = Σ_k ∂B/∂q_k q̇_k and u_ji = (∂B/∂q_j q̇)_i. ∂B/∂q_0 = 0 (see above)."""
    db, u = ws[6], ws[9]
    n = dq.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
    for k in range(1, n):
        d = dq[k]
        for i in range(n):
            for j in range(n):
                out[i, j] += d * db[k, i, j]
    for j in range(n):
        for i in range(n):
            acc = 0.0
            for k in range(n):
                acc += db[j, i, k] * dq[k]
            u[j, i] = acc
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.5 * (out[i, j] + u[j, i] - u[i, j])


@nb.njit(**_JIT)
def _gravity_jacobian(mass, gravity, ws, out):
    """∂G/∂q (n, n): out[j, k] = −Σ_i m_i (∂N_i/∂q_k)[:, j] · g."""
    dv = ws[7]
    n = mass.shape[0]
    out[:] = 0.0
    for i in range(n):
        for k in range(i + 1):
            _djv(ws, i, k)
            for j in range(i + 1):
                out[j, k] -= mass[i] * (dv[0, j] * gravity[0] + dv[1, j] * gravity[1] + dv[2, j] * gravity[2])


@nb.njit(**_JIT)
def terms(q, dq, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, b, c, g, ws):
    """B (n,n), C (n,n) and G (n,) at one configuration, written into b, c, g (ws from make_workspace)."""
    _frames(q, kind, joint_xyz, joint_rot, axis, com, inertia, ws)
    _jacobians(ws)
    _mass_matrix(mass, ws, b)
    _mass_matrix_derivative(mass, ws)
    _coriolis(ws, dq, c)
    _gravity(mass, gravity, ws, g)


WANT_B, WANT_C, WANT_G, WANT_DG = 1, 2, 4, 8


@nb.njit(**_JIT)
def _evaluate_range(start, stop, what, q, dq, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity,
                    b, c, g, dg):
    """Samples start..stop-1 of a batch: B into b, C into c, G into g, ∂G/∂q into dg, as `what` asks
    (WANT_* flags; arrays not asked for are never touched and may be empty)."""
    ws = make_workspace(q.shape[1])
    for s in range(start, stop):
        _frames(q[s], kind, joint_xyz, joint_rot, axis, com, inertia, ws)
        _jacobians(ws)
        if what & WANT_B:
            _mass_matrix(mass, ws, b[s])
        if what & WANT_C:
            _mass_matrix_derivative(mass, ws)
            _coriolis(ws, dq[s], c[s])
        if what & WANT_G:
            _gravity(mass, gravity, ws, g[s])
        if what & WANT_DG:
            _gravity_jacobian(mass, gravity, ws, dg[s])


@nb.njit(**_JIT)
def evaluate_batch(what, q, dq, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, b, c, g, dg):
    """B, C, G, ∂G/∂q over a leading batch axis, q and dq (N, n), on one thread."""
    _evaluate_range(0, q.shape[0], what, q, dq, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity,
                    b, c, g, dg)


@nb.njit(**_JIT)
def _solve_spd(a, rhs, free, out, ws):
    """Solve a x = rhs on the `free` joints (Cholesky of the free block of the SPD matrix a); x = 0 elsewhere."""
    lo, y, idx = ws[9], ws[11], ws[15]
    n = rhs.shape[0]
    m = 0
    for i in range(n):
        if free[i]:
            idx[m] = i
            m += 1
    for r in range(m):
        for s in range(r + 1):
            acc = a[idx[r], idx[s]]
            for k in range(s):
                acc -= lo[r, k] * lo[s, k]
            if r == s:
                lo[r, r] = np.sqrt(acc)
            else:
                lo[r, s] = acc / lo[s, s]
    for r in range(m):
        acc = rhs[idx[r]]
        for k in range(r):
            acc -= lo[r, k] * y[k]
        y[r] = acc / lo[r, r]
    out[:] = 0.0
    for r in range(m - 1, -1, -1):
        acc = y[r]
        for k in range(r + 1, m):
            acc -= lo[k, r] * out[idx[k]]
        out[idx[r]] = acc / lo[r, r]


@nb.njit(**_JIT)
def forward_dynamics(q, dq, tau, free, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, ddq, ws, b, c, g):
    """q̈ = B⁻¹ (τ − C q̇ − G) (eq. 44 solved for q̈) at one configuration, into ddq. Joints with free[i] = False
    are held (q̈_i = 0: a joint resting on a hard stop); the others follow B_ff q̈_f = (τ − C q̇ − G)_f.
    ws = make_workspace(n); b (n,n), c (n,n), g (n,) are scratch that holds B, C, G afterwards."""
    n = q.shape[0]
    terms(q, dq, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, b, c, g, ws)
    rhs = ws[10]
    for i in range(n):
        acc = tau[i] - g[i]
        for j in range(n):
            acc -= c[i, j] * dq[j]
        rhs[i] = acc
    _solve_spd(b, rhs, free, ddq, ws)


@nb.njit(**_JIT)
def forward_dynamics_batch(q, dq, tau, free, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, ddq):
    """`forward_dynamics` over a leading batch axis (q, dq, tau, free, ddq: (N, n))."""
    n = q.shape[1]
    ws = make_workspace(n)
    b, c, g = np.empty((n, n)), np.empty((n, n)), np.empty(n)
    for s in range(q.shape[0]):
        forward_dynamics(q[s], dq[s], tau[s], free[s], kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity,
                         ddq[s], ws, b, c, g)


@nb.njit(**_JIT)
def end_effector_batch(q, kind, joint_xyz, joint_rot, axis, com, inertia, ee_xyz, ee_rot, pos, rot_out):
    """End-effector position (N,3) and orientation (N,3,3) in the world frame, by the chain."""
    n = q.shape[1]
    ws = make_workspace(n)
    r, o = ws[12], ws[1]
    for s in range(q.shape[0]):
        _frames(q[s], kind, joint_xyz, joint_rot, axis, com, inertia, ws)
        for a in range(3):
            pos[s, a] = o[n - 1, a] + r[a, 0] * ee_xyz[0] + r[a, 1] * ee_xyz[1] + r[a, 2] * ee_xyz[2]
            for b in range(3):
                rot_out[s, a, b] = r[a, 0] * ee_rot[0, b] + r[a, 1] * ee_rot[1, b] + r[a, 2] * ee_rot[2, b]


@nb.njit(**_JIT)
def chain_frames(q, kind, joint_xyz, joint_rot, axis, com, inertia, e, o):
    """World joint axes e (n,3) and origins o (n,3) at one configuration."""
    ws = make_workspace(q.shape[0])
    _frames(q, kind, joint_xyz, joint_rot, axis, com, inertia, ws)
    e[:] = ws[0]
    o[:] = ws[1]
