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

Late commands (real servos: the goal current written d·T after sample k acts from then on, the
previous one holding until then) shrink the margin: `delay` = d adds the held command to the
state. (The simulated driver integrates each period at once with the newest command, so in both
of its modes an answer that arrives before the next period acts as d = 0; the controller checks
with d = 0.) For
the ISE gains at 2 kHz, q = 0: ρ = 0.992 at d = 0 and 0.25, 1.005 at d = 0.5, 1.23 at d = 0.75
(simulated: a 1e-4 rad perturbation decays / stays / grows to 1e-2 rad in 0.4 s); the controller's
defaults at 1 kHz stay stable over the joint-limit box up to d ≈ 0.5 and not at d = 0.8.

Units: q rad, kp N·m/rad, kd N·m·s/rad, period s, inertia kg·m².
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

GRAVITY_FEEDBACK_LAWS = frozenset({"pdgc", "pd_feedforward"})
"""Laws whose G(θ) term is evaluated at the measured pose (so it feeds back ∂G/∂θ)."""


def effective_inertia(robot, q):
    """1 / (M⁻¹(q))_ii: the inertia joint i drives with the other joints free, (..., n) kg·m²."""
    mass = np.asarray(robot.mass_matrix(q))
    return 1.0 / np.diagonal(np.linalg.inv(mass), axis1=-2, axis2=-1)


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
    """(e^{A τ}, ∫₀^τ e^{A s} ds B) by one block exponential."""
    m, k = b_c.shape
    block = np.zeros((m + k, m + k))
    block[:m, :m] = a_c
    block[:m, m:] = b_c
    e = expm(block * tau)
    return e[:m, :m], e[:m, m:]


def loop_spectral_radius(robot, q, kp, kd, period, law="pdgc", delay=0.0):
    """Spectral radius of the exact ZOH discretisation of the closed loop linearised at pose q (n,).

    See the module docstring for the model. kp, kd (n,), period s. `delay` (fraction of the
    period, 0 <= delay < 1): the command computed from sample k takes effect `delay`·T after it
    (the previous command holds until then), e.g. a realtime driver whose answers arrive
    0.4 ms into a 1 ms period; 0 is the lockstep driver. Costs one or three 3n×3n expm.
    """
    if not 0.0 <= delay < 1.0:
        raise ValueError(f"delay must be a fraction of the period in [0, 1), got {delay}")
    q = np.asarray(q, dtype=float)
    n = q.shape[-1]
    mass_inv = np.linalg.inv(np.asarray(robot.mass_matrix(q)))
    dgravity = np.asarray(robot.gravity_jacobian(q))
    a_c = np.zeros((2 * n, 2 * n))
    a_c[:n, n:] = np.eye(n)
    a_c[n:, :n] = -mass_inv @ dgravity
    b_c = np.zeros((2 * n, n))
    b_c[n:] = mass_inv
    stiffness = np.diag(np.asarray(kp, dtype=float))
    if law in GRAVITY_FEEDBACK_LAWS:
        stiffness = stiffness - dgravity
    gain = np.hstack([stiffness, np.diag(np.asarray(kd, dtype=float))])
    if delay == 0.0:
        a_d, b_d = _zoh(a_c, b_c, period)
        return float(np.abs(np.linalg.eigvals(a_d - b_d @ gain)).max())
    # state (x_k, u_{k-1}): u_{k-1} holds for delay·T, then u_k = −K x_k for the rest
    a_1, b_1 = _zoh(a_c, b_c, delay * period)
    a_2, b_2 = _zoh(a_c, b_c, (1.0 - delay) * period)
    top = np.hstack([a_2 @ a_1 - b_2 @ gain, a_2 @ b_1])
    bottom = np.hstack([-gain, np.zeros((n, n))])
    return float(np.abs(np.linalg.eigvals(np.vstack([top, bottom]))).max())


@dataclass(frozen=True)
class SampleRateCheck:
    """Outcome of `check_sample_rate` at one pose."""

    stable: bool
    rate_hz: float
    delay: float                    # fraction of the period before a command takes effect
    spectral_radius: float          # full linearised loop
    joint_radius: np.ndarray        # (n,) per-joint double-integrator loops
    kd_t_over_m: np.ndarray         # (n,) kd T / m_eff, against 2
    worst_joint: int                # index of the largest kd T / m_eff (closest to its limit 2)

    def message(self, joint_names=None):
        """One line for a log: verdict, rate, ρ and the worst joint's kd T/m_eff."""
        j = self.worst_joint
        name = joint_names[j] if joint_names is not None else f"joint {j + 1}"
        verdict = "stable" if self.stable else "UNSTABLE"
        lag = f" with commands {self.delay:.2f} period late" if self.delay else ""
        return (f"PD gains {verdict} at {self.rate_hz:.0f} Hz{lag}: sampled-loop spectral radius "
                f"{self.spectral_radius:.4f} (must be < 1); worst {name}: kd·T/m_eff = "
                f"{self.kd_t_over_m[j]:.2f} (per-joint limit 2)")


def check_sample_rate(robot, q, kp, kd, rate_hz, law="pdgc", delay=0.0):
    """Discrete-time stability of PD gains kp, kd (n,) at rate_hz (Hz) at pose q (n,) rad, with
    the command taking effect `delay` periods after its sample (0: lockstep; see
    `loop_spectral_radius`). The per-joint figures are for delay 0."""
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
