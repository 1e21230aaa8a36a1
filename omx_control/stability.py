"""Is a PD gain set stable when the law runs at sample period T? (DESIGN §5–§6)

The controller computes u_k from the sample (θ_k, θ̇_k) and the driver holds it for one period
(zero-order hold; in lockstep mode there is no further delay). Seed 000's gains were tuned in
continuous time, where any Kp, Kd > 0 is stable (eqs. 51–57); sampled, a derivative gain that is
large against the inertia it drives makes the loop oscillate and grow.

Criterion (what `check_sample_rate` decides on): the spectral radius ρ of the exact discretisation
of the closed loop linearised at pose q,

    x = (δθ, δθ̇),  ẋ = [[0, I], [−M⁻¹ ∂G/∂θ, 0]] x + [0; M⁻¹] u,     u_k = −K x_k,
    K = [Kp − ∂G/∂θ, Kd] for laws that compensate G(θ) at the measured pose (pdgc,
    pd_feedforward), K = [Kp, Kd] otherwise,
    x_{k+1} = (e^{A T} − ∫₀ᵀ e^{A s} ds B K) x_k,     stable ⇔ ρ < 1.

Per joint (to say *which* joint and by how much) the same loop is reduced to a double integrator
with the inertia the joint actually drives when the other joints are free, the effective inertia
m_i = 1 / (M⁻¹)_ii ("the diagonal of M" read through M⁻¹). Its ZOH closed loop
z² − (2 − kd T/m − kp T²/2m) z + (1 − kd T/m + kp T²/2m) has, by Jury's test,
|z| < 1 ⇔ kd T/m < 2 and kp T < 2 kd.

Why not M_ii itself: for the OM-X at q = 0, M44 = 4.75e-4 kg·m² but 1/(M⁻¹)44 = 1.38e-4 kg·m²
(joint 4 swings joints 2–3 back). With M_ii no Table III set is ever flagged (ρ ≤ 0.99 for all five
at 1 kHz), yet simulating the sampled loop (RK4 plant, ZOH, exact sampling) from a 1e-4 rad
perturbation of q = 0 gives:

    gains  rate Hz   simulated          full ρ    per-joint ρ (m_eff)   kd4 T/m_eff4
    ISE    1000      grows to 0.2 rad   3.02      2.61                  3.58
    ISE    1500      grows to 0.08 rad  1.66      1.39                  2.39
    ISE    1750      grows              1.28      1.05                  2.05
    ISE    2000      decays             0.992     0.992                 1.79
    ISE    4000      decays             0.996     0.996                 0.89
    ITSE   1000      grows to 0.06 rad  1.19      0.983                 1.75
    ITSE   1250      decays             0.986     0.987                 1.40
    PTL    1000      grows to 1 rad     6.33      5.75                  6.73
    PTL    3000      grows to 0.14 rad  1.44      1.24                  2.24
    PTL    3500      grows              1.09      0.998                 1.92
    PTL    4000      decays             0.998     0.998                 1.68
    IAE, ITAE 1000   decay              < 0.983

Largest stable period by ρ at q = 0 (at the goal pose): IAE 1.19 ms (1.01), ISE 0.50 ms (1.00),
ITAE 2.12 ms (1.60), ITSE 0.92 ms (1.17), PTL 0.27 ms (0.56): only ITAE keeps a margin at 1 kHz.

The full ρ agrees with the simulation in every case; the per-joint bound is the right
explanation (joint 4: kd4 T / m_eff4 against 2) but misses the cases that joint coupling tips
over just below kd T/m = 2 (ITSE at 1 kHz, PTL at 3.5 kHz). The verdict therefore uses ρ, and the
report names the joint with the largest kd T/m_eff. At the goal pose of seed 000's step the loop
is better damped (ISE at 1 kHz: ρ = 0.993 at q = (π/4, −π/4, −π/4, −π/4)), which is why stability
must be judged at the pose the arm is at: the controller checks the first measured pose and the
current one whenever gains change.

Late commands shrink the margin: `delay` = D + d periods (the command of sample k acts from
(k + D + d)·T, the previous one holding until then) adds the commands still to act to the state.
Real servos give fractions (the goal current written d·T after sample k); the realtime loop here
(driver at 1 kHz, controller in another process over DDS: each command 1.5–3 ms after its state)
gives whole periods, since the simulated driver applies a command that arrives after the next
sample was published from the next period boundary (D = 1..3; the controller measures D and checks
with it). For the ISE gains at 2 kHz, q = 0: ρ = 0.992 at d = 0 and 0.25, 1.005 at d = 0.5, 1.23 at
d = 0.75 (simulated: a 1e-4 rad perturbation decays / stays / grows to 1e-2 rad in 0.4 s). The
defaults before delays were modelled (kp 0.9514, 14.0, 48.05, 14.96, kd 0.08402, 0.7715, 0.1373,
0.04277, built for T = 2 ms at delay 0) reach ρ = 1.17 at 1 kHz with D = 2 (1.06 at q = (0.3,
−0.4, 0.5, 0.2)) and flail in the realtime tests; the current ones (config/controller.yaml) hold
every pose of the joint-limit box at 1 kHz for any delay up to 3.87 periods and at 500 Hz up to
1.68.

Gains for every pose (the next pose is unknown): `workspace_inertia_bounds` gives each joint's
smallest m_i over the joint limits, and `fallback_gains` scales a gain set per joint (lower
bandwidth, the damping ratio kept or raised) into the fraction JURY_FRACTION of the per-joint
limits there, sized for an effective period that grows with the delay, for a controller whose
measured rate and delay are too slow for its gains. The per-joint figure ignores coupling: the
velocity loop's eigenvalues are those of T M⁻¹ Kd, whose largest exceeds max_i kd_i T/m_i by up
to κ = 2.26 on the OM-X (see JURY_FRACTION). The defaults were searched per joint instead (best
ITAE of seed 000's step with ρ < 1 at T = 1 ms, D = 0..3 and T = 2 ms, D = 0..1, also with every
period 1.25× longer). Their ρ stays near 1 (0.9994 at worst): joint 1 drives 112× more inertia
stretched out than folded, which leaves it a slow mode there, ρ >= ~√(1 − kd_1 T/m_max,1); the
margin is in the period and the delay, not in ρ.

Units: q rad, kp N·m/rad, kd N·m·s/rad, period s, inertia kg·m².
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

GRAVITY_FEEDBACK_LAWS = frozenset({"pdgc", "pd_feedforward"})
"""Laws whose G(θ) term is evaluated at the measured pose (so it feeds back ∂G/∂θ)."""

JURY_FRACTION = 0.35
"""Fraction of the per-joint Jury limits that fallback gains keep to (at delay 0): kd T/m_min
<= 2·0.35 = 0.7 and kp T <= 2·0.35·kd = 0.7 kd. Well below 1 because the joints are coupled: with
every joint at kd_i T/m_min_i = 2f, the velocity loop's largest eigenvalue
λ_max(T M⁻¹ Kd) reaches 2f·κ, κ = max_q λ_max(diag(m_min)^½ M⁻¹(q) diag(m_min)^½) = 2.26 for the
OM-X (joints 2–4 folded, q3 ≈ −1.4). So f < 0.44 is needed; with every joint at the bound the
full loop on a 17-point-a-joint grid of the limits stays stable up to a 1.01× (f = 0.44),
1.11× (0.40) and 1.27× (0.35) longer period."""


def effective_inertia(robot, q):
    """1 / (M⁻¹(q))_ii: the inertia joint i drives with the other joints free, (..., n) kg·m²."""
    mass = np.asarray(robot.mass_matrix(q))
    return 1.0 / np.diagonal(np.linalg.inv(mass), axis1=-2, axis2=-1)


def _box_grid(lower, upper, points):
    """All combinations of `points` values per axis over [lower, upper], (points**k, k)."""
    axes = [np.linspace(lo, hi, points) for lo, hi in zip(lower, upper)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))


def workspace_inertia_bounds(robot, points=9, refine=6, poses=False):
    """Smallest and largest effective inertia each joint drives over the joint limits, (m_min (n,),
    m_max (n,)) kg·m²; with poses=True also where: (m_min, m_max, q_min (n, n), q_max (n, n)),
    row i the pose (rad) of joint i's minimum / maximum.

    m_i(q) = 1/(M⁻¹(q))_ii on a grid of `points` values per joint between robot.lower and
    robot.upper, then `refine` rounds of a 5-per-axis local grid (half the spacing each round)
    around the 3 best grid poses of each joint's minimum and maximum. The grid alone misses the
    extremes, which lie between its points: with 9 points the OM-X's joint-1 minimum comes out at
    3.92e-4 kg·m² where it is 2.40e-4 (q ≈ (0, −0.13, −1.5, 0.21): the arm folded onto the base
    axis), and kd sized to 3.92e-4 would be 1.6× too large there. Refined: m_min = (2.40e-4,
    2.204e-3, 3.92e-4, 1.222e-4), m_max = (2.694e-2, 7.564e-3, 4.533e-3, 4.66e-4), within 0.4 % of
    a local optimiser; ~25 ms at start-up (7 batched mass-matrix evaluations, 19 000 poses).
    M does not depend on the first joint of a serial chain (turning the whole arm about its axis
    changes no kinetic energy), so that joint is held at 0 unless the robot maps its coordinates
    onto the chain (`chain_map`).
    """
    lower = np.asarray(robot.lower, dtype=float)
    upper = np.asarray(robot.upper, dtype=float)
    n = lower.size
    free = np.arange(1 if getattr(robot, "chain_map", None) is None else 0, n)
    lo, hi = lower[free], upper[free]

    def inertia(x):                      # x (N, len(free)) -> m_eff (N, n)
        q = np.zeros((x.shape[0], n))
        q[:, free] = x
        return effective_inertia(robot, q)

    grid = _box_grid(lo, hi, points)
    m = inertia(grid)
    arg_min, arg_max = m.argmin(axis=0), m.argmax(axis=0)
    m_min, m_max = m[arg_min, np.arange(n)], m[arg_max, np.arange(n)]
    x_min, x_max = grid[arg_min], grid[arg_max]              # (n, len(free)): where, per joint
    if refine and free.size:
        # (joint, sign, pose): sign +1 looks for the joint's minimum, −1 for its maximum
        seeds = [(i, sign, grid[k]) for i in range(n) for sign in (1.0, -1.0)
                 for k in np.argsort(sign * m[:, i])[:3]]
        local = _box_grid(-np.ones(free.size), np.ones(free.size), 5)
        half = (hi - lo) / (points - 1)
        for _ in range(refine):
            centre = np.array([pose for _, _, pose in seeds])
            trial = np.clip(centre[:, None, :] + local * half, lo, hi)      # (S, 5**k, k)
            mt = inertia(trial.reshape(-1, free.size)).reshape(len(seeds), len(local), n)
            flat_trial = trial.reshape(-1, free.size)
            flat = mt.reshape(-1, n)
            for i in range(n):
                k_lo, k_hi = np.argmin(flat[:, i]), np.argmax(flat[:, i])
                if flat[k_lo, i] < m_min[i]:
                    m_min[i], x_min[i] = flat[k_lo, i], flat_trial[k_lo]
                if flat[k_hi, i] > m_max[i]:
                    m_max[i], x_max[i] = flat[k_hi, i], flat_trial[k_hi]
            seeds = [(i, sign, trial[s, np.argmin(sign * mt[s, :, i])])
                     for s, (i, sign, _) in enumerate(seeds)]
            half = half / 2.0
    if not poses:
        return m_min, m_max
    q_min, q_max = np.zeros((n, n)), np.zeros((n, n))
    q_min[:, free], q_max[:, free] = x_min, x_max
    return m_min, m_max, q_min, q_max


def joint_spectral_radius(inertia, kp, kd, period):
    """Spectral radius (..., n) of the ZOH-sampled PD loop of a double integrator per joint.

    inertia (..., n) kg·m², kp, kd (..., n), period s. The roots of
    z² − (2 − kd T/m − kp T²/2m) z + (1 − kd T/m + kp T²/2m) = 0.
    """
    m = np.asarray(inertia, dtype=float)
    a = np.asarray(kd, dtype=float) * period / m
    b = np.asarray(kp, dtype=float) * period * period / (2.0 * m)
    trace = 2.0 - a - b
    det = 1.0 - a + b
    disc = trace * trace - 4.0 * det
    root = np.sqrt(np.abs(disc))
    real_roots = np.maximum(np.abs(trace + root), np.abs(trace - root)) / 2.0
    complex_roots = np.sqrt(np.maximum(det, 0.0))
    return np.where(disc >= 0.0, real_roots, complex_roots)


def joint_bound_satisfied(inertia, kp, kd, period):
    """Jury's test of the per-joint loop: kd T/m < 2 and kp T < 2 kd, (..., n) bool."""
    kp = np.asarray(kp, dtype=float)
    kd = np.asarray(kd, dtype=float)
    return (kd * period / np.asarray(inertia, dtype=float) < 2.0) & (kp * period < 2.0 * kd)


def _zoh(a_c, b_c, tau):
    """(e^{A τ}, ∫₀^τ e^{A s} ds B) by one block exponential; a_c (..., m, m), b_c (..., m, k)."""
    m, k = b_c.shape[-2:]
    block = np.zeros(a_c.shape[:-2] + (m + k, m + k))
    block[..., :m, :m] = a_c
    block[..., :m, m:] = b_c
    e = expm(block * tau)
    return e[..., :m, :m], e[..., :m, m:]


def split_delay(delay):
    """(D, d): whole periods D >= 0 and fraction 0 <= d < 1 of a command delay of `delay` periods."""
    delay = float(delay)
    if not (np.isfinite(delay) and delay >= 0.0):
        raise ValueError(f"delay must be a finite number of periods >= 0, got {delay!r}")
    whole = int(np.floor(delay))
    return whole, delay - whole


def delayed_loop(a_d, b_now, gain, whole, b_late=None):
    """The loop matrix of `loop_spectral_radius` (see there) from the discretised plant a_d (..., 2n, 2n), the
    input matrices b_now (..., 2n, n) (u_{k−D} over the period, or its last (1 − d)·T) and b_late (u_{k−D−1} over
    the first d·T, or None), the gain K (..., n, 2n) of u_k = −K x_k and the whole delay D; leading axes broadcast
    (poses, gain sets). State (x_k, u_{k−1}, …, u_{k−L}), L = D + (b_late is not None); block column 1 + j holds
    u_{k−j}."""
    n = gain.shape[-2]
    if whole == 0 and b_late is None:
        return a_d - b_now @ gain
    held = whole + (b_late is not None)
    size = 2 * n + held * n
    shape = np.broadcast_shapes(a_d.shape[:-2], b_now.shape[:-2], gain.shape[:-2])
    loop = np.zeros(shape + (size, size))
    if whole == 0:
        loop[..., :2 * n, :2 * n] = a_d - b_now @ gain
    else:
        loop[..., :2 * n, :2 * n] = a_d
        loop[..., :2 * n, 2 * n + (whole - 1) * n:2 * n + whole * n] = b_now
    if b_late is not None:
        loop[..., :2 * n, 2 * n + whole * n:] = b_late
    loop[..., 2 * n:3 * n, :2 * n] = -gain                           # u_k = −K x_k
    for j in range(1, held):                                          # u_{k−j} moves down one slot
        loop[..., 2 * n + j * n:3 * n + j * n, 2 * n + (j - 1) * n:2 * n + j * n] = np.eye(n)
    return loop


def loop_spectral_radius(robot, q, kp, kd, period, law="pdgc", delay=0.0):
    """Spectral radius of the exact ZOH discretisation of the closed loop linearised at pose q.

    See the module docstring for the model. q (n,) -> float, or a batch of poses (..., n) -> (...)
    array (batched expm: ~40 µs a pose, ~80 µs with a fractional delay, against 0.2–0.3 ms one at a
    time); kp, kd (n,), period s. `delay` (periods, >= 0; D whole periods and a fraction d): the
    command u_k computed from sample k takes effect at (k + D + d)·T and holds until the next one
    does, e.g. d = 0.4 for a driver whose answers arrive 0.4 ms into a 1 ms period, D = 2 for one
    that applies a command from the period boundary after it arrived, two periods late; 0 is the
    lockstep driver. Over period k, u_{k−D−1} acts for d·T, then u_{k−D} for (1 − d)·T:

        x_{k+1} = e^{A(1−d)T} e^{A dT} x_k + e^{A(1−d)T} Γ(dT) u_{k−D−1} + Γ((1−d)T) u_{k−D},
        Γ(τ) = ∫₀^τ e^{A s} ds B,   u_k = −K x_k,

    with the state augmented by the commands still to act, (x_k, u_{k−1}, …, u_{k−L}), L = D + 1
    (L = D when d = 0): a (2 + L)n-square loop matrix. One 3n×3n expm a pose for d = 0, two
    otherwise; the eigenvalues of the (2 + L)n matrix cost ~10 µs a pose at L = 1, ~60 µs at L = 4.
    """
    whole, fraction = split_delay(delay)
    q = np.asarray(q, dtype=float)
    n = q.shape[-1]
    poses = q.reshape(-1, n)
    count = poses.shape[0]
    mass_inv = np.linalg.inv(np.asarray(robot.mass_matrix(poses)).reshape(count, n, n))
    dgravity = np.asarray(robot.gravity_jacobian(poses)).reshape(count, n, n)
    a_c = np.zeros((count, 2 * n, 2 * n))
    a_c[:, :n, n:] = np.eye(n)
    a_c[:, n:, :n] = -mass_inv @ dgravity
    b_c = np.zeros((count, 2 * n, n))
    b_c[:, n:] = mass_inv
    stiffness = np.broadcast_to(np.diag(np.asarray(kp, dtype=float)), (count, n, n))
    if law in GRAVITY_FEEDBACK_LAWS:
        stiffness = stiffness - dgravity
    damping = np.broadcast_to(np.diag(np.asarray(kd, dtype=float)), (count, n, n))
    gain = np.concatenate([stiffness, damping], axis=-1)
    if fraction == 0.0:
        a_d, b_now = _zoh(a_c, b_c, period)           # u_{k−D} over the whole period
        b_late = None
    else:
        a_1, b_1 = _zoh(a_c, b_c, fraction * period)
        a_2, b_now = _zoh(a_c, b_c, (1.0 - fraction) * period)
        a_d, b_late = a_2 @ a_1, a_2 @ b_1            # b_late: u_{k−D−1} over the first d·T
    loop = delayed_loop(a_d, b_now, gain, whole, b_late)
    radius = np.abs(np.linalg.eigvals(loop)).max(axis=-1)
    return float(radius[0]) if q.ndim == 1 else radius.reshape(q.shape[:-1])


@dataclass(frozen=True)
class SampleRateCheck:
    """Outcome of `check_sample_rate` at one pose."""

    stable: bool
    rate_hz: float
    delay: float                    # periods (whole + fraction) before a command takes effect
    spectral_radius: float          # full linearised loop
    joint_radius: np.ndarray        # (n,) per-joint double-integrator loops
    kd_t_over_m: np.ndarray         # (n,) kd T / m_eff, against 2
    worst_joint: int                # index of the largest kd T / m_eff (closest to its limit 2)

    def message(self, joint_names=None):
        """One line for a log: verdict, rate, ρ and the worst joint's kd T/m_eff."""
        j = self.worst_joint
        name = joint_names[j] if joint_names is not None else f"joint {j + 1}"
        verdict = "stable" if self.stable else "UNSTABLE"
        unit = "period" if self.delay <= 1.0 else "periods"
        lag = f" with commands {self.delay:.2f} {unit} late" if self.delay else ""
        return (f"PD gains {verdict} at {self.rate_hz:.0f} Hz{lag}: sampled-loop spectral radius "
                f"{self.spectral_radius:.4f} (must be < 1); worst {name}: kd·T/m_eff = "
                f"{self.kd_t_over_m[j]:.2f} (per-joint limit 2)")


def check_sample_rate(robot, q, kp, kd, rate_hz, law="pdgc", delay=0.0):
    """Discrete-time stability of PD gains kp, kd (n,) at rate_hz (Hz) at pose q (n,) rad, with
    the command taking effect `delay` periods after its sample (>= 0, whole periods and a
    fraction; 0: lockstep; see `loop_spectral_radius`). The per-joint figures are for delay 0."""
    period = 1.0 / float(rate_hz)
    inertia = effective_inertia(robot, q)
    joint_radius = joint_spectral_radius(inertia, kp, kd, period)
    radius = loop_spectral_radius(robot, q, kp, kd, period, law=law, delay=delay)
    return SampleRateCheck(
        stable=bool(radius < 1.0),
        rate_hz=float(rate_hz),
        delay=float(delay),
        spectral_radius=radius,
        joint_radius=joint_radius,
        kd_t_over_m=np.asarray(kd, dtype=float) * period / inertia,
        worst_joint=int(np.argmax(np.asarray(kd, dtype=float) / inertia)),
    )


def max_stable_period(robot, q, kp, kd, law="pdgc", period_max=0.02, tolerance=1e-7):
    """Largest sample period (s) at which the linearised loop at q is still stable (bisection
    over [0, period_max]; assumes stability is lost once, as for PD on inertia)."""
    lo, hi = 0.0, float(period_max)
    if loop_spectral_radius(robot, q, kp, kd, hi, law=law) < 1.0:
        return hi
    while hi - lo > tolerance:
        mid = 0.5 * (lo + hi)
        if mid > 0.0 and loop_spectral_radius(robot, q, kp, kd, mid, law=law) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


FALLBACK_DAMPING_LAG = 1.0
"""fallback_gains sizes kd' for the effective period T·(1 + FALLBACK_DAMPING_LAG·delay) ..."""
FALLBACK_STIFFNESS_LAG = 4.0
"""... and kp'/kd' for T·(1 + FALLBACK_STIFFNESS_LAG·delay), delay in periods (see there)."""


def fallback_gains(kp, kd, rate_hz, inertia_min, fraction=JURY_FRACTION, delay=0.0):
    """Gains (kp', kd') (n,) for a controller whose sample rate rate_hz (Hz), with its commands
    acting `delay` periods late (>= 0, see `loop_spectral_radius`), is too slow for kp, kd.

    Per joint the bandwidth is scaled down: kd' = s kd, kp' = min(s² kp, 2·fraction·kd'/T_p), with
    the largest s in (0, 1] that keeps the damping inequality at `fraction` of its Jury limit,

        kd' T_d / m_min <= 2·fraction,   T_d = T·(1 + 1.0·delay)      (FALLBACK_DAMPING_LAG)
        kp' T_p <= 2·fraction·kd',       T_p = T·(1 + 4.0·delay)      (FALLBACK_STIFFNESS_LAG)

    (T = 1/rate_hz; default JURY_FRACTION = 0.35: kd' T_d/m_min <= 0.7 against the limit 2, kp' T_p
    <= 0.7 kd' against 2 kd; the margin covers the coupling the per-joint figure ignores, see the
    constant). Where s² kp already meets the stiffness bound the damping ratio ζ = kd/2√(kp m) is
    kept (ω_n = √(kp/m) drops by s); otherwise kp is cut further and the joint is more damped.
    kd is never cut for the stiffness bound (the rule before delays were modelled did, s <= 2·
    fraction·kd/(kp T)): with late commands pdgc's gravity compensation acts on an old pose, a
    term ∂G/∂θ·(θ(t − τ) − θ(t)) ≈ −∂G/∂θ·τ θ̇ that takes away up to |∂G/∂θ|_ii·τ of damping
    (OM-X: 1.03 N·m/rad·τ at joint 2, 0.46·τ at joint 3), so kd must stay above that while below
    the damping bound, a window that closes as the lag τ grows. The two lag factors are verified
    (tests) at 1000, 500 and 250 Hz with delay 0..4 periods at every pose of a 9³ grid of the
    joint limits, for the defaults and seed 000's five Table III sets (also on 17³ poses; still
    stable up to 4.5 periods at 250 Hz, 8 at 500 Hz, 10 at 1 kHz). The same-damping-ratio rule
    sized for T·(1 + 1.5·delay) is unstable at 250 Hz with delay 4 (ρ 1.0035 for the defaults,
    and so for any factor 1–3 tried); keeping kd as here with one factor c for both bounds works
    there only for c ≈ 1.22–1.29. From ~15 ms of lag on (100 Hz with 1.5 periods: ρ 1.0007,
    2 periods: 1.0057) no gains of this form hold every pose: delayed gravity compensation
    itself destabilises the loop.
    Joints that already satisfy both bounds keep their gains. inertia_min (n,) kg·m²: the smallest
    effective inertia of each joint where the arm may go (`workspace_inertia_bounds`), so that
    the result holds at every pose, not only the current one. kp N·m/rad (>= 0), kd N·m·s/rad
    (> 0). A few numpy operations (~30 µs), no model call.
    """
    kp = np.asarray(kp, dtype=float)
    kd = np.asarray(kd, dtype=float)
    inertia_min = np.asarray(inertia_min, dtype=float)
    if not (np.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate must be > 0 Hz, got {rate_hz!r}")
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction of the Jury limits must be in (0, 1), got {fraction!r}")
    if np.any(kd <= 0.0) or np.any(kp < 0.0) or np.any(inertia_min <= 0.0):
        raise ValueError("fallback gains need kd > 0, kp >= 0 and inertia_min > 0")
    whole, part = split_delay(delay)
    delay = whole + part
    period = 1.0 / float(rate_hz)
    damping_period = period * (1.0 + FALLBACK_DAMPING_LAG * delay)
    stiffness_period = period * (1.0 + FALLBACK_STIFFNESS_LAG * delay)
    scale = np.minimum(1.0, 2.0 * fraction * inertia_min / (kd * damping_period))
    kd_fallback = scale * kd
    kp_fallback = np.minimum(scale * scale * kp, 2.0 * fraction * kd_fallback / stiffness_period)
    return kp_fallback, kd_fallback
