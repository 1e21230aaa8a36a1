"""Seed 000 Table II/IV indices and the per-joint step figures on signals with closed-form answers."""
import numpy as np
import pytest

from omx_control import metrics

T_END = 1.0
A = np.array([np.pi / 4, -np.pi / 4, 0.3, -0.1])  # initial errors, rad
TAU = np.array([0.05, 0.1, 0.2, 0.02])            # decay times, s


def decaying_error(samples=200001):
    t = np.linspace(0.0, T_END, samples)
    e = A * np.exp(-t[:, None] / TAU)
    return t, e


def test_table2_iae_ise_itae_itse_of_exponential_decay():
    """Table II rows 1–4 for e_i = a_i exp(−t/τ_i): closed-form integrals over [0, 1] s."""
    t, e = decaying_error()
    x = T_END / TAU
    iae = np.sum(np.abs(A) * TAU * (1 - np.exp(-x)))
    ise = np.sum(A**2 * TAU / 2 * (1 - np.exp(-2 * x)))
    itae = np.sum(np.abs(A) * TAU**2 * (1 - np.exp(-x) * (1 + x)))
    itse = np.sum(A**2 * (TAU / 2) ** 2 * (1 - np.exp(-2 * x) * (1 + 2 * x)))
    got = metrics.integral_indices(t, e)
    assert got["IAE"] == pytest.approx(iae, rel=1e-8)
    assert got["ISE"] == pytest.approx(ise, rel=1e-8)
    assert got["ITAE"] == pytest.approx(itae, rel=1e-7)
    assert got["ITSE"] == pytest.approx(itse, rel=1e-7)


def test_indices_use_time_since_t0_on_absolute_stamps():
    """ITAE/ITSE weight by τ = t − t0: a bag stamped from 1000 s gives the same numbers."""
    t, e = decaying_error(20001)
    here = metrics.integral_indices(t, e)
    shifted = metrics.integral_indices(t + 1000.0, e, t0=1000.0, tf=1001.0)
    for key in here:
        assert shifted[key] == pytest.approx(here[key], rel=1e-13, abs=0)   # measured rel. error <= 2.4e-15


def test_eq63_phase_trajectory_length_of_unit_frequency_sine():
    """Eq. 60/63 with x = (e, ė): e = a sin t gives ‖(ė, ë)‖ = |a| so L = |a| T exactly; the
    footnote's ∫|ė| dt over one period is 4|a|."""
    a = 0.7
    t = np.linspace(0.0, 2 * np.pi, 400001)
    e = a * np.sin(t)[:, None]
    de = a * np.cos(t)[:, None]
    dde = -a * np.sin(t)[:, None]
    assert metrics.phase_trajectory_length(t, de, dde) == pytest.approx(a * 2 * np.pi, rel=1e-9)
    assert metrics.error_path_length(t, de) == pytest.approx(4 * a, rel=1e-9)     # measured rel. 2.1e-11
    # the derivatives estimated from samples give the same L
    assert metrics.performance_indices(t, e)["L"] == pytest.approx(a * 2 * np.pi, rel=1e-8)   # measured rel. 6.2e-11


def test_table3_footnote_j0_is_1e6_times_final_squared_error():
    """J0 = 10⁶ Σ e_i²(tf): e(tf) = (1e-3, −2e-3, 0, 0) gives 5."""
    assert metrics.terminal_cost([1e-3, -2e-3, 0.0, 0.0]) == pytest.approx(5.0, rel=1e-12)


def test_table4_oni_equals_l_over_ise_in_every_row():
    """Table IV's ONI column is L_tf / ISE in all five rows (to the table's rounding), which is the
    convention `performance_indices` uses."""
    rows = {  # ISE, L_tf, ONI from Table IV
        "IAE": (0.1315, 828.4333, 6300.1), "ISE": (0.1280, 619.8830, 4843.8),
        "ITAE": (0.1316, 1091.2, 8291.6), "ITSE": (0.1285, 699.5834, 5445.1),
        "PTL": (0.1641, 397.0680, 2419.4)}
    for ise, length, oni in rows.values():
        assert length / oni == pytest.approx(ise, abs=6e-5)
    t, e = decaying_error(20001)
    got = metrics.performance_indices(t, e)
    assert got["ONI"] == pytest.approx(got["L"] / got["ISE"], rel=1e-12)


def test_indices_accept_a_batch_of_rollouts():
    """A leading batch axis (a GA population) gives one number per rollout, equal to one-by-one."""
    t, e = decaying_error(5001)
    batch = np.stack([e, 2 * e, 0.5 * e])
    got = metrics.performance_indices(t, batch)
    single = metrics.performance_indices(t, e)
    assert got["ISE"].shape == (3,)
    assert got["ISE"] == pytest.approx(single["ISE"] * np.array([1, 4, 0.25]), rel=1e-13, abs=0)   # measured 2e-15
    assert got["IAE"] == pytest.approx(single["IAE"] * np.array([1, 2, 0.5]), rel=1e-12)
    assert got["J0"] == pytest.approx(single["J0"] * np.array([1, 4, 0.25]), rel=1e-12)


def test_first_order_step_rise_10_90_is_tau_ln9_and_settling_2pct_is_tau_ln50():
    """q = q_f (1 − e^{−t/τ}): rise 10–90 % = τ ln 9, 2 % settling = τ ln 50, no overshoot."""
    tau = 0.1
    t = np.linspace(0.0, 1.0, 100001)
    q_final = np.array([np.pi / 4, -np.pi / 4])
    q = q_final * (1 - np.exp(-t[:, None] / tau))
    got = metrics.step_response(t, q, q_final)
    assert got["rise_time"] == pytest.approx([tau * np.log(9)] * 2, abs=2e-5)
    assert got["settling_time"] == pytest.approx([tau * np.log(50)] * 2, abs=2e-5)
    assert got["overshoot_pct"] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert got["steady_state_error"] == pytest.approx(q_final * np.exp(-1.0 / tau), rel=1e-10, abs=0)  # meas. 6.5e-13


def test_second_order_step_overshoot_is_exp_minus_pi_zeta_over_sqrt():
    """Underdamped 2nd order, ζ = 0.3: overshoot 100·exp(−πζ/√(1−ζ²)) = 37.23 %, either sign."""
    zeta, wn = 0.3, 30.0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 1.0, 200001)
    shape = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    q_final = np.array([0.5, -0.8])
    got = metrics.step_response(t, shape[:, None] * q_final, q_final)
    expected = 100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2))
    assert expected == pytest.approx(37.23, abs=0.01)
    assert got["overshoot_pct"] == pytest.approx([expected, expected], rel=1e-8)   # measured rel. 5.8e-10


def test_settling_time_is_nan_when_outside_band_at_tf():
    """A response still 10 % away at tf has not settled."""
    t = np.linspace(0.0, 1.0, 101)
    q = np.full((101, 1), 0.9)
    got = metrics.step_response(t, q, [1.0], q_initial=[0.0])
    assert np.isnan(got["settling_time"][0])
    assert got["steady_state_error"][0] == pytest.approx(0.1, rel=0, abs=1e-15)    # measured 2.8e-17


def test_torque_peak_and_time_in_saturation_of_a_clipped_sine():
    """u = clip(5 sin t, ±4): peak 4 N·m, saturated 2(π − 2 asin 0.8) s over one period."""
    t = np.linspace(0.0, 2 * np.pi, 400001)
    u = np.clip(5 * np.sin(t), -4, 4)[:, None]
    got = metrics.torque_usage(t, u, 4.0)
    assert got["peak_torque"][0] == pytest.approx(4.0)
    assert got["saturation_time"][0] == pytest.approx(2 * (np.pi - 2 * np.arcsin(0.8)), abs=1e-4)


def test_window_with_fewer_than_two_samples_is_refused():
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(ValueError, match="fewer than 2 samples"):
        metrics.integral_indices(t, np.zeros((11, 4)), t0=2.0, tf=3.0)


# ------------------------------------------------- performance_indices on a window of non-uniform stamps
TAU_COMMON = 0.1                                   # one decay time, so that L has a closed form too


def jittered_stamps(t_end, mean_step, seed=5):
    """Increasing stamps from 0 with steps uniform in [0.5, 1.5] × mean_step (a bag's irregular stamps)."""
    steps = np.random.default_rng(seed).uniform(0.5, 1.5, int(t_end / mean_step) + 1) * mean_step
    return np.concatenate([[0.0], np.cumsum(steps)])


def exp_integrals(c, tau, u, w, t0):
    """∫_u^w c e^{−t/τ} dt and ∫_u^w (t − t0) c e^{−t/τ} dt (closed forms)."""
    plain = c * tau * (np.exp(-u / tau) - np.exp(-w / tau))
    weighted = c * tau * ((u - t0 + tau) * np.exp(-u / tau) - (w - t0 + tau) * np.exp(-w / tau))
    return plain, weighted


def window_closed_forms(t, t0, tf):
    """Seed 000 Table II/IV indices (DESIGN §7) of e_i = a_i e^{−t/τ} over the samples with t0 <= t <= tf
    (the trapezoidal rule's interval [u, w]: first and last stamp inside the window), τ weighting t − t0."""
    inside = t[(t >= t0) & (t <= tf)]
    u, w = inside[0], inside[-1]
    iae, itae = exp_integrals(np.abs(A).sum(), TAU_COMMON, u, w, t0)
    ise, itse = exp_integrals((A**2).sum(), TAU_COMMON / 2, u, w, t0)
    # ‖(ė, ë)‖ = ‖a‖ e^{−t/τ} sqrt(1/τ² + 1/τ⁴)
    length, _ = exp_integrals(np.linalg.norm(A) * np.sqrt(TAU_COMMON**-2 + TAU_COMMON**-4), TAU_COMMON, u, w, t0)
    j0 = 1e6 * (A**2).sum() * np.exp(-2 * w / TAU_COMMON)
    return {"IAE": iae, "ISE": ise, "ITAE": itae, "ITSE": itse, "L": length, "ONI": length / ise, "J0": j0}


@pytest.mark.parametrize("t0, tf", [(0.0, 0.6), (0.1234567, 0.7654321)], ids=["from_start", "between_stamps"])
def test_table4_indices_over_a_window_before_the_records_end_on_non_uniform_stamps(t0, tf):
    """DESIGN §7 / seed 000 Table II, IV: IAE, ISE, ITAE, ITSE, L = ∫‖(ė, ë)‖ dt, ONI = L/ISE and
    J0 = 10⁶ Σ e_i²(tf) of e_i = a_i e^{−t/τ} over [t0, tf] with tf = 0.6–0.77 s of a 1.5 s record, stamps
    jittered ±50 % around 20 µs; after tf the record holds a 10 rad error, which must not count. Exact
    ė, ë are passed, so only the windowing and the trapezoidal rule are tested here (closed forms over the
    first..last stamp inside the window)."""
    t = jittered_stamps(1.5, 2e-5)
    e = A * np.exp(-t[:, None] / TAU_COMMON)
    de, dde = -e / TAU_COMMON, e / TAU_COMMON**2
    after = t > tf
    e[after], de[after], dde[after] = 10.0, 1e3, 1e5
    got = metrics.performance_indices(t, e, de, dde, t0=t0, tf=tf)
    expected = window_closed_forms(t, t0, tf)
    # measured rel. errors: IAE, ITAE, L 4.3e-9, ISE, ITSE 1.7e-8, ONI 1.3e-8 (trapezoidal rule, steps 10-30 µs,
    # h²/12τ² for the τ/2 = 50 ms of e²), J0 4e-16
    for key, value in expected.items():
        assert got[key] == pytest.approx(value, rel=1e-13 if key == "J0" else 1e-7, abs=0), key


def test_table4_l_from_finite_differences_on_non_uniform_stamps():
    """`performance_indices` without ė, ë: its second-order differences on the jittered stamps give the closed-form
    L (seed 000 eqs. 60/63, DESIGN §7) of e_i = a_i e^{−t/τ} over [0.1, 0.8] s of a 1 s record, and J0 at 0.8 s."""
    t = jittered_stamps(1.0, 2e-5)
    e = A * np.exp(-t[:, None] / TAU_COMMON)
    got = metrics.performance_indices(t, e, t0=0.1, tf=0.8)
    expected = window_closed_forms(t, 0.1, 0.8)
    # measured rel. error 1.8e-8 (np.gradient's non-uniform second-order differences + the trapezoidal rule)
    assert got["L"] == pytest.approx(expected["L"], rel=1e-7, abs=0)
    assert got["J0"] == pytest.approx(expected["J0"], rel=1e-13, abs=0)
