"""DriverCore and PeriodScheduler (omx_sim_driver.driver): the node's logic on plain arrays, no ROS."""
import numpy as np
import pytest

from omx_sim_driver.driver import STALE, DriverConfig, DriverCore, PeriodScheduler
from omx_sim_driver.servo import ConfigError

NAMES = ["joint1", "joint2", "joint3", "joint4"]


def test_period_scheduler_counts_missed_periods_and_jitter():
    ms = 1_000_000
    s = PeriodScheduler(ms, start_ns=0)
    assert s.due(int(0.5 * ms)) == 0                   # early wake-up: nothing due
    assert s.due(1 * ms + 20_000) == 1                 # 20 us late
    assert s.due(2 * ms + 10_000) == 1
    assert s.due(5 * ms + 30_000) == 3                 # periods 3 and 4 missed
    stats = s.stats()
    assert stats["missed_periods"] == 2 and stats["ticks"] == 3
    assert stats["missed_fraction"] == pytest.approx(2 / 5)
    assert stats["jitter_max_s"] == pytest.approx(30e-6)
    assert stats["jitter_mean_s"] == pytest.approx(20e-6)


def test_period_scheduler_caps_catch_up_after_a_long_stall():
    s = PeriodScheduler(1_000_000, start_ns=0, max_catch_up=10)
    assert s.due(1_000_000_000) == 10                  # a 1 s stall: 10 periods run, the rest dropped
    assert s.stats()["dropped_periods"] == 990
    assert s.due(1_001_000_000) == 1


def lockstep_core(**kw):
    return DriverCore(DriverConfig(mode="lockstep", **kw))


def test_lockstep_command_must_answer_the_pending_stamp():
    core = lockstep_core(rate_hz=1000.0)
    assert core.stamp_ns == 0
    out = core.command("current", NAMES, [0.1, 0, 0, 0], core.stamp_ns)
    assert out.answers and out.reason is None
    core.advance()
    assert core.stamp_ns == 1_000_000
    out = core.command("current", NAMES, [0.5, 0, 0, 0], 0)      # answers the earlier sample
    assert not out.answers and out.reason == STALE
    assert core.servos.goal_current_a[0] == pytest.approx(0.1)    # the last valid command stays
    assert core.rejections[STALE] == 1


def test_lockstep_timeout_advances_only_after_a_first_valid_command():
    core = lockstep_core()
    assert core.on_timeout() is False and core.step_index == 0
    core.command("effort", NAMES, [0.0, 0.0, 0.0, 0.0], 0)
    core.advance()
    assert core.on_timeout() is True and core.step_index == 2 and core.timeouts == 1


def test_goal_effort_is_divided_by_the_torque_constant():
    core = lockstep_core(torque_constant=2.0)
    core.command("effort", NAMES, [1.0, -0.5, 0.0, 0.2], 0)
    assert core.servos.goal_current_a == pytest.approx([0.5, -0.25, 0.0, 0.1])


def test_commands_in_another_joint_order_are_reordered():
    core = lockstep_core()
    core.command("current", ["joint4", "joint3", "joint2", "joint1"], [0.4, 0.3, 0.2, 0.1], 0)
    assert core.servos.goal_current_a == pytest.approx([0.1, 0.2, 0.3, 0.4])


def test_realtime_commands_ignore_the_stamp():
    core = DriverCore(DriverConfig(mode="realtime"), start_ns=123)
    out = core.command("current", NAMES, [0.1, 0, 0, 0], 0)
    assert out.reason is None and not out.answers
    assert core.stamp_ns == 123


@pytest.mark.parametrize("kw, message", [
    ({"mode": "fast"}, "mode"),
    ({"rate_hz": 0.0}, "rate"),
    ({"command_timeout_s": -1.0}, "command_timeout"),
    ({"joints": ("a", "b")}, "joints has 2 names"),
    ({"joints": ("a", "a", "b", "c")}, "duplicates"),
    ({"initial_positions": (0.0,)}, "initial_positions"),
    ({"initial_positions": (0.0, 3.0, 0.0, 0.0)}, "outside the joint limits"),
    ({"robot": "nope"}, "unknown robot"),
    ({"motor_model": "stepper"}, "motor_model"),
    ({"current_limit_a": 5.0}, "register maximum"),
    ({"bus_watchdog": 128}, "bus_watchdog"),
    ({"servo_config": "no_such_servo"}, "unknown servo config"),
    ({"payload_kg": -1.0}, "payload"),
])
def test_bad_driver_configuration_raises_config_error(kw, message):
    with pytest.raises(ConfigError, match=message):
        DriverCore(DriverConfig(**kw))


def test_servo_status_reports_si_and_raw_units():
    core = lockstep_core()
    core.command("current", NAMES, [1.0, 0, 0, 0], 0)
    core.advance()
    status = core.servo_status()[0]
    assert status["goal_current_raw"] == 372 and status["present_current_raw"] == 372
    assert status["goal_current_a"] == pytest.approx(1.0)
    assert status["torque_enable"] is True and status["bus_watchdog"] == 0 and status["hardware_errors"] == []


def test_config_driver_yaml_holds_the_built_in_defaults():
    import yaml
    from omx_control.config import config_path
    p = yaml.safe_load(config_path("driver.yaml").read_text())["omx_driver"]["ros__parameters"]
    d = DriverConfig()
    assert (p["rate"], p["mode"], p["command_timeout"], p["substeps"]) == (d.rate_hz, d.mode, d.command_timeout_s,
                                                                            d.substeps)
    assert (p["robot"], p["payload"], p["motor_model"], p["torque_constant"]) == (d.robot, d.payload_kg,
                                                                                   d.motor_model, d.torque_constant)
    assert p["current_limit"] == pytest.approx(d.current_limit_a, abs=1e-5)
    assert (p["bus_watchdog"], p["friction"], p["quantize"], p["overload_time"], p["servo_config"]) == (
        d.bus_watchdog, d.friction, d.quantize, d.overload_time_s, d.servo_config)
    assert p["initial_positions"] == [0.0] * 4 and p["joints"] == NAMES


def test_joints_parameter_matches_the_robot_names_by_name_or_renames_in_order():
    shuffled = DriverCore(DriverConfig(mode="lockstep", joints=("joint4", "joint2", "joint3", "joint1")))
    assert shuffled.joints == NAMES                      # same joints: values stay on the right joint
    renamed = DriverCore(DriverConfig(mode="lockstep", joints=("a1", "a2", "a3", "a4")))
    renamed.command("current", ["a4", "a3", "a2", "a1"], [0.4, 0.3, 0.2, 0.1], 0)
    assert renamed.joints == ["a1", "a2", "a3", "a4"]
    assert renamed.servos.goal_current_a == pytest.approx([0.1, 0.2, 0.3, 0.4])


def test_auto_substeps_keep_the_internal_step_at_most_0_25_ms():
    from omx_sim_driver.driver import auto_substeps
    assert [auto_substeps(r) for r in (1000.0, 4000.0, 500.0, 3000.0, 10000.0)] == [4, 1, 8, 2, 1]
    assert lockstep_core(rate_hz=1000.0).plant.substeps == 4
    assert lockstep_core(rate_hz=1000.0, substeps=7).plant.substeps == 7
