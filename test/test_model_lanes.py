"""The lane layout of omx_control.model.dynamics: batches are cut into chunks of L configurations (padded at the
end), one configuration runs an L = 1 chunk compiled separately, and per-lane held joints (hard stops) differ
within a chunk. None of that may change a result: every path must give the same numbers bit for bit."""
import numpy as np
import pytest

from omx_control.model import dynamics, load_robot

N = 2 * dynamics.LANES + 3      # three chunks, the last one padded


@pytest.fixture(scope="module")
def omx():
    return load_robot("omx_x")


@pytest.fixture(scope="module")
def samples(omx):
    rng = np.random.default_rng(77)
    q = rng.uniform(omx.lower, omx.upper, (N, omx.n))
    dq = rng.uniform(-omx.velocity_limit, omx.velocity_limit, (N, omx.n))
    tau = rng.uniform(-omx.torque_limit, omx.torque_limit, (N, omx.n))
    return q, dq, tau


def test_padded_chunks_give_the_single_configuration_results_bit_for_bit(omx, samples):
    q, dq, tau = samples
    b, c, g = omx.dynamics_terms(q, dq)
    dg = omx.gravity_jacobian(q)
    ddq = omx.forward_dynamics(q, dq, tau)
    lanes = dynamics.lane_count(N)
    assert N > 2 * lanes and N % lanes != 0     # several chunks, the last one padded
    for i in (0, lanes - 1, lanes, N - 2, N - 1):    # chunk edges and the padded tail
        bi, ci, gi = omx.dynamics_terms(q[i], dq[i])
        assert np.array_equal(bi, b[i]) and np.array_equal(ci, c[i]) and np.array_equal(gi, g[i])
        assert np.array_equal(omx.gravity_jacobian(q[i]), dg[i])
        assert np.array_equal(omx.forward_dynamics(q[i], dq[i], tau[i]), ddq[i])


def test_a_short_batch_equals_the_same_rows_of_a_long_one(omx, samples):
    """A batch of 3 runs one chunk of 8 lanes, the long batch wider chunks: same numbers."""
    q, dq, tau = samples
    assert np.array_equal(omx.forward_dynamics(q[5:8], dq[5:8], tau[5:8]), omx.forward_dynamics(q, dq, tau)[5:8])
    assert np.array_equal(omx.mass_matrix(q[5:8]), omx.mass_matrix(q)[5:8])


def test_held_joints_may_differ_between_lanes_of_one_chunk(omx, samples):
    """Each lane solves its own reduced system B_ff q̈_f = (τ − C q̇ − G)_f; held joints get exactly 0."""
    q, dq, tau = samples
    free = np.random.default_rng(3).random(q.shape) > 0.3
    free[0] = True
    free[1] = [False, True, False, True]
    ddq = omx.forward_dynamics(q, dq, tau, free=free)
    b, c, g = omx.dynamics_terms(q, dq)
    for i in range(N):
        f = free[i]
        assert np.all(ddq[i][~f] == 0.0)
        if f.any():
            rhs = tau[i] - c[i] @ dq[i] - g[i]
            expected = np.linalg.solve(b[i][np.ix_(f, f)], rhs[f])
            assert np.abs(ddq[i][f] - expected).max() <= 1e-9 * max(1.0, np.abs(expected).max())
        assert np.array_equal(omx.forward_dynamics(q[i], dq[i], tau[i], free=f), ddq[i])


def test_population_kernel_for_numba_callers_matches_the_model(omx, samples):
    """forward_dynamics_many with a reusable lane workspace (the GA tuner's population per RK4 stage)."""
    q, dq, tau = samples
    free = np.ones(q.shape, dtype=np.bool_)
    ddq = np.empty_like(q)
    ws = dynamics.make_lane_workspace(omx.n, len(q))
    dynamics.forward_dynamics_many(q, dq, tau, free, *omx._args(), omx.gravity_vector, ddq, ws)
    assert np.array_equal(ddq, omx.forward_dynamics(q, dq, tau))


def test_plant_kernel_contract_fills_ddq_and_b_c_g(omx, samples):
    """RobotModel.forward_dynamics_kernel(): kernel(q, dq, tau, free, *args, ddq, ws, b, c, g), one configuration,
    ws = make_workspace(n); b, c, g receive B, C, G."""
    q, dq, tau = samples
    kernel, args, make_workspace = omx.forward_dynamics_kernel()
    n = omx.n
    ws, b, c, g, ddq = make_workspace(n), np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty(n)
    for i in (0, 9):
        kernel(q[i], dq[i], tau[i], np.ones(n, dtype=np.bool_), *args, ddq, ws, b, c, g)
        bi, ci, gi = omx.dynamics_terms(q[i], dq[i])
        assert np.array_equal(b, bi) and np.array_equal(c, ci) and np.array_equal(g, gi)
        assert np.array_equal(ddq, omx.forward_dynamics(q[i], dq[i], tau[i]))


def test_inline_sin_cos_of_the_lane_kernels_agree_with_libm():
    """The kernels compute sin/cos inline (vectorisable): |error| <= 2.3e-16 against numpy/libm, |q| <= 1e4 rad."""
    x = np.concatenate([np.linspace(-20.0, 20.0, 8001), np.random.default_rng(9).uniform(-1e4, 1e4, 2000),
                        np.pi / 2 * np.arange(-8, 9), [0.0, -0.0, 1e-300]])
    s, c = np.array([dynamics._sin_cos(v) for v in x]).T
    assert np.abs(s - np.sin(x)).max() <= 2.3e-16
    assert np.abs(c - np.cos(x)).max() <= 2.3e-16
