"""DriverCore and PeriodScheduler (omx_sim_driver.driver): the node's logic on plain arrays, no ROS."""
import numpy as np
import pytest

from omx_control.timing import DelayHistogram
from omx_sim_driver.driver import STALE, AnswerLatency, DriverConfig, DriverCore, PeriodScheduler
from omx_sim_driver.servo import ConfigError

NAMES = ["joint1", "joint2", "joint3", "joint4"]


def test_period_scheduler_counts_missed_periods_the_longest_stall_and_jitter():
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
    assert s.due(6 * ms) == 1 and s.due(8 * ms) == 2   # one more missed: 3 in all, at most 2 in a row (one stall)
    assert s.stats()["missed_periods"] == 3 and s.stats()["missed_periods_in_a_row"] == 2
    s.reset_statistics()
    assert s.stats()["missed_periods_in_a_row"] == 0


def test_period_scheduler_stays_on_the_wall_clock_after_a_long_stall():
    """Issue 11: after a 1 s stall the next deadline is the next wall-clock period, not a backlog."""
    s = PeriodScheduler(1_000_000, start_ns=0)
    assert s.due(1_000_000_000 + 300_000) == 1000      # a 1 s stall: 1000 periods elapsed, 999 missed
    assert s.stats()["missed_periods"] == 999 and s.stats()["missed_periods_in_a_row"] == 999
    assert s.next_deadline_ns == 1_001_000_000
    assert s.due(1_001_000_000 + 5_000) == 1


@pytest.mark.parametrize("stall_s", [0.05, 0.3, 1.0])
def test_realtime_state_after_a_stall_is_stamped_with_its_wall_clock_sample_time(stall_s):
    """Issue 11: a stall of stall_s: the next published state is sample k = due (stamp start + k T), at most
    MAX_CATCH_UP_S (20 periods at 1 kHz) integrated with the command in force, the rest skipped and counted."""
    core = realtime_core()
    core.tick(1)
    due = int(round(stall_s * 1000))
    core.tick(due)
    assert core.published_step == core.sample_index == 1 + due
    assert core.published_stamp_ns == 5_000 + (1 + due) * 1_000_000
    assert core.step_index == 1 + min(due, 20)
    assert core.skipped_periods == max(due - 20, 0)
    assert core.driver_status()["skipped_periods"] == core.skipped_periods
    out = core.command("current", NAMES, [0.1] * 4, core.published_stamp_ns)   # its answer is on time
    assert out.answers and out.sample == 1 + due


def test_realtime_catch_up_stops_when_its_wall_clock_budget_is_spent():
    """The node passes a deadline: after the first period, catching up stops once clock() reaches it (here a
    fake clock that advances 0.3 ms per call), so the state goes out on time; the rest are skipped."""
    core = realtime_core()
    now = [0]

    def clock():
        now[0] += 300_000
        return now[0]
    core.tick(300, deadline_ns=1_000_000, clock=clock)
    assert core.step_index == 4 and core.skipped_periods == 296 and core.published_step == 300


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
    assert out.reason is None and not out.answers and out.sample is None
    assert core.stamp_ns == 123


def realtime_core():
    return DriverCore(DriverConfig(mode="realtime", initial_positions=(0.0, -1.0, 1.0, 0.0)), start_ns=5_000)


def test_realtime_answer_integrates_the_next_period_ahead_with_the_same_result():
    """A command stamped with the newest published sample integrates the period after it at once; the tick
    then only publishes. The state equals a tick-time integration of the same command (same ZOH period)."""
    ahead, late = realtime_core(), realtime_core()
    u = [0.3, -0.2, 0.1, 0.05]
    for core in (ahead, late):
        assert core.tick(1) is False and core.published_step == 1
    out = ahead.command("current", NAMES, u, ahead.published_stamp_ns)
    assert out.answers and out.sample == 1
    ahead.integrate_ahead()
    assert ahead.step_index == 2 and ahead.published_step == 1 and ahead.published_stamp_ns == 5_000 + 1_000_000
    assert ahead.tick(1) is True and ahead.step_index == 2 and ahead.published_step == 2   # nothing integrated
    late.command("current", NAMES, u, 0)                                          # unstamped: held from now on
    assert late.tick(1) is False
    assert np.array_equal(ahead.sample()[1], late.sample()[1]) and np.array_equal(ahead.sample()[2], late.sample()[2])
    assert ahead.sample()[0] == late.sample()[0] == 5_000 + 2_000_000


def test_realtime_only_the_first_answer_to_the_newest_sample_integrates_ahead():
    core = realtime_core()
    core.tick(1)
    assert core.command("current", NAMES, [0.1] * 4, core.published_stamp_ns).answers
    core.integrate_ahead()
    again = core.command("current", NAMES, [0.2] * 4, core.start_ns + 1_000_000)  # a second answer: held only
    assert not again.answers and again.sample == 1
    old = core.command("current", NAMES, [0.2] * 4, core.start_ns)                # an older sample
    assert not old.answers and old.sample == 0
    off_grid = core.command("current", NAMES, [0.2] * 4, core.start_ns + 10)      # not a sample time
    assert off_grid.sample is None
    assert core.tick(2) is False and core.step_index == 3                        # a missed tick: one more period


def test_realtime_stamps_follow_the_system_clock_when_it_drifts_from_the_schedule():
    """The stamps are start + k·T on the monotonic schedule (issue 11's sample clock). When the system clock the
    node reads runs ahead of that by more than REANCHOR_NS (1 ms; one CI run saw ~5 ms/s), samples from the next one
    on are stamped from the system clock again (a new epoch, counted); commands answering samples of the earlier
    epoch still decode to their sample; a drift within 1 ms, or a system clock behind, changes nothing (the
    stamps stay increasing)."""
    from omx_sim_driver.driver import REANCHOR_NS
    core = realtime_core()
    core.tick(1)
    assert core.follow_wall_clock(2, 5_000 + 2_000_000 + REANCHOR_NS) is False       # within 1 ms: kept
    assert core.follow_wall_clock(2, 5_000 + 2_000_000 - 50_000_000) is False        # a clock behind: not followed
    core.tick(1)
    assert core.published_stamp_ns == 5_000 + 2_000_000
    drifted = 5_000 + 3_000_000 + 7_500_000                # sample 3 read 7.5 ms later on the system clock
    assert core.follow_wall_clock(3, drifted) is True and core.reanchors == 1
    core.tick(1)
    assert core.published_step == 3 and core.sample()[0] == core.published_stamp_ns == drifted
    core.tick(1)
    assert core.sample()[0] == drifted + 1_000_000                                     # the period grid again
    assert core.command("current", NAMES, [0.1] * 4, 5_000 + 2_000_000).sample == 2    # the old epoch's sample 2
    assert core.command("current", NAMES, [0.1] * 4, drifted).sample == 3
    newest = core.command("current", NAMES, [0.1] * 4, drifted + 1_000_000)
    assert newest.sample == 4 and newest.answers
    assert core.command("current", NAMES, [0.1] * 4, 5_000 + 4_000_000).sample is None   # old grid, new samples
    assert core.driver_status()["stamp_reanchors"] == 1


def test_delay_histogram_percentiles_within_one_bin_of_numpy():
    rng = np.random.default_rng(1)
    delays = (rng.lognormal(np.log(4e5), 0.5, 20_000)).astype(np.int64)          # ~0.4 ms, ns
    h = DelayHistogram()
    for d in delays:
        h.add(int(d))
    for q, got in zip((50, 99, 99.9), h.percentiles_s(50, 99, 99.9)):
        # the rank definition (the smallest delay with at least q % at or below it), to one 2 µs bin
        assert got == pytest.approx(np.percentile(delays, q, method="inverted_cdf") * 1e-9 + 1e-6, abs=1.01e-6)
    assert h.mean_s() == pytest.approx(delays.mean() * 1e-9, rel=1e-12) and h.max_ns == delays.max()
    h.add(10**12)                                                                   # beyond 50 ms: last bin
    assert h.percentiles_s(100)[0] == pytest.approx(1e3) and h.max_ns == 10**12


def test_answer_latency_counts_first_answers_late_ones_and_unanswered_samples():
    lat = AnswerLatency(1_000_000)
    for k in range(100):
        if k % 10:                                      # every 10th sample unanswered
            lat.answered(k, 400_000 if k != 7 else 1_500_000)
    lat.answered(8, 100)                                # a second answer to sample 8: ignored
    stats = lat.stats(published=101)                    # 0..100 published; 100 may still be in flight
    assert stats["answered_samples"] == 90 and stats["late_answers"] == 1
    assert stats["unanswered_fraction"] == pytest.approx(0.10)
    assert stats["answer_latency_p50_s"] == pytest.approx(400e-6, abs=2e-6)
    assert stats["answer_latency_max_s"] == pytest.approx(1.5e-3)
    assert stats["first_answer_latency_s"] == pytest.approx(400e-6)
    lat.reset_statistics(newest_sample=100)
    assert lat.stats(published=1)["answered_samples"] == 0
    assert lat.stats(published=1)["first_answer_latency_s"] == pytest.approx(400e-6)   # since start
    lat.answered(99, 2_000_000)                         # in flight across the reset: a sample published before it
    lat.answered(100, 300_000)                          # the one out at the reset: counted
    stats = lat.stats(published=1)
    assert stats["answered_samples"] == 1 and stats["late_answers"] == 0
    assert stats["answer_latency_max_s"] == pytest.approx(300e-6)


def test_period_scheduler_reset_statistics_keeps_the_schedule():
    s = PeriodScheduler(1_000_000, start_ns=0)
    s.due(3_000_000 + 50_000)                           # two missed
    s.reset_statistics()
    assert s.due(4_000_000 + 10_000) == 1
    stats = s.stats()
    assert stats["missed_periods"] == 0 and stats["ticks"] == 1 and stats["missed_fraction"] == 0.0
    assert stats["jitter_max_s"] == pytest.approx(10e-6)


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


def test_config_driver_yaml_holds_the_built_in_defaults_and_enables_the_bus_watchdog():
    """config/driver.yaml = DriverConfig's defaults, except the Bus Watchdog: on there, 0 (off, the
    XM430's factory default) in the node (issue 11: a dead controller must not leave the current on); 25 = 0.5 s,
    2.5x the controller's stale_timeout."""
    import yaml
    from omx_control.config import config_path
    p = yaml.safe_load(config_path("driver.yaml").read_text())["omx_driver"]["ros__parameters"]
    d = DriverConfig()
    assert (p["rate"], p["mode"], p["command_timeout"], p["substeps"]) == (d.rate_hz, d.mode, d.command_timeout_s,
                                                                            d.substeps)
    assert (p["robot"], p["payload"], p["motor_model"], p["torque_constant"]) == (d.robot, d.payload_kg,
                                                                                   d.motor_model, d.torque_constant)
    assert p["current_limit"] == pytest.approx(d.current_limit_a, abs=1e-5)
    assert (p["friction"], p["quantize"], p["overload_time"], p["servo_config"]) == (
        d.friction, d.quantize, d.overload_time_s, d.servo_config)
    assert p["bus_watchdog"] == 25 and d.bus_watchdog == 0
    from omx_control.ros.scheduling import TIME_SLICE_S
    assert p["time_slice"] == TIME_SLICE_S == 5e-4              # the node's default (issue 11), stated in the file
    assert p["initial_positions"] == [0.0] * 4 and p["joints"] == NAMES


def test_joints_parameter_matches_the_robot_names_by_name_or_renames_in_order():
    shuffled = DriverCore(DriverConfig(mode="lockstep", joints=("joint4", "joint2", "joint3", "joint1")))
    assert shuffled.joints == NAMES                      # same joints: values stay on the right joint
    renamed = DriverCore(DriverConfig(mode="lockstep", joints=("a1", "a2", "a3", "a4")))
    renamed.command("current", ["a4", "a3", "a2", "a1"], [0.4, 0.3, 0.2, 0.1], 0)
    assert renamed.joints == ["a1", "a2", "a3", "a4"]
    assert renamed.servos.goal_current_a == pytest.approx([0.1, 0.2, 0.3, 0.4])


def test_auto_substeps_keep_the_internal_step_at_most_0_5_ms():
    """driver.auto_substeps: RK4 steps <= 0.5 ms; dc_motor in lockstep <= servo.DC_MOTOR_STEP_S = 50 µs (the step
    test_tuner's dc_motor convergence test measures: 5 a 4 kHz period within 3.2e-4 of 80 kHz on L, 1 step 5 % high),
    the tuner's own rule for it; realtime dc_motor keeps the 0.5 ms rule (20 steps cost more than a 1 kHz period)."""
    from omx_control.tuner.rollout import auto_substeps as tuner_auto
    from omx_sim_driver.driver import auto_substeps
    assert [auto_substeps(r) for r in (1000.0, 4000.0, 500.0, 1500.0, 3000.0, 10000.0)] == [2, 1, 4, 2, 1, 1]
    assert lockstep_core(rate_hz=1000.0).plant.substeps == 2
    assert lockstep_core(rate_hz=1000.0, substeps=7).plant.substeps == 7
    rates = (4000.0, 1000.0, 3000.0, 100.0)
    assert [auto_substeps(r, "dc_motor", lockstep=True) for r in rates] == [5, 20, 7, 200]
    assert [auto_substeps(r, "dc_motor", lockstep=True) for r in rates[:3]] == [tuner_auto("dc_motor", r)
                                                                               for r in rates[:3]]
    assert lockstep_core(rate_hz=4000.0, motor_model="dc_motor").plant.substeps == 5
    assert lockstep_core(rate_hz=4000.0, motor_model="dc_motor", substeps=1).plant.substeps == 1
    assert DriverCore(DriverConfig(rate_hz=1000.0, motor_model="dc_motor")).plant.substeps == 2   # realtime
