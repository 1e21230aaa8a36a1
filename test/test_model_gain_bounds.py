"""Seed 001 §4: the per-joint proportional-gain bound (eq. 23) and Kelly's k_g (eq. 4)."""
import numpy as np
import pytest

from omx_control.model import load_robot
from omx_control.model.gain_bounds import gravity_bounds


@pytest.fixture(scope="module")
def pelican_bounds():
    return gravity_bounds(load_robot("pelican"))


def test_eq23_pelican_bounds_are_12_4143_and_0_9182(pelican_bounds):
    assert pelican_bounds.proportional == pytest.approx([12.4143, 0.9182], abs=1e-4)


def test_eq4_kelly_kg_for_the_pelican(pelican_bounds):
    """n · max|∂g_i/∂q_j| = 2 (11.4961 + 0.4591) = 23.9104 (seed 001 quotes 23.94 from Kelly et al. 2005)."""
    assert pelican_bounds.kelly_kg == pytest.approx(2 * (11.4961 + 0.4591), abs=2e-4)
    assert np.all(pelican_bounds.proportional < pelican_bounds.kelly_kg)   # comment 4: eq. 23 is less conservative


def test_seed001_gains_37_satisfy_eq23_and_not_kelly(pelican_bounds):
    """K_p = K_m R⁻¹ K̄_p = diag(14.1143, 3.2780) N·m/rad (seed 001 §5) exceed eq. 23 but not k_g = 23.94."""
    kp = np.array([14.1143, 3.2780])
    assert np.all(kp > pelican_bounds.proportional)
    assert np.all(kp < pelican_bounds.kelly_kg)


def test_omx_bounds_are_maxima_over_the_joint_limits():
    """OM-X: joint 1 turns about gravity (bound 0); the bound of each joint dominates ∂g_i/∂q_j at any pose."""
    robot = load_robot("omx_x")
    bounds = gravity_bounds(robot)
    assert bounds.proportional[0] == 0.0
    assert np.all(bounds.proportional[1:] > 0.0)
    q = np.random.default_rng(0).uniform(robot.lower, robot.upper, (2000, 4))
    sampled = np.abs(robot.gravity_jacobian(q)).max(axis=0)
    assert np.all(sampled <= bounds.jacobian_max + 1e-12)
    # the refinement finds maxima at least as large as dense sampling, and not absurdly larger
    assert np.all(bounds.jacobian_max <= sampled * 1.05 + 1e-12)
