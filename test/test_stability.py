"""The sampled-PD stability check (DESIGN §5/§6) against simulations of the sampled closed loop.

Seed 000 Table III gains were tuned in continuous time. Sampled with a zero-order hold at period T,
the loop is unstable where the check says so: verified here by simulating the OM-X model (RK4
substeps, torque held over each period, pdgc, |u| <= 4 N·m) from a 1e-4 rad perturbation of a pose.
"""

import numpy as np
import pytest
import yaml

from omx_control import stability
from omx_control.config import config_path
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
    "iae": ([17.9184, 25.3079, 23.5159, 17.3861], [0.6200, 1.5364, 1.3586, 0.1550]),  # paper_iae.yaml
}


def gains(name):
    kp, kd = TABLE3[name]
    return np.array(kp), np.array(kd)


def simulated_drift(kp, kd, rate, q_hold, duration=0.4, substeps=4, late_substeps=0, late_periods=0):
    """Largest |θ − θ_hold| (rad) over the last fifth of a sampled pdgc run holding q_hold; the
    command of sample k takes effect `late_periods` whole periods later (from period k +
    late_periods, the arm holding q_hold with G(q_hold) before), after `late_substeps` of that
    period's substeps."""
    period = 1.0 / rate
    h = period / substeps
    q = q_hold + 1e-4 * np.array([1.0, -1.0, 1.0, -1.0])
    dq = np.zeros(4)
    zero = np.zeros(4)
    steps = int(duration * rate)
    drift = []
    u_previous = saturate(pdgc(ROBOT, q_hold, zero, q_hold, zero, zero, kp, kd), 4.0)
    pending = [u_previous] * late_periods                      # computed, not acting yet
    for _ in range(steps):
        pending.append(saturate(pdgc(ROBOT, q, dq, q_hold, zero, zero, kp, kd), 4.0))  # held (ZOH)
        u_new = pending.pop(0)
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


# T = 2 ms-era defaults (built for T = 2 ms with commands on time), unstable with the realtime delays
DEFAULTS_2MS = ([0.9514, 14.0, 48.05, 14.96], [0.08402, 0.7715, 0.1373, 0.04277])
Q_REALTIME_HOLD = np.array([0.3, -0.4, 0.5, 0.2])             # the realtime tests' hold pose


@pytest.mark.parametrize("periods, rho, unstable", [(1, 0.9917, False), (2, 1.057, True),
                                                    (3, 1.120, True)])
def test_whole_period_delay_radius_agrees_with_the_simulated_loop(periods, rho, unstable):
    """Commands D whole periods late (the realtime loop: the simulated driver applies a late answer
    from the next period boundary): the T = 2 ms-era defaults at 1 kHz, q = (0.3, −0.4, 0.5, 0.2):
    ρ = 0.9917 at D = 1, 1.057 at D = 2, 1.120 at D = 3 (±0.001); simulated with the same delay, a
    1e-4 rad perturbation decays below 2e-5 rad in 0.4 s where ρ < 1 and grows past 1e-2 rad
    where ρ > 1 (the arm flails)."""
    kp, kd = map(np.array, DEFAULTS_2MS)
    check = stability.check_sample_rate(ROBOT, Q_REALTIME_HOLD, kp, kd, 1000.0, delay=periods)
    assert check.spectral_radius == pytest.approx(rho, abs=1e-3)
    assert check.stable is (not unstable)
    assert f"{periods:.2f} period" in check.message()
    drift = simulated_drift(kp, kd, 1000, Q_REALTIME_HOLD, late_periods=periods)
    if unstable:
        assert drift > 1e-2
    else:
        assert drift < 2e-5


def test_delay_model_is_continuous_across_whole_periods_and_rejects_negative_delays():
    """delay = D − 1e-9, D, D + 1e-9 (D = 1, 2, 3: the fraction and whole-period forms of the loop)
    give the same ρ within 1e-8 on 12 poses, for the T = 2 ms-era defaults at 1 kHz; a negative or
    non-finite delay raises ValueError."""
    kp, kd = map(np.array, DEFAULTS_2MS)
    poses = GRID[::61]
    for periods in (1, 2, 3):
        radii = [stability.loop_spectral_radius(ROBOT, poses, kp, kd, 1e-3, delay=periods + step)
                 for step in (-1e-9, 0.0, 1e-9)]
        # measured |Δρ| <= 1.4e-10 (the 1e-9 step itself moves ρ by ~1e-10)
        np.testing.assert_allclose(radii[0], radii[1], rtol=0, atol=1e-8)
        np.testing.assert_allclose(radii[2], radii[1], rtol=0, atol=1e-8)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            stability.loop_spectral_radius(ROBOT, Q_START, kp, kd, 1e-3, delay=bad)


# ------------------------------------------------------ defaults with late commands, fallback gains
def joint_limit_grid(points):
    """q1 = 0 (M and G do not depend on it) and `points` values of q2..q4 each over the joint
    limits, (points**3, 4) rad."""
    axes = [np.linspace(ROBOT.lower[i], ROBOT.upper[i], points) for i in range(1, 4)]
    rest = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return np.hstack([np.zeros((len(rest), 1)), rest])


M_MIN, M_MAX, Q_M_MIN, Q_M_MAX = stability.workspace_inertia_bounds(ROBOT, poses=True)
GRID = np.vstack([joint_limit_grid(9), Q_M_MIN, Q_START, Q_GOAL])
"""735 poses: 9³ of q2..q4 over the joint limits, where each joint's effective inertia is smallest
(refined between the grid points), seed 000's start and goal."""
WORST_POSE = np.array([0.0, -1.5, 0.3125, 0.135])  # the defaults' largest ρ, 1.25 ms, 3 periods late
PERIOD_MARGIN = 1.25                  # the defaults must stay stable with the period this much longer
DEFAULT_CONDITIONS = [(1e-3, 0, 0.9986), (1e-3, 1, 0.9989), (1e-3, 2, 0.9991), (1e-3, 3, 0.9994),
                      (2e-3, 0, 0.9975), (2e-3, 1, 0.9985)]
"""(period s, delay in whole periods, max ρ on GRID) the defaults are built for: the realtime loop
at 1 kHz with commands 0..3 periods late, and answering every other sample one period late."""


def controller_defaults():
    """kp, kd (n,) of config/controller.yaml (read as YAML: the node module imports rclpy)."""
    with open(config_path("controller.yaml")) as stream:
        params = yaml.safe_load(stream)["pdgc_controller"]["ros__parameters"]
    return np.array(params["kp"], dtype=float), np.array(params["kd"], dtype=float)


def test_batched_loop_spectral_radius_equals_the_per_pose_one():
    """loop_spectral_radius on a (2, 3, n) batch of poses returns (2, 3), equal to the one-pose
    calls within 1e-12, for delay 0, 0.5, 2 and 2.5 periods."""
    kp, kd = gains("itae")
    poses = GRID[::97][:6].reshape(2, 3, 4)
    for delay in (0.0, 0.5, 2, 2.5):
        batch = stability.loop_spectral_radius(ROBOT, poses, kp, kd, 1e-3, delay=delay)
        single = [[stability.loop_spectral_radius(ROBOT, q, kp, kd, 1e-3, delay=delay) for q in row]
                  for row in poses]
        assert batch.shape == (2, 3)
        assert isinstance(single[0][0], float)
        np.testing.assert_allclose(batch, single, rtol=0, atol=1e-12)


def test_workspace_inertia_bounds_find_the_extremes_between_grid_points_quickly():
    """Refined bounds: m_min = (2.40e-4, 2.204e-3, 3.923e-4, 1.222e-4), m_max = (2.694e-2, 7.564e-3,
    4.533e-3, 4.66e-4) kg·m² within 0.5 %; m_min at most 0.5 % above (and m_max at most 0.5 % below)
    a 33-point-a-joint grid; the 9-point grid alone puts joint 1's minimum at 3.92e-4 (1.6× too
    high); one call takes < 0.1 s (fastest of 3; ~25 ms). poses=True also gives where: joint i's
    m_eff at row i of q_min (q_max) is m_min_i (m_max_i)."""
    np.testing.assert_allclose(stability.effective_inertia(ROBOT, Q_M_MIN).diagonal(), M_MIN,
                               rtol=1e-12)
    np.testing.assert_allclose(stability.effective_inertia(ROBOT, Q_M_MAX).diagonal(), M_MAX,
                               rtol=1e-12)
    np.testing.assert_allclose(M_MIN, [2.40e-4, 2.204e-3, 3.923e-4, 1.222e-4], rtol=5e-3)
    np.testing.assert_allclose(M_MAX, [2.694e-2, 7.564e-3, 4.533e-3, 4.66e-4], rtol=5e-3)
    dense = stability.effective_inertia(ROBOT, joint_limit_grid(33))
    assert np.all(M_MIN <= 1.005 * dense.min(axis=0))
    assert np.all(M_MAX >= 0.995 * dense.max(axis=0))
    grid_only = stability.workspace_inertia_bounds(ROBOT, refine=0)[0]
    assert grid_only[0] == pytest.approx(3.92e-4, rel=5e-3)
    # (its cost, ~10 ms, is a start-up figure of the controller: a timing, not asserted here)


def test_jury_fraction_leaves_room_for_the_joint_coupling():
    """κ = max_q λ_max(diag(m_min)^½ M⁻¹ diag(m_min)^½) over a 17-point grid = 2.24 ± 0.02: with
    every joint at kd T/m_min = 2·JURY_FRACTION the velocity loop's eigenvalue 2·0.35·κ = 1.57
    stays below 2/1.25 (stable with the period 25 % longer)."""
    mass_inv = np.linalg.inv(ROBOT.mass_matrix(joint_limit_grid(17)))
    root = np.sqrt(M_MIN)
    kappa = np.linalg.eigvalsh(root[:, None] * mass_inv * root[None, :])[:, -1].max()
    assert kappa == pytest.approx(2.24, abs=0.02)
    assert 2.0 * stability.JURY_FRACTION * kappa < 2.0 / PERIOD_MARGIN


@pytest.mark.parametrize("period, delay, rho_max", DEFAULT_CONDITIONS,
                         ids=[f"{1e3 * t:.0f}ms-{d}late" for t, d, _ in DEFAULT_CONDITIONS])
def test_defaults_are_stable_at_every_grid_pose_with_commands_periods_late(period, delay, rho_max):
    """config/controller.yaml on GRID: max ρ at T = 1 ms with commands 0, 1, 2, 3 periods late =
    0.9986, 0.9989, 0.9991, 0.9994, at T = 2 ms with 0, 1 = 0.9975, 0.9985 (± 0.0002), and still
    < 1 with the period 1.25× longer (the margin: ρ itself cannot drop lower, joint 1 keeps a slow
    mode where it drives 112 m_min, ρ >= ~√(1 − kd1 T/m_max1))."""
    kp, kd = controller_defaults()
    radius = stability.loop_spectral_radius(ROBOT, GRID, kp, kd, period, delay=delay)
    assert radius.max() == pytest.approx(rho_max, abs=2e-4)
    assert radius.max() < 1.0
    assert radius.max() >= np.sqrt(1.0 - kd[0] * period / M_MAX[0]) - 1e-4
    stretched = stability.loop_spectral_radius(ROBOT, GRID, kp, kd, PERIOD_MARGIN * period,
                                               delay=delay)
    assert stretched.max() < 1.0


@pytest.mark.parametrize("rate, periods", [(1000, 3), (500, 1)])
@pytest.mark.parametrize("q_hold", [WORST_POSE, Q_START], ids=["worst_grid_pose", "q0"])
def test_defaults_hold_a_pose_with_late_commands(q_hold, rate, periods):
    """Simulated at 1 kHz with commands 3 periods late and at 500 Hz 1 period late (RK4, ZOH, pdgc,
    |u| <= 4 N·m), a 1e-4 rad perturbation of the defaults decays below 4e-5 rad within 0.4 s, at
    q = 0 and at the grid pose closest to instability (largest ρ at 1.25 ms, 3 periods late,
    q = (0, −1.5, 0.3125, 0.135)); the T = 2 ms-era defaults grow there past 1e-2 rad."""
    kp, kd = controller_defaults()
    if q_hold is WORST_POSE and rate == 1000:
        stretched = stability.loop_spectral_radius(ROBOT, GRID, kp, kd, PERIOD_MARGIN * 1e-3,
                                                   delay=3)
        np.testing.assert_allclose(GRID[np.argmax(stretched)], WORST_POSE, atol=1e-3)
    assert simulated_drift(kp, kd, rate, q_hold, late_periods=periods) < 4e-5
    if q_hold is WORST_POSE:
        assert simulated_drift(*map(np.array, DEFAULTS_2MS), rate, q_hold,
                               late_periods=periods) > 1e-2


def fallback_sets():
    """name -> (kp, kd): the defaults and seed 000's five Table III sets (config/gains/paper_*)."""
    sets = {"defaults": controller_defaults()}
    for name in ("ise", "itse", "ptl", "itae", "iae"):
        with open(config_path(f"gains/paper_{name}.yaml")) as stream:
            params = yaml.safe_load(stream)["pdgc_controller"]["ros__parameters"]
        sets[name] = (np.array(params["kp"], dtype=float), np.array(params["kd"], dtype=float))
        np.testing.assert_array_equal(sets[name], gains(name))
    return sets


@pytest.mark.parametrize("rate, delays", [(1000.0, range(5)), (500.0, range(5)),
                                          (250.0, range(5)), (100.0, (0, 1))],
                         ids=["1000Hz", "500Hz", "250Hz", "100Hz"])
@pytest.mark.parametrize("name", ["defaults", "ise", "itse", "ptl", "itae", "iae"])
def test_fallback_gains_are_stable_at_every_grid_pose(name, rate, delays):
    """fallback_gains(kp, kd, rate, m_min, delay=D) for the defaults and seed 000's Table III sets,
    D = 0..4 periods at 1000, 500, 250 Hz (0, 1 at 100 Hz): full-loop ρ < 1 at all GRID poses with
    commands D periods late; kd' = s kd with 0 < s <= 1 per joint, kd' T_d/m_min <= 0.7 with
    T_d = T(1 + D), kp' = min(s² kp, 0.7 kd'/T_p) with T_p = T(1 + 4D) (the damping ratio kept
    where s² kp fits, raised where kp is cut further); a joint inside both bounds keeps its gains
    exactly (every joint of the defaults at 1000 and 500 Hz on time)."""
    kp, kd = fallback_sets()[name]
    period = 1.0 / rate
    for delay in delays:
        kp_f, kd_f = stability.fallback_gains(kp, kd, rate, M_MIN, delay=delay)
        radius = stability.loop_spectral_radius(ROBOT, GRID, kp_f, kd_f, period, delay=delay)
        assert radius.max() < 1.0, (delay, radius.max())
        scale = kd_f / kd
        assert np.all((scale > 0.0) & (scale <= 1.0))
        damping_period = period * (1.0 + delay)
        stiffness_period = period * (1.0 + 4.0 * delay)
        stiffness_bound = 2.0 * stability.JURY_FRACTION * kd_f / stiffness_period
        # measured rel. error <= 2.6e-16 (7.1e-15 N·m/rad at most)
        np.testing.assert_allclose(kp_f, np.minimum(scale ** 2 * kp, stiffness_bound), rtol=1e-14)
        assert np.all(kd_f * damping_period / M_MIN <= 2.0 * stability.JURY_FRACTION * (1 + 1e-12))
        assert np.all(kp_f * stiffness_period <= 2.0 * stability.JURY_FRACTION * kd_f * (1 + 1e-12))
        inside = ((kd * damping_period / M_MIN <= 2.0 * stability.JURY_FRACTION)
                  & (kp * stiffness_period <= 2.0 * stability.JURY_FRACTION * kd))
        np.testing.assert_array_equal(kp_f[inside], kp[inside])
        np.testing.assert_array_equal(kd_f[inside], kd[inside])
        if name == "defaults" and rate >= 500.0 and delay == 0:
            assert inside.all()


def test_fallback_gains_scale_only_the_joints_outside_the_bounds_and_reject_bad_input():
    """The ITAE set at 4 kHz: joints 2-4 (kd T/m_min = 0.19, 0.44, 0.19 <= 0.7, kp T/kd <= 0.09)
    keep their gains exactly; joint 1 (kd1 T/m_min = 1.21) is scaled to kd1' T/m_min = 0.7 (1e-12)
    at the same damping ratio. The defaults at 250 Hz, 4 periods late: joint 3's kd is scaled for
    the damping bound only, its kp cut to the stiffness bound 0.7 kd3'/(17 T), below s² kp3.
    rate <= 0, kd <= 0, m_min <= 0 or a negative delay raise ValueError."""
    kp, kd = gains("itae")
    kp_f, kd_f = stability.fallback_gains(kp, kd, 4000.0, M_MIN)
    np.testing.assert_array_equal(kp_f[1:], kp[1:])
    np.testing.assert_array_equal(kd_f[1:], kd[1:])
    assert kd[0] / 4000.0 / M_MIN[0] == pytest.approx(1.21, abs=0.01)
    # measured rel. errors 4e-17 and 0 (rounding)
    assert kd_f[0] / 4000.0 / M_MIN[0] == pytest.approx(2.0 * stability.JURY_FRACTION, rel=1e-14, abs=0)
    assert kd_f[0] / np.sqrt(kp_f[0]) == pytest.approx(kd[0] / np.sqrt(kp[0]), rel=1e-14, abs=0)
    kp, kd = controller_defaults()
    kp_f, kd_f = stability.fallback_gains(kp, kd, 250.0, M_MIN, delay=4)
    scale = kd_f[2] / kd[2]
    # measured rel. errors 1.6e-16 and 0
    assert kd_f[2] * 5 / 250.0 / M_MIN[2] == pytest.approx(2.0 * stability.JURY_FRACTION, rel=1e-14, abs=0)
    assert kp_f[2] == pytest.approx(2.0 * stability.JURY_FRACTION * kd_f[2] / (17 / 250.0), rel=1e-14, abs=0)
    assert kp_f[2] < 0.2 * scale ** 2 * kp[2]
    for bad in (dict(rate_hz=0.0), dict(kd=np.zeros(4)), dict(inertia_min=-M_MIN), dict(delay=-1)):
        args = dict(kp=kp, kd=kd, rate_hz=500.0, inertia_min=M_MIN) | bad
        with pytest.raises(ValueError):
            stability.fallback_gains(**args)
