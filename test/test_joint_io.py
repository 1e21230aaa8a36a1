"""omx_control.joint_io: named joint vectors → arrays in the node's joint order, bad input rejected."""
from __future__ import annotations

import array
import math

import numpy as np
import pytest

from omx_control.errors import ConfigError
from omx_control.joint_io import (
    DUPLICATE, EMPTY, LENGTH, MAGNITUDE, MISSING, NON_FINITE, UNKNOWN, JointInputError, JointOrder,
    order_joint_values, order_optional_values)

JOINTS = ("joint1", "joint2", "joint3", "joint4")


def reason_of(names, values, **kw) -> str:
    with pytest.raises(JointInputError) as info:
        order_joint_values(names, values, JOINTS, **kw)
    return info.value.reason


def test_in_order_names_give_values_unchanged_as_float64():
    out = order_joint_values(list(JOINTS), array.array("d", [0.1, -0.2, 0.3, -0.4]), JOINTS)
    assert out.dtype == np.float64 and out.shape == (4,)
    np.testing.assert_array_equal(out, [0.1, -0.2, 0.3, -0.4])


def test_reordered_names_are_mapped_to_expected_order():
    out = order_joint_values(["joint3", "joint1", "joint4", "joint2"], [3.0, 1.0, 4.0, 2.0], JOINTS)
    np.testing.assert_array_equal(out, [1.0, 2.0, 3.0, 4.0])


def test_reordered_names_twice_use_cached_permutation_and_stay_correct():
    order = JointOrder(JOINTS)
    names = ["joint4", "joint3", "joint2", "joint1"]
    first = order.order(names, [4.0, 3.0, 2.0, 1.0])
    perm = order._last_perm
    second = order.order(list(names), [40.0, 30.0, 20.0, 10.0])
    assert order._last_perm is perm          # no rebuild for the same ordering
    np.testing.assert_array_equal(first, [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(second, [10.0, 20.0, 30.0, 40.0])


def test_fast_path_builds_no_permutation():
    order = JointOrder(JOINTS)
    order.order(list(JOINTS), [1.0, 2.0, 3.0, 4.0])
    order.order(tuple(JOINTS), [1.0, 2.0, 3.0, 4.0])
    assert order._last_perm is None and order._last_names is None


def test_result_is_a_copy_not_a_view_of_the_message_buffer():
    buf = array.array("d", [1.0, 2.0, 3.0, 4.0])
    out = order_joint_values(list(JOINTS), buf, JOINTS)
    buf[0] = 99.0
    assert out[0] == 1.0


def test_empty_message_rejected():
    assert reason_of([], []) == EMPTY


def test_length_mismatch_rejected():
    assert reason_of(list(JOINTS), [1.0, 2.0, 3.0]) == LENGTH


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_and_inf_rejected(bad):
    assert reason_of(list(JOINTS), [0.0, bad, 0.0, 0.0]) == NON_FINITE


def test_nan_rejected_on_reordered_path_and_message_names_the_joint():
    with pytest.raises(JointInputError, match="joint2"):
        order_joint_values(["joint4", "joint3", "joint2", "joint1"], [0.0, 0.0, math.nan, 0.0], JOINTS)


def test_unknown_name_rejected():
    assert reason_of(["joint1", "joint2", "joint3", "joint9"], [0.0] * 4) == UNKNOWN


def test_missing_name_rejected():
    assert reason_of(["joint1", "joint2", "joint4"], [0.0] * 3) == MISSING


def test_duplicate_name_rejected():
    assert reason_of(["joint1", "joint2", "joint2", "joint4"], [0.0] * 4) == DUPLICATE


def test_extra_name_rejected_as_unknown():
    assert reason_of([*JOINTS, "gripper"], [0.0] * 5) == UNKNOWN


def test_absurd_magnitude_rejected_with_scalar_limit():
    assert reason_of(list(JOINTS), [0.0, 0.0, 10.5, 0.0], limit=10.0) == MAGNITUDE


def test_value_at_limit_accepted():
    out = order_joint_values(list(JOINTS), [-10.0, 10.0, 0.0, 0.0], JOINTS, limit=10.0)
    np.testing.assert_array_equal(out, [-10.0, 10.0, 0.0, 0.0])


def test_per_joint_limit_is_in_expected_order_even_when_message_is_reordered():
    limit = [1.0, 2.0, 3.0, 4.0]
    # joint4 = 3.5 <= 4 is fine, joint1 = 1.5 > 1 is not; message order reversed
    with pytest.raises(JointInputError, match="joint1") as info:
        order_joint_values(["joint4", "joint3", "joint2", "joint1"], [3.5, 0.0, 0.0, 1.5], JOINTS, limit=limit)
    assert info.value.reason == MAGNITUDE
    ok = order_joint_values(["joint4", "joint3", "joint2", "joint1"], [3.5, 0.0, 0.0, 0.5], JOINTS, limit=limit)
    np.testing.assert_array_equal(ok, [0.5, 0.0, 0.0, 3.5])


def test_error_message_names_field_and_reason():
    with pytest.raises(JointInputError) as info:
        order_joint_values(list(JOINTS), [0.0, 0.0], JOINTS, field="position")
    assert str(info.value) == "position: length mismatch (4 names, 2 values)"
    assert info.value.field == "position"


def test_optional_empty_field_gives_none_when_names_are_valid():
    assert order_optional_values(list(JOINTS), [], JOINTS, field="velocity") is None


def test_optional_empty_field_still_checks_names():
    with pytest.raises(JointInputError) as info:
        order_optional_values(["joint1", "joint1", "joint3", "joint4"], [], JOINTS, field="velocity")
    assert info.value.reason == DUPLICATE


def test_optional_present_field_is_ordered():
    out = order_optional_values(["joint2", "joint1", "joint3", "joint4"], [2.0, 1.0, 3.0, 4.0], JOINTS)
    np.testing.assert_array_equal(out, [1.0, 2.0, 3.0, 4.0])


def test_bad_expected_list_is_a_config_error():
    with pytest.raises(ConfigError):
        JointOrder([])
    with pytest.raises(ConfigError):
        JointOrder(["joint1", "joint1"])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_and_inf_rejected_as_non_finite_also_when_a_limit_is_given(bad):
    assert reason_of(list(JOINTS), [0.0, 0.0, 0.0, bad], limit=[1.0, 2.0, 3.0, 4.0]) == NON_FINITE


def test_limit_given_as_list_accepts_values_inside():
    out = order_joint_values(list(JOINTS), [0.9, -1.9, 2.9, -3.9], JOINTS, limit=[1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(out, [0.9, -1.9, 2.9, -3.9])


# ------------------------------------------------------------- extra joints (issue 13: ros2_control's broadcaster)
BROADCASTER = ["gripper_left_joint", "joint2", "joint4", "joint1", "joint3"]   # arm joints + gripper, own order


def test_extra_joints_are_ignored_by_name_when_asked_and_named_in_extra():
    """joint_state_broadcaster order with the gripper: the arm joints are picked by name, the gripper is skipped
    (its NaN is not ours to judge) and reported in `extra`, on the first and on the cached permutation."""
    order = JointOrder(JOINTS, ignore_extra=True)
    for _ in range(2):                                         # built, then cached
        out = order.order(BROADCASTER, [math.nan, 2.0, 4.0, 1.0, 3.0], field="position", limit=10.0)
        np.testing.assert_array_equal(out, [1.0, 2.0, 3.0, 4.0])
        assert order.extra == ("gripper_left_joint",)
    order.order(list(JOINTS), [1.0, 2.0, 3.0, 4.0])            # the fast path: nothing skipped
    assert order.extra == ()
    assert order.order_optional(BROADCASTER, [], field="effort") is None


@pytest.mark.parametrize("names, values, reason", [
    (["gripper_left_joint", "joint2", "joint4", "joint1"], [0.0] * 4, MISSING),           # joint3 absent
    (["gripper_left_joint", "joint2", "joint4", "joint1", "joint1"], [0.0] * 5, DUPLICATE),
    (["gripper", "gripper", "joint1", "joint2", "joint3", "joint4"], [0.0] * 6, DUPLICATE),
    (BROADCASTER, [0.0] * 4, LENGTH),
    (BROADCASTER, [0.0, 0.0, math.inf, 0.0, 0.0], NON_FINITE),                              # joint4 is ours
    (BROADCASTER, [0.0, 0.0, 0.0, 0.0, 1e9], MAGNITUDE),                                    # joint3 is ours
])
def test_with_extra_joints_ignored_missing_duplicate_length_and_values_of_our_joints_stay_errors(names, values,
                                                                                                  reason):
    order = JointOrder(JOINTS, ignore_extra=True)
    with pytest.raises(JointInputError) as info:
        order.order(names, values, field="position", limit=10.0)
    assert info.value.reason == reason


def test_extra_joints_are_unknown_names_by_default():
    assert reason_of(BROADCASTER, [0.0] * 5) == UNKNOWN
