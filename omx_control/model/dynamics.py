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
  ∂G/∂q (used by the gain bounds of seed 000's companion seed 001, eq. 23) from the same derivatives of N_i.

Lane layout (the one implementation): the kernels work on a *chunk* of L configurations at once. Every
intermediate quantity carries a trailing lane axis (e: (n, 3, L), N_i: (n, 3, n, L), ∂B/∂q: (n, n, n, L), ...)
and every arithmetic statement is an innermost `for l in range(L)` over contiguous memory, so LLVM turns it
into SIMD instructions (AVX-512: 8 lanes per instruction). The lane kernels are compiled with LLVM `noalias`
array arguments (_NoAliasCompiler), without which no lane loop vectorises. L = len(lanes), the lane marker
ws[0] of a workspace, compiles two ways from the same source:
* an array (`lane_marker(N)`, `make_lane_workspace`): L known at run time (`lane_count`, up to LANES); the lane
  loops vectorise (a constant L would be unrolled into scalar code instead);
* the tuple ONE_LANE (`make_workspace`): L = 1 known at compile time, every lane loop disappears and the
  code is as compact as scalar code — one configuration per call (controllers, the plant's RK4 stages).
Per lane the arithmetic is the same sequence of IEEE operations whatever L (no fastmath, no FMA contraction,
sin/cos computed inline, `_sin_cos`), so a lone configuration and the same one inside a batch give bit-identical
results.
Batches are cut into equal chunks of L (a multiple of 8), the last one padded by repeating its last sample.

`RobotModel` (robot.py) is the public face; the free functions here take the packed `Chain` arrays.
q in rad, q̇ in rad/s, torques in N·m, B in kg·m².
"""
from __future__ import annotations

import numba as nb
import numpy as np

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


class _NoAliasCompiler(nb.core.compiler.Compiler):
    """numba's default pipeline, with the array arguments declared non-overlapping (LLVM `noalias`, numba's
    own `noalias` flag, otherwise set only by parfors). Without it LLVM must assume that writing jv may change e
    and leaves the lane loops scalar. Used only by the internal lane kernels, whose array arguments are distinct
    arrays of one workspace (the outputs) and read-only inputs (chain constants)."""

    def define_pipelines(self):
        self.state.flags.noalias = True
        return super().define_pipelines()


_LANE = dict(_JIT, pipeline_class=_NoAliasCompiler)

LANES = 128  # widest chunk (wider chunks amortise the loop overheads: measured best from 16 to 128)


@nb.njit(**_JIT)
def _workspace(n, lanes):
    """Scratch arrays for a chunk of L = len(lanes) configurations (kernels never allocate in their loops)."""
    L = len(lanes)
    return (lanes,                        # 0 lane marker, L = len(ws[0]): a tuple (L fixed at compile time) or an array
            np.empty((n, 3, L)),          # 1 e: joint axes, world
            np.empty((n, 3, L)),          # 2 o: joint origins, world
            np.empty((n, 3, L)),          # 3 c: link COMs, world
            np.empty((n, 3, 3, L)),       # 4 iw: link inertias about the COM, world
            np.empty((n, 3, n, L)),       # 5 jv: COM Jacobians N_i (seed 000 eq. 26), columns j <= i
            np.empty((n, 3, n, L)),       # 6 pw: iw_i e_j (inertia times the angular Jacobian columns, eq. 33)
            np.zeros((n, n, n, L)),       # 7 db: db[k] = dB/dq_k (entries with k <= min(a, b) stay 0)
            np.empty((3, n, L)),          # 8 dv: dN_i/dq_k
            np.empty((n, 3, L)),          # 9 wk: e_k x e_j
            np.empty((n, n, L)),          # 10 Cholesky factor / Coriolis scratch
            np.empty((n, L)),             # 11 right-hand side
            np.empty((n, L)),             # 12 forward substitution
            np.empty((3, 3, L)),          # 13 link rotation
            np.empty((3, 3, L)),          # 14 joint frame rotation
            np.empty((3, 3, L)),          # 15 joint rotation (general axis)
            np.empty((n, L)),             # 16 q chunk
            np.empty((n, L)),             # 17 dq chunk
            np.empty((n, L)),             # 18 tau chunk
            np.empty((n, L), dtype=np.bool_),   # 19 free chunk
            np.empty((n, n, L)),          # 20 B chunk
            np.empty((n, n, L)),          # 21 C chunk
            np.empty((n, L)),             # 22 G chunk
            np.empty((n, n, L)),          # 23 dG/dq chunk
            np.empty((n, L)))             # 24 ddq chunk


ONE_LANE = (0.0,)   # lane marker of one configuration: L = 1 known at compile time (compact scalar code)


@nb.njit(**_JIT)
def lane_count(num):
    """Chunk width L for a batch of num configurations: as few chunks of at most LANES as possible, L the
    even share rounded up to a multiple of 8 (the SIMD width), so that padding stays below 8 per chunk."""
    chunks = max(1, (num + LANES - 1) // LANES)
    share = (num + chunks - 1) // chunks
    return (share + 7) // 8 * 8


def lane_marker(num):
    """Lane marker for a batch of num configurations: an array of lane_count(num) (L known at run time:
    vectorised code)."""
    return np.empty(lane_count(num))


@nb.njit(**_JIT)
def make_workspace(n):
    """Workspace for one configuration (L = 1) of an n-joint chain: `forward_dynamics`, the plant's RK4 stages."""
    return _workspace(n, ONE_LANE)


@nb.njit(**_JIT)
def make_lane_workspace(n, num=LANES):
    """Workspace for a population of num configurations (chunks of lane_count(num), L known at run time):
    `forward_dynamics_many`."""
    return _workspace(n, np.empty(lane_count(num)))


# Joint kinds (Chain.joint_kind): axis code 0/1/2 = ±x/±y/±z of the joint frame (sign in JOINT_NEGATIVE), 3 = any
# other axis; JOINT_ROTATED = the joint frame is rotated in its parent (URDF origin rpy ≠ 0). URDF axes are almost
# always coordinate axes and rpy zero: the kinematics then skips two 3×3 products per joint.
AXIS_GENERAL = 3
JOINT_NEGATIVE = 4
JOINT_ROTATED = 8


# sin/cos of the joint angles, inline so that the lane loops vectorise (libm calls would stay scalar: ~11 ns per
# sin+cos against ~1.3): Cody-Waite reduction by π/2 in three parts (exact products for |q| < 2^19 π), fdlibm's
# kernels on [-π/4, π/4]; |error| <= 1.2e-16 against libm for |q| <= 1e4 rad.
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e+00, 6.07710050630396597660e-11, 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@nb.njit(**_JIT)
def _sin_cos(x):
    """(sin x, cos x), branch-free for the vectoriser (x in rad)."""
    k = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))))
    quadrant = k - 4.0 * np.floor(0.25 * k)
    if quadrant == 0.0:
        return s, c
    if quadrant == 1.0:
        return c, -s
    if quadrant == 2.0:
        return -s, -c
    return -c, s


@nb.njit(**_LANE)
def _axis_rotation(lanes, u, q, rq):
    """Rodrigues, per lane: rq[:, :, l] = rotation by q[l] rad about the unit vector u."""
    for l in range(len(lanes)):
        s, c = _sin_cos(q[l])
        v = 1.0 - c
        rq[0, 0, l] = c + u[0] * u[0] * v
        rq[0, 1, l] = u[0] * u[1] * v - u[2] * s
        rq[0, 2, l] = u[0] * u[2] * v + u[1] * s
        rq[1, 0, l] = u[1] * u[0] * v + u[2] * s
        rq[1, 1, l] = c + u[1] * u[1] * v
        rq[1, 2, l] = u[1] * u[2] * v - u[0] * s
        rq[2, 0, l] = u[2] * u[0] * v - u[1] * s
        rq[2, 1, l] = u[2] * u[1] * v + u[0] * s
        rq[2, 2, l] = c + u[2] * u[2] * v


@nb.njit(**_LANE)
def _frames(lanes, kind, joint_xyz, joint_rot, axis, com, inertia, q, e, o, c, iw, r, rj, rq):
    """World-frame kinematics of every link of the chunk q (n, L) (seed 000 eqs. 27-32 for any axes): fills e, o,
    c, iw and leaves the last link's rotation in r (3, 3, L); rj, rq are scratch. The last link's origin is
    o[n-1]."""
    L = len(lanes)
    n = q.shape[0]
    for i in range(n):
        jx, jy, jz = joint_xyz[i, 0], joint_xyz[i, 1], joint_xyz[i, 2]
        k = kind[i]
        code = k & 3
        sign = -1.0 if k & JOINT_NEGATIVE else 1.0
        # origin o_i and joint frame rj (parent rotation r times the joint's fixed rotation)
        if i == 0:
            for l in range(L):
                for a in range(3):
                    o[0, a, l] = joint_xyz[0, a]
                    for b in range(3):
                        rj[a, b, l] = joint_rot[0, a, b]
        elif k & JOINT_ROTATED:
            for l in range(L):
                for a in range(3):
                    o[i, a, l] = o[i - 1, a, l] + (r[a, 0, l] * jx + r[a, 1, l] * jy + r[a, 2, l] * jz)
                    for b in range(3):
                        rj[a, b, l] = (r[a, 0, l] * joint_rot[i, 0, b] + r[a, 1, l] * joint_rot[i, 1, b]
                                       + r[a, 2, l] * joint_rot[i, 2, b])
        else:
            for l in range(L):
                for a in range(3):
                    o[i, a, l] = o[i - 1, a, l] + (r[a, 0, l] * jx + r[a, 1, l] * jy + r[a, 2, l] * jz)
                    for b in range(3):
                        rj[a, b, l] = r[a, b, l]
        # axis e_i and link rotation r = rj · rotation(q_i about the axis)
        if code == AXIS_GENERAL:
            _axis_rotation(lanes, axis[i], q[i], rq)
            for l in range(L):
                for a in range(3):
                    e[i, a, l] = rj[a, 0, l] * axis[i, 0] + rj[a, 1, l] * axis[i, 1] + rj[a, 2, l] * axis[i, 2]
                    for b in range(3):
                        r[a, b, l] = rj[a, 0, l] * rq[0, b, l] + rj[a, 1, l] * rq[1, b, l] + rj[a, 2, l] * rq[2, b, l]
        else:
            # rotation about coordinate axis `code`: column `code` stays, the next two (u, w) turn in their plane
            u, w = (code + 1) % 3, (code + 2) % 3
            for l in range(L):
                sq, cq = _sin_cos(q[i, l])
                sq = sign * sq
                for a in range(3):
                    x, y, z = rj[a, code, l], rj[a, u, l], rj[a, w, l]
                    e[i, a, l] = sign * x
                    r[a, code, l] = x
                    r[a, u, l] = cq * y + sq * z
                    r[a, w, l] = cq * z - sq * y
        # COM c_i and inertia iw = r I rᵀ (rj as scratch for r I)
        cx, cy, cz = com[i, 0], com[i, 1], com[i, 2]
        for l in range(L):
            for a in range(3):
                c[i, a, l] = o[i, a, l] + (r[a, 0, l] * cx + r[a, 1, l] * cy + r[a, 2, l] * cz)
                for b in range(3):
                    rj[a, b, l] = (r[a, 0, l] * inertia[i, 0, b] + r[a, 1, l] * inertia[i, 1, b]
                                   + r[a, 2, l] * inertia[i, 2, b])
            for a in range(3):
                for b in range(a, 3):
                    val = rj[a, 0, l] * r[b, 0, l] + rj[a, 1, l] * r[b, 1, l] + rj[a, 2, l] * r[b, 2, l]
                    iw[i, a, b, l] = val
                    iw[i, b, a, l] = val


@nb.njit(**_LANE)
def _jacobians(lanes, e, o, c, iw, jv, pw):
    """N_i (seed 000 eq. 26, column j: e_j × (c_i − o_j), j ≤ i) into jv and pw_i (column j: iw_i e_j)."""
    L = len(lanes)
    n = e.shape[0]
    for i in range(n):
        for j in range(i + 1):
            for l in range(L):
                rx, ry, rz = c[i, 0, l] - o[j, 0, l], c[i, 1, l] - o[j, 1, l], c[i, 2, l] - o[j, 2, l]
                ex, ey, ez = e[j, 0, l], e[j, 1, l], e[j, 2, l]
                jv[i, 0, j, l] = ey * rz - ez * ry
                jv[i, 1, j, l] = ez * rx - ex * rz
                jv[i, 2, j, l] = ex * ry - ey * rx
                for a in range(3):
                    pw[i, a, j, l] = iw[i, a, 0, l] * ex + iw[i, a, 1, l] * ey + iw[i, a, 2, l] * ez


@nb.njit(**_LANE)
def _mass_matrix(lanes, mass, e, jv, pw, out):
    """B = Σ_i m_i N_iᵀ N_i + W_iᵀ I_i^w W_i, seed 000 eq. (39); W_i's columns are the axes e_j, j ≤ i.
    out (n, n, L)."""
    L = len(lanes)
    n = mass.shape[0]
    for a in range(n):
        for b in range(a, n):
            for l in range(L):
                out[a, b, l] = 0.0
    for i in range(n):
        m = mass[i]
        for a in range(i + 1):
            for b in range(a, i + 1):
                for l in range(L):
                    out[a, b, l] += (m * (jv[i, 0, a, l] * jv[i, 0, b, l] + jv[i, 1, a, l] * jv[i, 1, b, l]
                                          + jv[i, 2, a, l] * jv[i, 2, b, l])
                                     + e[a, 0, l] * pw[i, 0, b, l] + e[a, 1, l] * pw[i, 1, b, l]
                                     + e[a, 2, l] * pw[i, 2, b, l])
    for a in range(n):
        for b in range(a):
            for l in range(L):
                out[a, b, l] = out[b, a, l]


@nb.njit(**_LANE)
def _gravity(lanes, mass, gravity, jv, out):
    """G = −Σ_i m_i N_iᵀ g, seed 000 eqs. (41), (47). out (n, L)."""
    L = len(lanes)
    n = mass.shape[0]
    g0, g1, g2 = gravity[0], gravity[1], gravity[2]
    for j in range(n):
        for l in range(L):
            out[j, l] = 0.0
    for i in range(n):
        m = mass[i]
        for j in range(i + 1):
            for l in range(L):
                out[j, l] -= m * (jv[i, 0, j, l] * g0 + jv[i, 1, j, l] * g1 + jv[i, 2, j, l] * g2)


@nb.njit(**_LANE)
def _djv(lanes, e, jv, dv, i, k):
    """∂N_i/∂q_k into dv (3, n, L), k ≤ i: column j is e_k × N_i[:, j] for k < j, e_j × N_i[:, k] for j ≤ k."""
    L = len(lanes)
    for j in range(i + 1):
        ax_row, col = (k, j) if k < j else (j, k)
        for l in range(L):
            ax, ay, az = e[ax_row, 0, l], e[ax_row, 1, l], e[ax_row, 2, l]
            bx, by, bz = jv[i, 0, col, l], jv[i, 1, col, l], jv[i, 2, col, l]
            dv[0, j, l] = ay * bz - az * by
            dv[1, j, l] = az * bx - ax * bz
            dv[2, j, l] = ax * by - ay * bx


@nb.njit(**_LANE)
def _mass_matrix_derivative(lanes, mass, e, jv, pw, db, dv, wk):
    """db[k] = ∂B/∂q_k (n, n, n, L), eq. (39) differentiated term by term (dv, wk: scratch).

    Linear part: m_i (∂N_iᵀ N_i + N_iᵀ ∂N_i). Angular part: with de_j/dq_k = e_k × e_j (k < j) and
    d(iw)/dq_k = S(e_k) iw − iw S(e_k) (k ≤ i), d(e_aᵀ iw e_b)/dq_k reduces to
    −[a ≤ k] (e_k × e_a)·(iw e_b) − [b ≤ k] (iw e_a)·(e_k × e_b).
    """
    L = len(lanes)
    n = mass.shape[0]
    # b_ab depends only on q_k for k > min(a, b): turning an earlier joint moves every vector of b_ab rigidly.
    # Those entries (and all of db[0]) are zero from make_workspace and never written.
    for k in range(1, n):
        for j in range(k):
            for l in range(L):
                wk[j, 0, l] = e[k, 1, l] * e[j, 2, l] - e[k, 2, l] * e[j, 1, l]
                wk[j, 1, l] = e[k, 2, l] * e[j, 0, l] - e[k, 0, l] * e[j, 2, l]
                wk[j, 2, l] = e[k, 0, l] * e[j, 1, l] - e[k, 1, l] * e[j, 0, l]
        for a in range(k):
            for b in range(a, n):
                for l in range(L):
                    db[k, a, b, l] = 0.0
        for j in range(k, n):       # (the [b <= k] factor of the second angular term, as a zero e_k x e_b)
            for l in range(L):
                wk[j, 0, l] = wk[j, 1, l] = wk[j, 2, l] = 0.0
        for i in range(k, n):
            _djv(lanes, e, jv, dv, i, k)
            m = mass[i]
            for a in range(k):
                for b in range(a, i + 1):
                    for l in range(L):
                        val = (m * (dv[0, a, l] * jv[i, 0, b, l] + dv[1, a, l] * jv[i, 1, b, l]
                                    + dv[2, a, l] * jv[i, 2, b, l] + jv[i, 0, a, l] * dv[0, b, l]
                                    + jv[i, 1, a, l] * dv[1, b, l] + jv[i, 2, a, l] * dv[2, b, l])
                               - wk[a, 0, l] * pw[i, 0, b, l] - wk[a, 1, l] * pw[i, 1, b, l]
                               - wk[a, 2, l] * pw[i, 2, b, l])
                        val -= pw[i, 0, a, l] * wk[b, 0, l] + pw[i, 1, a, l] * wk[b, 1, l] + pw[i, 2, a, l] * wk[b, 2, l]
                        db[k, a, b, l] += val
        for a in range(n):
            for b in range(min(a, k)):
                for l in range(L):
                    db[k, a, b, l] = db[k, b, a, l]


@nb.njit(**_LANE)
def _db_dq(lanes, db, dq, t):
    """t[k] = ∂B/∂q_k q̇ (t[k, i, l] = Σ_j ∂b_ij/∂q_k q̇_j, summed in j order), t (n, n, L); t[0] = 0 (∂B/∂q_0 = 0,
    see `_mass_matrix_derivative`). Shared by `_coriolis` and `_coriolis_vector`."""
    L = len(lanes)
    n = dq.shape[0]
    for i in range(n):
        for l in range(L):
            t[0, i, l] = 0.0
    for k in range(1, n):
        for i in range(n):
            for l in range(L):
                t[k, i, l] = 0.0
            for j in range(n):
                for l in range(L):
                    t[k, i, l] += db[k, i, j, l] * dq[j, l]


@nb.njit(**_LANE)
def _coriolis(lanes, db, u, dq, out):
    """C of seed 000 eqs. (48)-(49) from db[k] = ∂B/∂q_k: c_ij = Σ_k ½(∂b_ij/∂q_k + ∂b_ik/∂q_j − ∂b_jk/∂q_i) q̇_k
    = ½ (Ḃ_ij + u_ji − u_ij) with Ḃ = Σ_k ∂B/∂q_k q̇_k and u_ji = (∂B/∂q_j q̇)_i. ∂B/∂q_0 = 0 (see above).
    dq (n, L), out (n, n, L), u (n, n, L) scratch."""
    L = len(lanes)
    n = dq.shape[0]
    for i in range(n):
        for j in range(n):
            for l in range(L):
                out[i, j, l] = 0.0
    for k in range(1, n):
        for i in range(n):
            for j in range(n):
                for l in range(L):
                    out[i, j, l] += dq[k, l] * db[k, i, j, l]
    _db_dq(lanes, db, dq, u)
    for i in range(n):
        for j in range(n):
            for l in range(L):
                out[i, j, l] = 0.5 * (out[i, j, l] + u[j, i, l] - u[i, j, l])


@nb.njit(**_LANE)
def _coriolis_vector(lanes, db, dq, t, out):
    """h = C(q, q̇) q̇ of seed 000 eqs. (48)-(49) without C: with t_k = ∂B/∂q_k q̇ (t[k, i] = Σ_j ∂b_ij/∂q_k q̇_j),
    h_i = Σ_jk c_ijk q̇_j q̇_k = Σ_k q̇_k t[k, i] − ½ q̇ · t[i] (the two first Christoffel terms are equal under the
    sum), t from `_db_dq`. About half the operations of `_coriolis` and the
    product C q̇; the rollout kernel's plant (tuner/rollout.py) needs only h. dq (n, L), out (n, L), t (n, n, L)
    scratch."""
    L = len(lanes)
    n = dq.shape[0]
    _db_dq(lanes, db, dq, t)
    for i in range(n):
        for l in range(L):
            out[i, l] = 0.0
        for k in range(1, n):
            for l in range(L):
                out[i, l] += dq[k, l] * t[k, i, l]
        if i > 0:
            for j in range(n):
                for l in range(L):
                    out[i, l] -= 0.5 * dq[j, l] * t[i, j, l]


@nb.njit(**_LANE)
def _gravity_jacobian(lanes, mass, gravity, e, jv, dv, out):
    """∂G/∂q (n, n, L): out[j, k] = −Σ_i m_i (∂N_i/∂q_k)[:, j] · g (dv: scratch)."""
    L = len(lanes)
    n = mass.shape[0]
    g0, g1, g2 = gravity[0], gravity[1], gravity[2]
    for j in range(n):
        for k in range(n):
            for l in range(L):
                out[j, k, l] = 0.0
    for i in range(n):
        m = mass[i]
        for k in range(i + 1):
            _djv(lanes, e, jv, dv, i, k)
            for j in range(i + 1):
                for l in range(L):
                    out[j, k, l] -= m * (dv[0, j, l] * g0 + dv[1, j, l] * g1 + dv[2, j, l] * g2)


WANT_B, WANT_C, WANT_G, WANT_DG, WANT_FD = 1, 2, 4, 8, 16


@nb.njit(**_JIT)
def _load(src, s0, count, dst):
    """dst[i, l] = src[s0 + l, i] for the chunk's lanes; lanes past `count` repeat the last sample (padding)."""
    for l in range(dst.shape[1]):
        s = s0 + (l if l < count else count - 1)
        for i in range(dst.shape[0]):
            dst[i, l] = src[s, i]


@nb.njit(**_JIT)
def _store(src, s0, count, dst):
    """dst[s0 + l, i] = src[i, l] for the chunk's first `count` lanes (the inverse of `_load`, padding dropped).
    Matrices go through 2-D views: src (n·n, L), dst (N, n·n)."""
    for l in range(count):
        for i in range(src.shape[0]):
            dst[s0 + l, i] = src[i, l]


@nb.njit(**_LANE)
def _solve_spd(lanes, a, rhs, free, out, lo, y):
    """Solve a x = rhs per lane on the free joints: a (n, n, L) SPD, rhs (n, L), free (n, L) bool, x into out
    (n, L); lo (n, n, L) and y (n, L) scratch.

    A held joint (free = False) gets the row and column of the identity and a zero right-hand side, so the
    Cholesky factor is the free block's (with exact zeros elsewhere) and x = 0 there: the reduced system
    B_ff x_f = rhs_f of the free joints, the same for every lane whatever its set of held joints."""
    L = len(lanes)
    n = rhs.shape[0]
    for r in range(n):
        for s in range(r + 1):
            one = 1.0 if r == s else 0.0
            for l in range(L):
                lo[r, s, l] = a[r, s, l] if free[r, l] and free[s, l] else one
            for k in range(s):
                for l in range(L):
                    lo[r, s, l] -= lo[r, k, l] * lo[s, k, l]
            if r == s:
                for l in range(L):
                    lo[r, r, l] = np.sqrt(lo[r, r, l])
            else:
                for l in range(L):
                    lo[r, s, l] = lo[r, s, l] / lo[s, s, l]
    for r in range(n):
        for l in range(L):
            y[r, l] = rhs[r, l] if free[r, l] else 0.0
        for k in range(r):
            for l in range(L):
                y[r, l] -= lo[r, k, l] * y[k, l]
        for l in range(L):
            y[r, l] = y[r, l] / lo[r, r, l]
    for r in range(n - 1, -1, -1):
        for l in range(L):
            out[r, l] = y[r, l]
        for k in range(r + 1, n):
            for l in range(L):
                out[r, l] -= lo[k, r, l] * out[k, l]
        for l in range(L):
            out[r, l] = out[r, l] / lo[r, r, l]


@nb.njit(**_LANE)
def _rhs(lanes, tau, dq, c, g, rhs):
    """rhs = τ − C q̇ − G of the chunk, (n, L)."""
    L = len(lanes)
    n = dq.shape[0]
    for i in range(n):
        for l in range(L):
            rhs[i, l] = tau[i, l] - g[i, l]
        for j in range(n):
            for l in range(L):
                rhs[i, l] -= c[i, j, l] * dq[j, l]


@nb.njit(**_LANE)
def _bias_rhs(lanes, tau, h, g, rhs):
    """rhs = τ − h − G of the chunk (n, L), h = C q̇ from `_coriolis_vector`."""
    L = len(lanes)
    n = h.shape[0]
    for i in range(n):
        for l in range(L):
            rhs[i, l] = (tau[i, l] - g[i, l]) - h[i, l]


@nb.njit(**_JIT)
def evaluate_batch(what, q, dq, tau, free, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity,
                   b, c, g, dg, ddq, lanes):
    """Over a leading batch axis (q, dq, tau (N, n), free (N, n) bool), on one thread, as `what` (WANT_* flags)
    asks: B (N,n,n), C (N,n,n), G (N,n), ∂G/∂q (N,n,n) and the forward dynamics q̈ (N, n) (WANT_FD, see
    `forward_dynamics_many`). Arrays not asked for are never touched and may be empty (tau and free too, without
    WANT_FD). Chunks of L = len(lanes) configurations: `lanes` = ONE_LANE (the compact L = 1 code, for one
    configuration: a controller's per-tick call) or `lane_marker(N)` (an array; L chosen at run time)."""
    num, n = q.shape
    (lanes, e, o, cm, iw, jv, pw, db, dv, wk, lo, rhs, y, r, rj, rq, qw, dqw, tw, fw, bw, cw, gw, dgw,
     aw) = _workspace(n, lanes)
    L = len(lanes)
    fd = what & WANT_FD
    for s0 in range(0, num, L):
        count = min(L, num - s0)
        _load(q, s0, count, qw)
        _frames(lanes, kind, joint_xyz, joint_rot, axis, com, inertia, qw, e, o, cm, iw, r, rj, rq)
        _jacobians(lanes, e, o, cm, iw, jv, pw)
        if what & WANT_B or fd:
            _mass_matrix(lanes, mass, e, jv, pw, bw)
            if what & WANT_B:
                _store(bw.reshape(n * n, L), s0, count, b.reshape(num, n * n))
        if what & WANT_C or fd:
            _load(dq, s0, count, dqw)
            _mass_matrix_derivative(lanes, mass, e, jv, pw, db, dv, wk)
            _coriolis(lanes, db, lo, dqw, cw)
            if what & WANT_C:
                _store(cw.reshape(n * n, L), s0, count, c.reshape(num, n * n))
        if what & WANT_G or fd:
            _gravity(lanes, mass, gravity, jv, gw)
            if what & WANT_G:
                _store(gw, s0, count, g)
        if what & WANT_DG:
            _gravity_jacobian(lanes, mass, gravity, e, jv, dv, dgw)
            _store(dgw.reshape(n * n, L), s0, count, dg.reshape(num, n * n))
        if fd:
            _load(tau, s0, count, tw)
            _load(free, s0, count, fw)
            _rhs(lanes, tw, dqw, cw, gw, rhs)
            _solve_spd(lanes, bw, rhs, fw, aw, lo, y)
            _store(aw, s0, count, ddq)


@nb.njit(**_JIT)
def _forward_dynamics_chunk(ws, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity):
    """One chunk whose q, q̇, τ and free mask are loaded in ws: B, C, G into its bw, cw, gw and q̈ into aw."""
    (lanes, e, o, cm, iw, jv, pw, db, dv, wk, lo, rhs, y, r, rj, rq, qw, dqw, tw, fw, bw, cw, gw, dgw, aw) = ws
    _frames(lanes, kind, joint_xyz, joint_rot, axis, com, inertia, qw, e, o, cm, iw, r, rj, rq)
    _jacobians(lanes, e, o, cm, iw, jv, pw)
    _mass_matrix(lanes, mass, e, jv, pw, bw)
    _mass_matrix_derivative(lanes, mass, e, jv, pw, db, dv, wk)
    _coriolis(lanes, db, lo, dqw, cw)
    _gravity(lanes, mass, gravity, jv, gw)
    _rhs(lanes, tw, dqw, cw, gw, rhs)
    _solve_spd(lanes, bw, rhs, fw, aw, lo, y)


@nb.njit(**_JIT)
def forward_dynamics_many(q, dq, tau, free, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, ddq, ws):
    """q̈ = B⁻¹ (τ − C q̇ − G) (eq. 44 solved for q̈) of a population: q, dq, tau, free, ddq (N, n), in chunks of
    L = len(ws[0]) lanes. Joints with free = False are held (q̈ = 0: a joint resting on a hard stop), the others
    follow B_ff q̈_f = (τ − C q̇ − G)_f. ws = make_lane_workspace(n), made once and reused (numba callers: every
    arm of a batch per RK4 stage)."""
    num, n = q.shape
    qw, dqw, tw, fw, aw = ws[16], ws[17], ws[18], ws[19], ws[24]
    L = len(ws[0])
    for s0 in range(0, num, L):
        count = min(L, num - s0)
        _load(q, s0, count, qw)
        _load(dq, s0, count, dqw)
        _load(tau, s0, count, tw)
        _load(free, s0, count, fw)
        _forward_dynamics_chunk(ws, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity)
        _store(aw, s0, count, ddq)


@nb.njit(**_JIT)
def forward_dynamics(q, dq, tau, free, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, ddq, ws, b, c, g):
    """`forward_dynamics_many` at one configuration (q, dq, tau, free, ddq: (n,)), a chunk of one lane.
    ws = make_workspace(n) (L = 1); b (n,n), c (n,n), g (n,) receive B, C, G."""
    n = q.shape[0]
    qw, dqw, tw, fw, bw, cw, gw, aw = ws[16], ws[17], ws[18], ws[19], ws[20], ws[21], ws[22], ws[24]
    for i in range(n):
        qw[i, 0] = q[i]
        dqw[i, 0] = dq[i]
        tw[i, 0] = tau[i]
        fw[i, 0] = free[i]
    _forward_dynamics_chunk(ws, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity)
    for i in range(n):
        ddq[i] = aw[i, 0]
        g[i] = gw[i, 0]
        for j in range(n):
            b[i, j] = bw[i, j, 0]
            c[i, j] = cw[i, j, 0]


@nb.njit(**_JIT)
def gravity_one(q, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, ws, g):
    """G(q) of seed 000 eq. (47) at one configuration, q (n,) chain angles (rad), into g (n,) N·m: the stages of
    `evaluate_batch`'s G (frames, Jacobians, gravity) on a workspace made once, ws = make_workspace(n), so nothing
    is allocated (a controller's per-sample call: `laws.set_point_torque_one`)."""
    lanes, e, o, cm, iw, jv, pw, r, rj, rq, qw, gw = (ws[0], ws[1], ws[2], ws[3], ws[4], ws[5], ws[6], ws[13],
                                                      ws[14], ws[15], ws[16], ws[22])
    n = q.shape[0]
    for i in range(n):
        qw[i, 0] = q[i]
    _frames(lanes, kind, joint_xyz, joint_rot, axis, com, inertia, qw, e, o, cm, iw, r, rj, rq)
    _jacobians(lanes, e, o, cm, iw, jv, pw)
    _gravity(lanes, mass, gravity, jv, gw)
    for i in range(n):
        g[i] = gw[i, 0]


@nb.njit(**_JIT)
def make_mapped_scratch(n):
    """Scratch of `forward_dynamics_mapped` (and of `forward_dynamics`: its first four entries ws, b, c, g) for an
    n-joint chain: the workspace, the chain's B, C, G, an all-free mask and the chain-coordinate q, q̇, τ, q̈."""
    return (make_workspace(n), np.empty((n, n)), np.empty((n, n)), np.empty(n), np.ones(n, dtype=np.bool_),
            np.empty(n), np.empty(n), np.empty(n), np.empty(n))


@nb.njit(**_JIT)
def forward_dynamics_mapped(q, dq, tau, free, a_map, a_inv, kind, joint_xyz, joint_rot, axis, mass, com, inertia,
                            gravity, ddq, scratch):
    """`forward_dynamics` of a robot whose angles θ map to the URDF chain's by q_c = A θ (a `chain_map`: seed 002's
    absolute link angles), at one configuration, in robot coordinates: q, dq, tau (θ, θ̇, τ_θ), free, ddq (n,);
    a_map = A, a_inv = A⁻¹ (n, n); scratch = make_mapped_scratch(n).

    The chain's dynamics B_c q̈_c + C_c q̇_c + G_c = τ_c with τ_c = A⁻ᵀ τ_θ give, all joints free, θ̈ = A⁻¹ q̈_c. A
    joint held (free = False: θ̈_i = 0, a joint resting on a hard stop) is a constraint in robot coordinates, not in
    the chain's, so the reduced system is solved there, on the congruent terms B_θ = Aᵀ B_c A and
    Aᵀ (C_c q̇_c + G_c) = C_θ θ̇ + G_θ:  (B_θ)_ff θ̈_f = (τ_θ − C_θ θ̇ − G_θ)_f."""
    n = q.shape[0]
    ws, b, c, g, all_free, qc, dqc, tauc, ddqc = scratch
    held = False
    for i in range(n):
        acc_q = 0.0
        acc_v = 0.0
        acc_t = 0.0
        for j in range(n):
            acc_q += a_map[i, j] * q[j]
            acc_v += a_map[i, j] * dq[j]
            acc_t += a_inv[j, i] * tau[j]
        qc[i], dqc[i], tauc[i] = acc_q, acc_v, acc_t
        held = held or not free[i]
    forward_dynamics(qc, dqc, tauc, all_free, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, ddqc,
                     ws, b, c, g)
    if not held:
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += a_inv[i, j] * ddqc[j]
            ddq[i] = acc
        return
    for k in range(n):                          # the chain's C_c q̇_c + G_c, into tauc
        acc = g[k]
        for m in range(n):
            acc += c[k, m] * dqc[m]
        tauc[k] = acc
    # the robot-coordinate system into the workspace's chunk arrays (B, C, G are copied out already)
    lanes, lo, rw, y, fw, aw, xw = ws[0], ws[10], ws[11], ws[12], ws[19], ws[20], ws[24]
    for i in range(n):
        acc = tau[i]
        for k in range(n):
            acc -= a_map[k, i] * tauc[k]
        rw[i, 0] = acc
        fw[i, 0] = free[i]
        for j in range(n):
            acc = 0.0
            for k in range(n):
                for m in range(n):
                    acc += a_map[k, i] * b[k, m] * a_map[m, j]
            aw[i, j, 0] = acc
    _solve_spd(lanes, aw, rw, fw, xw, lo, y)
    for i in range(n):
        ddq[i] = xw[i, 0]


@nb.njit(**_JIT)
def forward_dynamics_mapped_many(q, dq, tau, free, a_map, a_inv, kind, joint_xyz, joint_rot, axis, mass, com,
                                 inertia, gravity, ddq):
    """`forward_dynamics_mapped` over a leading batch axis: q, dq, tau, free, ddq (N, n)."""
    scratch = make_mapped_scratch(q.shape[1])
    for s in range(q.shape[0]):
        forward_dynamics_mapped(q[s], dq[s], tau[s], free[s], a_map, a_inv, kind, joint_xyz, joint_rot, axis, mass,
                                com, inertia, gravity, ddq[s], scratch)


@nb.njit(**_JIT)
def end_effector_batch(q, kind, joint_xyz, joint_rot, axis, com, inertia, ee_xyz, ee_rot, pos, rot_out):
    """End-effector position (N,3) and orientation (N,3,3) in the world frame, by the chain."""
    num, n = q.shape
    (lanes, e, o, cm, iw, jv, pw, db, dv, wk, lo, rhs, y, r, rj, rq, qw, dqw, tw, fw, bw, cw, gw, dgw,
     aw) = _workspace(n, np.empty(lane_count(num)))
    L = len(lanes)
    for s0 in range(0, num, L):
        count = min(L, num - s0)
        _load(q, s0, count, qw)
        _frames(lanes, kind, joint_xyz, joint_rot, axis, com, inertia, qw, e, o, cm, iw, r, rj, rq)
        for l in range(count):
            s = s0 + l
            for a in range(3):
                pos[s, a] = o[n - 1, a, l] + (r[a, 0, l] * ee_xyz[0] + r[a, 1, l] * ee_xyz[1]
                                              + r[a, 2, l] * ee_xyz[2])
                for b in range(3):
                    rot_out[s, a, b] = r[a, 0, l] * ee_rot[0, b] + r[a, 1, l] * ee_rot[1, b] + r[a, 2, l] * ee_rot[2, b]


@nb.njit(**_JIT)
def chain_frames(q, kind, joint_xyz, joint_rot, axis, com, inertia, e, o):
    """World joint axes e (n,3) and origins o (n,3) at one configuration."""
    n = q.shape[0]
    (lanes, ew, ow, cm, iw, jv, pw, db, dv, wk, lo, rhs, y, r, rj, rq, qw, dqw, tw, fw, bw, cw, gw, dgw,
     aw) = _workspace(n, np.empty(1))
    for i in range(n):
        qw[i, 0] = q[i]
    _frames(lanes, kind, joint_xyz, joint_rot, axis, com, inertia, qw, ew, ow, cm, iw, r, rj, rq)
    for i in range(n):
        for a in range(3):
            e[i, a] = ew[i, a, 0]
            o[i, a] = ow[i, a, 0]
