"""The realtime loop under stress (issue 11): malformed floods, start-ups, dead peers, idle and busy.

Each test starts the loop as a user does (`helpers.loop_harness.RealtimeLoop`): `omx_driver --params-file
config/driver.yaml` (realtime, 1 kHz, bus watchdog 100 ms) and 0.5 s later `omx_controller --params-file
config/controller.yaml`, on this session's ROS domain, and watches it from an outside probe. "busy" adds one
CPU-bound process beside them (the machine has 2 cores). The figures come from the driver's diagnostics
(answered samples, missed periods) and from the states the probe receives (hold deviation, state age).
Repetitions here are few (the failures the issue reports were intermittent); bench/bench_loop_stress.py
repeats each case and prints the worst.
"""
import re

import numpy as np
import pytest

from helpers.loop_harness import GOAL, HOLD, KT, RealtimeLoop, cpu_hog, kill

from omx_control.model import load_robot

ROBOT = load_robot("omx_x")
LOADS = ["idle", "busy"]


@pytest.fixture(params=LOADS)
def load(request, tmp_path):
    """Nothing, or one CPU-bound process beside the loop."""
    if request.param == "idle":
        yield "idle"
        return
    with cpu_hog():
        yield "busy"


def start_loop(tmp_path, **kw):
    loop = RealtimeLoop(tmp_path, **kw)
    try:
        loop.wait_answering()
    except BaseException:
        loop.stop()
        raise
    return loop


def test_flood_of_malformed_messages_on_every_input_keeps_the_loop(tmp_path, load):
    """A flood of malformed messages (test/helpers/flood.py: every kind of the issue and more, 100/s on each of
    joint_states, goal_current, goal_effort, goal, goal_pose, trajectory for 1 s) while the arm holds a pose,
    twice: both nodes stay alive, >= 99 % of the samples published during the flood are answered, the arm
    stays within 1e-3 rad of its hold, the malformed messages are counted as refused, and a valid goal sent
    afterwards is reached within 1e-3 rad in 2 s; SIGINT then stops both with status 0."""
    loop = start_loop(tmp_path)
    try:
        assert loop.reached(HOLD), loop.logs()
        target = HOLD
        for trial in range(2):
            start = {}
            summary = loop.flood(duration=1.0, rate=100.0,
                                 on_start=lambda: (loop.reset_statistics(), start.update(t0=loop.now_ns())))
            t0 = start["t0"]
            t1 = loop.now_ns()
            bus = loop.fresh_bus(t1)
            deviation = loop.hold_deviation(target, t0, t1)
            print(f"{load} trial {trial}: {summary['messages']} malformed messages in {summary['seconds']:.2f} s; "
                  f"answered {bus['answered_samples']}, unanswered {100 * float(bus['unanswered_fraction']):.3f} %, "
                  f"missed periods {bus['missed_periods']}, hold deviation {deviation:.2e} rad")
            assert loop.driver.running and loop.controller.running
            assert summary["messages"] >= 500
            assert float(bus["unanswered_fraction"]) <= 0.01, bus
            assert int(bus["answered_samples"]) >= 0.99 * 1000 * (t1 - t0) * 1e-9 * 0.99
            assert deviation <= 1e-3
            target = GOAL if trial % 2 == 0 else HOLD
            assert loop.reached(target), loop.logs()
        status = loop.loop_status()
        rejected = loop.bus()
        assert int(status["bad_states"]) >= 200 and int(rejected["rejected_commands"]) >= 400
        refused = {k: int(v) for k, v in status.items() if "refused" in k}
        assert sum(refused.values()) >= 100, status              # goals, poses, trajectories (logged 1/s each)
        assert status["gains"] == "configured"
    finally:
        codes = loop.stop()
    assert codes == [0, 0], loop.logs()


@pytest.mark.parametrize("startup", range(2))
def test_startup_driver_first_controller_half_a_second_later(tmp_path, load, startup):
    """Plain start-up (the issue's 9 failures in 33): the first answer reaches the driver within one period of
    its state, the states stay fresh at an outside subscriber (p99 age <= 5 ms over 2 s after "ready"), a goal
    is reached within 1e-3 rad in 2 s, and no false rate warning is logged. 30 in a row: bench."""
    loop = start_loop(tmp_path)
    try:
        t_ready = loop.now_ns()
        assert loop.probe.wait_until(lambda: loop.states and loop.states[-1][1] > t_ready + 2_000_000_000, 20.0)
        ages = loop.state_ages_ms(t_ready, t_ready + 2_000_000_000)
        first = float(loop.bus()["first_answer_latency_s"])
        print(f"{load} start-up {startup}: first answer {1e3 * first:.3f} ms after its state; state age p50 "
              f"{np.median(ages):.3f} ms, p99 {np.percentile(ages, 99):.3f} ms, max {ages.max():.2f} ms")
        assert first <= 1e-3
        assert ages.size > 1500 and np.percentile(ages, 99) <= 5.0
        assert loop.reached(HOLD), loop.logs()
        log = loop.controller.stderr
        assert "UNSTABLE" not in log and "commanding stopped" not in log, log
        assert "PD gains stable at" in log
    finally:
        codes = loop.stop()
    assert codes == [0, 0], loop.logs()


def test_controller_killed_the_bus_watchdog_cuts_the_current_within_its_window(tmp_path):
    """config/driver.yaml: bus_watchdog 5 (100 ms, armed by the first command). Controller SIGKILLed while it
    holds the arm against gravity: the present current (joint_states effort) is cut 100 ms after its last
    command, within one period; the servos report the watchdog tripped."""
    loop = start_loop(tmp_path)
    try:
        assert loop.reached(HOLD), loop.logs()
        _, _, _, effort = loop.window(loop.now_ns() - 100_000_000)
        assert np.abs(effort).max() > 0.05                      # holding against gravity
        t_kill = kill(loop.controller)
        assert loop.probe.wait_until(lambda: loop.states[-1][1] > t_kill + 300_000_000, 10.0)
        _, stamp, _, effort = loop.window(t_kill - 5_000_000)
        off = stamp[np.argmax(np.abs(effort).max(axis=1) == 0.0)]
        assert np.abs(effort[stamp >= off]).max() == 0.0
        print(f"current cut {(off - t_kill) * 1e-6:.1f} ms after the SIGKILL")
        assert 0.095e9 <= off - t_kill <= 0.100e9 + 2_000_000 + 1_000_000   # window + the last command's age
        assert loop.probe.wait_until(lambda: loop.joint("joint2").get("bus_watchdog") == "-1", 5.0)
    finally:
        loop.stop()


def test_driver_killed_the_controller_stops_and_resumes_bumplessly_with_a_new_driver(tmp_path):
    """Driver SIGKILLed: the controller stops commanding within stale_timeout (0.2 s, its 10 Hz check) and
    says so; a new driver (the arm at its initial q = 0) is answered at once, and bumplessly: the controller
    holds the measured position (u = G(q)), it does not chase the goal it had — the new arm stays within
    1e-3 rad of q = 0."""
    loop = start_loop(tmp_path)
    try:
        assert loop.reached(HOLD), loop.logs()
        kill(loop.driver)
        loop.driver.wait(5.0)
        assert loop.controller.wait_for_output("commanding stopped", 0.2 + 0.3, stream="stderr"), loop.logs()
        assert re.search(r"no joint_states for 0\.[23]\d* s", loop.controller.stderr), loop.controller.stderr
        t_new = loop.now_ns()
        loop.start_driver()
        assert loop.controller.wait_for_output("holding the measured position", 60.0, stream="stderr"), loop.logs()
        assert loop.probe.wait_until(lambda: loop.states and loop.states[-1][1] > t_new + 1_000_000_000, 60.0)
        _, stamp, q, effort = loop.window(t_new)
        answered = np.abs(effort).max(axis=1) > 0.0
        first = int(np.argmax(answered))
        settled = stamp >= stamp[first] + 500_000_000
        print(f"new driver: drift from q = 0 {np.abs(q).max():.2e} rad; first command {effort[first]} N·m")
        assert np.abs(q).max() < 1e-3
        assert effort[first] == pytest.approx(ROBOT.gravity(q[first]), abs=2e-3)   # u = G(q) − Kd dq, dq ~ 0
        assert np.abs(effort[settled] - ROBOT.gravity(np.zeros(4))).max() < 1e-2
    finally:
        codes = loop.stop()
    assert codes[0] == 0


def test_driver_stall_stamps_return_to_the_wall_clock_and_the_loop_recovers(tmp_path):
    """The start-up failure mode itself: the driver stopped for 0.3 s (SIGSTOP) while the controller holds the
    arm. Within 10 ms of resuming the states are <= 5 ms old again, the controller resumes commanding (it
    holds the position measured then), and a goal is reached. (Before the fix the stamps stayed ~250 ms
    behind for good and the controller never commanded again.)"""
    import signal
    import time
    loop = start_loop(tmp_path)
    try:
        assert loop.reached(HOLD), loop.logs()
        loop.driver.send_signal(signal.SIGSTOP)
        time.sleep(0.3)
        resumed = loop.now_ns()
        loop.driver.send_signal(signal.SIGCONT)
        assert loop.probe.wait_until(lambda: loop.states[-1][0] > resumed + 500_000_000, 10.0)
        arrival, stamp, _, effort = loop.window(resumed - 5_000_000)
        after = arrival >= resumed
        age_ms, since_ms = (arrival - stamp)[after] * 1e-6, (arrival[after] - resumed) * 1e-6
        assert since_ms[np.argmax(age_ms <= 5.0)] <= 10.0 and (age_ms <= 5.0).any()
        assert np.percentile(age_ms[since_ms > 10.0], 99) <= 5.0
        assert loop.reached(GOAL), loop.logs()
    finally:
        codes = loop.stop()
    assert codes == [0, 0], loop.logs()
