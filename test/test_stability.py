"""The sampled-PD stability check (DESIGN §5/§6) against simulations of the sampled closed loop.

Seed 000 Table III gains were tuned in continuous time. Sampled with a zero-order hold at period T,
the loop is unstable where the check says so: verified here by simulating the OM-X model (RK4
substeps, torque held over each period, pdgc, |u| <= 4 N·m) from a 1e-4 rad perturbation of a pose.
"""
import numpy as np
import pytest

from omx_control import stability
from omx_control.laws import pdgc, saturate
from omx_control.model import load_robot

ROBOT = load_robot("omx_x")
Q_START = np.zeros(4)                                             # seed 000's initial pose
Q_GOAL = np.array([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4])  # its π/4 step target
TABLE3 = {
    "ise": ([27.2611, 27.9522, 19.1607, 21.2494], [1.1672, 1.0416, 1.2212, 0.4937]),
    "itse": ([23.6809, 32.4686, 19.8735, 20.0180], [1.0937, 1.2104, 1.1949, 0.2419]),
    "ptl": ([20.6809, 20.4686, 15.2202, 8.2685], [1.0937, 2.4688, 1.8000, 0.9280]),
    "itae": ([34.1013, 35.8940, 15.7779, 31.5020], [1.1599, 1.7048, 0.6879, 0.0926]),
}


def gains(name):
    kp, kd = TABLE3[name]
    return np.array(kp), np.array(kd)


def simulated_drift(kp, kd, rate, q_hold, duration=0.4, substeps=4, late_substeps=0):
    """Largest |θ − θ_hold| (rad) over the last fifth of a sampled pdgc run holding q_hold; the
    command of sample k takes effect after `late_substeps` of the period's substeps."""
    period = 1.0 / rate
    h = period / substeps
    q = q_hold + 1e-4 * np.array([1.0, -1.0, 1.0, -1.0])
    dq = np.zeros(4)
    zero = np.zeros(4)
    steps = int(duration * rate)
    drift = []
    u_previous = saturate(pdgc(ROBOT, q_hold, zero, q_hold, zero, zero, kp, kd), 4.0)
    for _ in range(steps):
        u_new = saturate(pdgc(ROBOT, q, dq, q_hold, zero, zero, kp, kd), 4.0)  # held (ZOH)
        for j in range(substeps):
            u = u_previous if j < late_substeps else u_new
            k1v, k1a = dq, ROBOT.forward_dynamics(q, dq, u)
            k2v, k2a = dq + h / 2 * k1a, ROBOT.forward_dynamics(q + h / 2 * k1v, dq + h / 2 * k1a, u)
            k3v, k3a = dq + h / 2 * k2a, ROBOT.forward_dynamics(q + h / 2 * k2v, dq + h / 2 * k2a, u)
            k4v, k4a = dq + h * k3a, ROBOT.forward_dynamics(q + h * k3v, dq + h * k3a, u)
            q = q + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            dq = dq + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        u_previous = u_new
        drift.append(np.abs(q - q_hold).max())
    return max(drift[-steps // 5:])


def test_ise_gains_flagged_at_1khz_not_at_4khz():
    """DESIGN §6: seed 000's ISE gains are unstable sampled at 1 kHz, fine at 4 kHz."""
    kp, kd = gains("ise")
    at_1k = stability.check_sample_rate(ROBOT, Q_START, kp, kd, 1000.0)
    at_4k = stability.check_sample_rate(ROBOT, Q_START, kp, kd, 4000.0)
    assert not at_1k.stable and at_1k.spectral_radius == pytest.approx(3.02, abs=0.05)
    assert at_4k.stable and at_4k.spectral_radius < 0.999
    assert at_1k.worst_joint == 3 and at_1k.kd_t_over_m[3] == pytest.approx(3.58, abs=0.05)
    assert "UNSTABLE at 1000 Hz" in at_1k.message(ROBOT.joint_names)
    assert "joint4" in at_1k.message(ROBOT.joint_names)


@pytest.mark.parametrize("name, rate, unstable", [
    ("ise", 1000, True), ("ise", 1750, True), ("ise", 2000, False),
    ("itse", 1000, True), ("itse", 1250, False),
    ("ptl", 3000, True), ("ptl", 4000, False),
    ("itae", 1000, False),
])
def test_check_agrees_with_the_simulated_sampled_loop(name, rate, unstable):
    """Unstable by the check <=> a 1e-4 rad perturbation of q = 0 grows past 1e-2 rad in 0.4 s;
    stable <=> it decays below 1e-5 rad."""
    kp, kd = gains(name)
    check = stability.check_sample_rate(ROBOT, Q_START, kp, kd, rate)
    drift = simulated_drift(kp, kd, rate, Q_START)
    assert check.stable is (not unstable)
    if unstable:
        assert drift > 1e-2
    else:
        assert drift < 1e-5


def test_diagonal_of_m_alone_would_miss_the_1khz_instability():
    """Why the check uses m_eff = 1/(M⁻¹)_ii: with M44 the per-joint loop looks stable at 1 kHz
    (kd4 T/M44 = 1.04 < 2), yet the simulation above diverges; m_eff4 = 1.38e-4 kg·m² is 3.4×
    smaller than M44 = 4.75e-4 kg·m² at q = 0 and gives kd4 T/m_eff4 = 3.58 > 2."""
    kp, kd = gains("ise")
    mass = ROBOT.mass_matrix(Q_START)
    assert mass[3, 3] == pytest.approx(4.75e-4, rel=0.01)
    m_eff = stability.effective_inertia(ROBOT, Q_START)
    assert m_eff[3] == pytest.approx(1.38e-4, rel=0.01)
    assert stability.joint_spectral_radius(np.diag(mass), kp, kd, 1e-3).max() < 1.0
    assert stability.joint_spectral_radius(m_eff, kp, kd, 1e-3)[3] > 2.0


def test_per_joint_jury_bound_kd_t_over_m_below_2_and_kp_t_below_2kd():
    """Double integrator m, ZOH at T: |z| < 1 <=> kd T/m < 2 and kp T < 2 kd."""
    m, period = 1e-3, 1e-3
    for kd_t_over_m, kp, inside in [(1.99, 10.0, True), (2.01, 10.0, False), (1.0, 1900.0, True),
                                    (1.0, 2100.0, False)]:
        kd = kd_t_over_m * m / period
        radius = stability.joint_spectral_radius(m, kp, kd, period)
        assert bool(radius < 1.0) is inside
        assert bool(stability.joint_bound_satisfied(m, kp, kd, period)) is inside


def test_stability_depends_on_the_pose():
    """ISE gains at 1 kHz: unstable at the start pose q = 0, stable at the step's goal pose."""
    kp, kd = gains("ise")
    assert not stability.check_sample_rate(ROBOT, Q_START, kp, kd, 1000.0).stable
    at_goal = stability.check_sample_rate(ROBOT, Q_GOAL, kp, kd, 1000.0)
    assert at_goal.stable and at_goal.spectral_radius == pytest.approx(0.993, abs=0.002)


def test_max_stable_period_of_the_ise_gains_is_half_a_millisecond_at_q0():
    """Bisection on ρ: the ISE gains need T < 0.503 ms (> 1.99 kHz) at q = 0."""
    kp, kd = gains("ise")
    period = stability.max_stable_period(ROBOT, Q_START, kp, kd)
    assert period == pytest.approx(0.503e-3, abs=0.005e-3)
    assert stability.loop_spectral_radius(ROBOT, Q_START, kp, kd, 0.99 * period) < 1.0
    assert stability.loop_spectral_radius(ROBOT, Q_START, kp, kd, 1.01 * period) > 1.0


def test_late_commands_shrink_the_margin_as_the_delay_model_predicts():
    """Realtime driver: the answer lands d·T into the period. ISE gains at 2 kHz, q = 0: stable
    at d = 0 (ρ 0.992), unstable at d = 0.75 (ρ 1.23) — and so is the simulated loop."""
    kp, kd = gains("ise")
    on_time = stability.check_sample_rate(ROBOT, Q_START, kp, kd, 2000.0)
    late = stability.check_sample_rate(ROBOT, Q_START, kp, kd, 2000.0, delay=0.75)
    assert on_time.stable and not late.stable
    assert late.spectral_radius == pytest.approx(1.23, abs=0.01)
    assert "0.75 period late" in late.message()
    assert simulated_drift(kp, kd, 2000, Q_START) < 1e-5
    assert simulated_drift(kp, kd, 2000, Q_START, late_substeps=3) > 1e-3
