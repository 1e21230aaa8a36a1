"""The controller node over DDS with a probe node standing in for the driver (issue 4).

The probe publishes joint_states with chosen stamps and collects goal_current / goal_effort /
reference, so each behaviour (stamp matching, bumpless start, refusals, stale states, bad input)
is checked sample by sample. The closed-loop behaviours with the simulated driver are in
test_controller_driver.py.
"""
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, Probe, Proc, set_parameters_request
from helpers.service import call_service
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from omx_control.model import load_robot
from omx_control.ros.runtime import (LATCHED_QOS, SENSOR_QOS, joint_state,
                                       stamp_to_ns)

ROBOT = load_robot("omx_x")
NAMES = list(ROBOT.joint_names)
BIN = Path(sys.executable).parent
KT = 1.78
GAINS = REPO / "config" / "gains"


def start(tmp_path, tag, executable, *args):
    """A process started like conftest's `launch` (its Proc), for module-scoped fixtures."""
    import os
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return Proc([str(BIN / executable), *map(str, args)], tmp_path, env, tag)


def wait_for_log(proc, text, timeout=10.0):
    """True once `text` is in the process's log (rclpy logs go to stderr)."""
    return proc.wait_for_output(text, timeout, stream="stderr")


class ControllerProbe(Probe):
    """conftest's Probe plus what these tests need: a fake driver publishing joint_states with
    chosen stamps, goal publishers, the controller's outputs collected, parameter sets."""

    def __init__(self, namespace=""):
        super().__init__("controller_probe")
        node = self.node
        ns = namespace.rstrip("/")
        self.states = node.create_publisher(JointState, f"{ns}/joint_states", SENSOR_QOS)
        self.goal = node.create_publisher(JointState, f"{ns}/goal", LATCHED_QOS)
        self.goal_pose = node.create_publisher(PoseStamped, f"{ns}/goal_pose", LATCHED_QOS)
        self.trajectory = node.create_publisher(JointTrajectory, f"{ns}/trajectory", LATCHED_QOS)
        self.received = {topic: self.collect(f"{ns}/{topic}", JointState, 1000)
                         for topic in ("goal_current", "goal_effort", "reference")}
        self.set_client = node.create_client(SetParameters, f"{ns}/pdgc_controller/set_parameters")
        self.diagnostics = self.collect(f"{ns}/diagnostics", DiagnosticArray, 100)

    def spin(self, seconds):
        import time
        time.sleep(seconds)

    def clear(self):
        for store in self.received.values():
            store.clear()

    def now_ns(self):
        return self.node.get_clock().now().nanoseconds

    def publish_state(self, q, dq=None, stamp_ns=None, names=NAMES):
        stamp_ns = self.now_ns() if stamp_ns is None else stamp_ns
        dq = np.zeros(len(q)) if dq is None else dq
        self.states.publish(joint_state(names, int(stamp_ns), position=q, velocity=dq))
        return int(stamp_ns)

    def exchange(self, q, dq=None, stamp_ns=None, topic="goal_current", timeout=2.0):
        """Publish one state; return the command answering its stamp (None if none came) once
        its `reference` message has arrived too (see `reference_for`)."""
        stamp = self.publish_state(q, dq, stamp_ns)
        self.wait_until(lambda: self.answer(topic, stamp) is not None
                        and self.answer("reference", stamp) is not None, timeout)
        return self.answer(topic, stamp)

    def answer(self, topic, stamp):
        for msg in list(self.received[topic]):
            if stamp_to_ns(msg.header.stamp) == stamp:
                return msg
        return None

    def reference_for(self, msg):
        return self.answer("reference", stamp_to_ns(msg.header.stamp))

    def set_parameters(self, **values):
        """Set parameters on the controller; returns the list of SetParametersResult."""
        assert self.set_client.wait_for_service(timeout_sec=10.0)
        return call_service(self.set_client, set_parameters_request(**values), self.wait_until).results


@pytest.fixture(scope="module")
def probe():
    p = ControllerProbe()
    yield p
    p.close()


@pytest.fixture(scope="module")
def controller(tmp_path_factory, probe):
    """One controller (pdgc, ISE gains, current output) for the probe tests; stale_timeout 30 s so
    the pauses between tests do not count as stale states (the stale test lowers it); fallback_gains off:
    the probe's states come now and then, a "rate" of a few Hz at which the controller would rightly switch
    gains (the fallback tests switch it on)."""
    proc = start(tmp_path_factory.mktemp("controller"), "controller", "omx_controller",
                 "--ros-args", "--params-file", GAINS / "paper_ise.yaml",
                 "-p", "stale_timeout:=30.0", "-p", "fallback_gains:=false")
    assert wait_for_log(proc, "ready", 30.0), proc.stderr
    for publisher in (probe.states, probe.goal, probe.goal_pose, probe.trajectory):
        assert probe.wait_for_subscribers(publisher, timeout=20.0)
    # first state: the controller's clock epoch and hold position (repeated until answered: the controller
    # reads joint_states best effort, and a state sent before its reader matched this writer is lost)
    assert probe.retry_until(lambda: probe.publish_state(np.zeros(4)),
                             lambda: len(probe.received["goal_current"]) > 0, 20.0), proc.stderr
    yield proc
    assert proc.stop() == 0, proc.stderr


def test_each_state_is_answered_once_with_its_stamp_or_skipped_for_a_newer_one(probe, controller):
    """DESIGN §4 with issue 11: one goal_current and one reference per answered joint_states sample,
    header.stamp copied; a sample that found a newer one waiting is not answered (an obsolete state: answering
    it would only delay the loop) and counted in the controller's diagnostics; the newest is always answered."""
    probe.spin(0.1)
    base = probe.now_ns()
    assert probe.exchange(np.zeros(4), stamp_ns=base) is not None
    probe.spin(1.3)                     # counted (10 Hz housekeeping), then published (1 Hz diagnostics)
    probe.clear()
    before = loop_values(probe, lambda v: True)
    stamps = [base + k * 250_000 for k in range(1, 41)]
    for stamp in stamps:
        probe.publish_state(np.zeros(4), stamp_ns=stamp)
        probe.spin(0.002)
    assert probe.wait_until(lambda: probe.answer("goal_current", stamps[-1]) is not None
                            and probe.answer("reference", stamps[-1]) is not None, 5.0)
    probe.spin(0.1)
    answered = [stamp_to_ns(m.header.stamp) for m in probe.received["goal_current"]]
    assert answered == sorted(set(answered)) and set(answered) <= set(stamps)   # once each, in order
    assert len(answered) >= 20                                # 2 ms apart: most find no newer one waiting
    refs = [stamp_to_ns(m.header.stamp) for m in probe.received["reference"]]
    assert refs == answered
    assert list(probe.received["goal_current"][0].name) == NAMES
    after = loop_values(probe, lambda v: int(v["unanswered_samples"]) - int(before["unanswered_samples"])
                        >= len(stamps) - len(answered) and int(v["answered_states"]) >= int(before["answered_states"])
                        + len(answered))
    assert int(after["answered_states"]) - int(before["answered_states"]) == len(answered)
    # the ones not answered: passed over (skipped_states) or replaced in the keep-last-1 queue; both are gaps
    # between answered stamps
    assert int(after["unanswered_samples"]) - int(before["unanswered_samples"]) == len(stamps) - len(answered)


def latest_loop_values(probe):
    """The controller's latest diagnostics status "pdgc_controller: loop" as {key: value} (None before one)."""
    for array in reversed(list(probe.diagnostics)):
        for status in array.status:
            if status.name.endswith(": loop"):
                return {kv.key: kv.value for kv in status.values} | {"_message": status.message}
    return None


def loop_values(probe, condition, timeout=5.0):
    """`latest_loop_values` once `condition` holds for it (it is published at 1 Hz)."""
    def latest():
        return latest_loop_values(probe)
    assert probe.wait_until(lambda: latest() is not None and condition(latest()), timeout), latest()
    return latest()


def test_before_any_goal_the_first_measured_position_is_held(probe, controller):
    """Bumpless start: θd = first measured θ (here 0), so pdgc commands u = G(θ) at rest."""
    msg = probe.exchange(np.zeros(4))
    assert np.array(msg.effort) * KT == pytest.approx(ROBOT.gravity(np.zeros(4)), abs=1e-9)
    ref = probe.reference_for(msg)
    assert np.array(ref.position) == pytest.approx(np.zeros(4), abs=1e-12)
    assert np.array(ref.effort) == pytest.approx(np.array(msg.effort) * KT, abs=1e-9)


def test_current_command_is_torque_over_torque_constant_and_saturated(probe, controller):
    """goal_current = u / k_t (A); u after saturation at ±4 N·m (reference.effort)."""
    msg = probe.exchange(np.array([0.5, -0.5, 0.5, -0.5]))  # far from the held 0: saturates
    ref = probe.reference_for(msg)
    u = np.array(ref.effort)
    assert np.abs(u).max() == pytest.approx(4.0)
    assert np.array(msg.effort) == pytest.approx(u / KT, abs=1e-12)
    kp = np.array([27.2611, 27.9522, 19.1607, 21.2494])
    q = np.array([0.5, -0.5, 0.5, -0.5])
    expected = np.clip(ROBOT.gravity(q) + kp * (0.0 - q), -4, 4)
    assert u == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("names, position, reason", [
    (NAMES, [0.0, math.nan, 0.0, 0.0], "NaN"),
    (NAMES[:3], [0.0, 0.0, 0.0], "missing joint"),
    (["joint1", "joint2", "joint3", "jointX"], [0.0] * 4, "missing joint"),   # jointX ignored, joint4 absent
    (NAMES, [0.0, 0.0, 0.0], "length mismatch"),
])
def test_bad_joint_states_are_skipped_and_reported(probe, controller, names, position, reason):
    """NaN, missing/unknown names, wrong lengths: no command, a throttled warning, no crash."""
    probe.clear()
    stamp = probe.now_ns()
    probe.states.publish(joint_state(names, stamp, position=position, velocity=[0.0] * len(position)))
    # the refusal is the positive event that proves the controller read this state (a dead node logs nothing)
    assert wait_for_log(controller, f"bad joint_states skipped ({reason}", timeout=3.0), controller.stderr
    assert not [m for m in probe.received["goal_current"] if stamp_to_ns(m.header.stamp) == stamp]
    assert probe.exchange(np.zeros(4)) is not None  # still alive and answering


def test_unreadable_joint_states_bytes_are_skipped_and_reported(probe, controller):
    """joint_states is read as bytes (omx_control.ros.wire): bytes no JointState reader accepts are a bad
    sample like any other (counted, warned, no crash)."""
    probe.clear()
    probe.states.publish(b"\x00\x01\x00\x00" + b"\xff" * 40)         # counts 0xffffffff: no JointState
    assert wait_for_log(controller, "bad joint_states skipped (unreadable bytes)", timeout=3.0), controller.stderr
    assert probe.exchange(np.zeros(4)) is not None  # still alive and answering


def test_goal_outside_joint_limits_is_refused_and_the_hold_stays(probe, controller):
    probe.goal.publish(joint_state(NAMES, probe.now_ns(), position=[0.0, 0.0, 1.6, 0.0]))
    assert wait_for_log(controller, "goal refused: goal puts joint3 at 1.6000 rad, outside its limits",
                               timeout=5.0), controller.stderr
    msg = probe.exchange(np.zeros(4))
    assert np.array(msg.effort) * KT == pytest.approx(ROBOT.gravity(np.zeros(4)), abs=1e-9)


def test_unreachable_goal_pose_is_refused(probe, controller):
    pose = PoseStamped()
    pose.header.frame_id = "world"
    pose.pose.position.x, pose.pose.position.z = 0.6, 0.1
    probe.goal_pose.publish(pose)
    assert wait_for_log(controller, "goal_pose refused: target out of reach", timeout=5.0), \
        controller.stderr
    wrong_frame = PoseStamped()
    wrong_frame.header.frame_id = "camera"
    wrong_frame.pose.position.x = 0.2
    probe.goal_pose.publish(wrong_frame)
    assert wait_for_log(controller, "goal_pose refused: frame 'camera': expected 'world'", timeout=5.0)
    msg = probe.exchange(np.zeros(4))
    assert np.array(msg.effort) * KT == pytest.approx(ROBOT.gravity(np.zeros(4)), abs=1e-9)


def test_trajectory_with_bad_timing_or_names_is_refused(probe, controller):
    traj = JointTrajectory()
    traj.joint_names = NAMES
    for t in (1.0, 0.5):
        point = JointTrajectoryPoint()
        point.positions = [0.1] * 4
        point.time_from_start.sec, point.time_from_start.nanosec = int(t), int((t % 1) * 1e9)
        traj.points.append(point)
    probe.trajectory.publish(traj)
    assert wait_for_log(controller, "refused: trajectory time_from_start must increase strictly",
                               timeout=5.0), controller.stderr
    traj.joint_names = ["a", "b", "c", "d"]
    probe.trajectory.publish(traj)
    assert wait_for_log(controller, "trajectory refused: positions: missing joint name", timeout=5.0), \
        controller.stderr
    traj.joint_names = NAMES
    traj.points = traj.points[:1]
    traj.header.stamp.sec = 1000  # far from the samples' clock (wall time here)
    probe.trajectory.publish(traj)
    assert wait_for_log(controller, "stamp 0 starts the trajectory on arrival", timeout=5.0), \
        controller.stderr


@pytest.mark.parametrize("values, reason", [
    (dict(kp=[1.0, 2.0, 3.0]), "kp has 3 values: expected 4"),
    (dict(kd=[1.0, -2.0, 3.0, 4.0]), "kd = [1.0, -2.0, 3.0, 4.0]: expected every gain finite and > 0"),
    (dict(control_law="pid"), "control_law 'pid': expected one of pdgc"),
    (dict(command_interface="voltage"), "command_interface 'voltage': expected current or effort"),
    (dict(goal_duration=-1.0), "goal_duration"),
])
def test_bad_parameter_sets_are_refused_with_the_reason(probe, controller, values, reason):
    results = probe.set_parameters(**values)
    assert not results[0].successful
    assert reason in results[0].reason


def test_gain_change_is_accepted_and_used_at_once(probe, controller):
    kp = [10.0, 11.0, 12.0, 13.0]
    results = probe.set_parameters(kp=kp)
    assert results[0].successful, results[0].reason
    q = np.array([0.01, -0.01, 0.01, -0.01])
    msg = probe.exchange(q)
    expected = ROBOT.gravity(q) + np.array(kp) * (0.0 - q)
    assert np.array(msg.effort) * KT == pytest.approx(expected, abs=1e-9)
    probe.set_parameters(kp=[27.2611, 27.9522, 19.1607, 21.2494])


def test_pd_desired_gravity_below_the_seed001_bound_warns_with_the_bound(probe, controller):
    """Seed 001 eq. 23: Kp_i > Σ_j max|∂g_i/∂q_j| (joint2 bound 1.57 N·m/rad on the OM-X)."""
    results = probe.set_parameters(control_law="pd_desired_gravity", kp=[1.0, 1.0, 1.0, 1.0])
    assert results[0].successful
    assert wait_for_log(controller, "below the seed 001 eq. 23 bound", timeout=5.0)
    assert "joint2 kp 1 <= 1.5737" in controller.stderr
    probe.set_parameters(control_law="pdgc", kp=[27.2611, 27.9522, 19.1607, 21.2494])


def test_stale_states_stop_commands_and_fresh_ones_resume_bumplessly(probe, controller):
    """A state stamped 1 s ago (> stale_timeout 0.3 s) is not answered; the first fresh state,
    0.4 s of sample time later, holds its own measured position: u = G(θ), no jump towards the
    old goal."""
    assert probe.set_parameters(stale_timeout=0.3)[0].successful
    probe.goal.publish(joint_state(NAMES, probe.now_ns(), position=[0.2, 0.2, 0.2, 0.2]))
    assert wait_for_log(controller, "goal [0.2 0.2 0.2 0.2] accepted", timeout=5.0)
    old = probe.exchange(np.zeros(4), stamp_ns=probe.now_ns() - 1_000_000_000, timeout=0.5)
    assert old is None
    assert wait_for_log(controller, "commanding stopped", timeout=3.0)
    probe.spin(0.4)  # the arm would have run 0.4 s (> stale_timeout) without our commands
    q_back = np.array([0.05, -0.1, 0.1, 0.0])
    msg = probe.exchange(q_back)
    assert msg is not None
    assert np.array(msg.effort) * KT == pytest.approx(ROBOT.gravity(q_back), abs=1e-9)
    assert wait_for_log(controller, "fresh joint_states again", timeout=3.0)
    # silence longer than stale_timeout is detected by the timer, and resume holds again
    assert probe.wait_until(lambda: controller.stderr.count("commanding stopped") >= 2, 3.0), controller.stderr
    msg = probe.exchange(np.zeros(4))
    assert np.array(msg.effort) * KT == pytest.approx(ROBOT.gravity(np.zeros(4)), abs=1e-9)
    assert probe.set_parameters(stale_timeout=30.0)[0].successful


def publish_states_at(probe, first_stamp, step_ns, count, q=np.zeros(4), effort_of=None):
    """`count` joint_states stamped first_stamp + k step_ns (sample time), ~1 ms apart in wall time; effort_of(k)
    -> the effort field (N·m) of state k (None: empty). Returns the next stamp."""
    import time as _time
    for k in range(count):
        stamp = first_stamp + k * step_ns
        effort = None if effort_of is None else effort_of(k)
        probe.states.publish(joint_state(NAMES, int(stamp), position=q, velocity=np.zeros(4),
                                         effort=() if effort is None else effort))
        _time.sleep(0.001)
    return first_stamp + count * step_ns


def test_too_low_an_answered_rate_switches_to_fallback_gains_and_back(probe, controller):
    """Issue 11, the controller acts: seed 000's ISE gains (this module's) are unstable sampled at 500 Hz
    (stability.check_sample_rate). Samples 2 ms apart in sample time -> within ~0.3 s the controller switches
    to stability.fallback_gains for the measured rate (logged once, diagnostics "fallback") and commands with
    them; samples 0.25 ms apart again (4 kHz, where the ISE gains are stable) -> back to the configured gains."""
    import re

    from omx_control import stability
    kp, kd = np.array([27.2611, 27.9522, 19.1607, 21.2494]), np.array([1.1672, 1.0416, 1.2212, 0.4937])
    stamp = publish_states_at(probe, probe.now_ns(), 250_000, 600)           # 4 kHz: the ISE gains are fine
    assert probe.set_parameters(fallback_gains=True)[0].successful
    stamp = publish_states_at(probe, stamp, 250_000, 300)
    assert "switched to fallback gains" not in controller.stderr
    stamp = publish_states_at(probe, stamp, 2_000_000, 700)
    assert wait_for_log(controller, "switched to fallback gains", timeout=5.0), controller.stderr[-3000:]
    rate = float(re.findall(r"UNSTABLE at (\d+) Hz", controller.stderr)[-1])
    assert 200 <= rate <= 550                                 # 500 Hz, or 250 if every other one was lost
    kp_f, kd_f = stability.fallback_gains(kp, kd, rate, stability.workspace_inertia_bounds(ROBOT)[0])
    status = loop_values(probe, lambda v: v["gains"] == "fallback"
                         and np.allclose(eval(v["kp"]), kp_f, rtol=0.02))
    assert np.array(eval(status["kp"])) == pytest.approx(kp_f, rel=0.02)
    assert np.array(eval(status["kd"])) == pytest.approx(kd_f, rel=0.02)
    assert np.all(kd_f < kd)
    q = np.array([0.01, -0.02, 0.015, -0.01])
    msg = probe.exchange(q, stamp_ns=stamp)
    ref = probe.reference_for(msg)
    used_kp = np.array(eval(status["kp"]))              # dq = 0: kd does not enter
    expected = np.clip(ROBOT.gravity(q) + used_kp * (np.array(ref.position) - q), -4, 4)
    assert np.array(msg.effort) * KT == pytest.approx(expected, abs=1e-5)
    assert controller.stderr.count("switched to fallback gains") == 1
    publish_states_at(probe, stamp + 2_000_000, 250_000, 1500)
    assert wait_for_log(controller, "back to the configured gains", timeout=5.0), controller.stderr[-3000:]
    assert loop_values(probe, lambda v: v["gains"] == "configured")["kp"] == str(kp.tolist())
    assert probe.set_parameters(fallback_gains=False)[0].successful


def test_commands_acting_late_switch_to_fallback_gains(probe, controller):
    """Issue 11: how late the commands act is measured from the states' effort (the torque in force: the driver
    reports k_t × present current). States 0.25 ms apart (4 kHz: the ISE gains are stable there without delay)
    whose effort is the command that answered the state 3 samples earlier (commands 2 periods late) -> the
    diagnostics show command_delay_periods 2 and the controller switches to fallback gains (unstable at 4 kHz
    with 2 periods of delay); effort = the previous answer (no delay) -> back."""
    answers = {}
    stamp = publish_states_at(probe, probe.now_ns(), 250_000, 600)           # 4 kHz, no delay: configured
    assert probe.set_parameters(fallback_gains=True)[0].successful

    def run(lag, count):
        nonlocal stamp
        for k in range(count):
            # each exchange waits for its answer (ms on a loaded host) while the stamps advance 0.25 ms: keep the
            # sample clock within 1 s of the wall clock (a rare jump is one outlier of the median step), else the
            # states end up older than stale_timeout and are no longer answered
            if probe.now_ns() - stamp > 1_000_000_000:
                stamp = probe.now_ns()
            previous = answers.get(stamp - lag * 250_000)
            q = 1e-4 * np.array([np.sin(k), np.cos(k), np.sin(2 * k), np.cos(3 * k)])   # distinct commands
            msg = probe.exchange(q, stamp_ns=stamp) if previous is None else None
            if previous is not None:
                probe.states.publish(joint_state(NAMES, stamp, position=q, velocity=np.zeros(4), effort=previous))
                probe.wait_until(lambda: probe.answer("goal_current", stamp) is not None, 2.0)
                msg = probe.answer("goal_current", stamp)
            if msg is not None:
                answers[stamp] = np.array(msg.effort) * KT
            stamp += 250_000
    run(3, 400)
    assert wait_for_log(controller, "2.00 periods late", timeout=5.0), controller.stderr[-3000:]
    status = loop_values(probe, lambda v: v["command_delay_periods"] == "2")
    assert "switched to fallback gains" in controller.stderr.split("back to the configured gains")[-1]
    assert float(eval(status["kd"])[3]) < 0.4937
    def back(v):
        return v["gains"] == "configured" and v["command_delay_periods"] == "0"
    for _ in range(10):                                   # 1 s of faster timing (BETTER_CHECKS), then diagnostics
        run(1, 300)
        latest = latest_loop_values(probe)
        if latest is not None and back(latest):
            break
    assert loop_values(probe, back, timeout=10.0)
    assert probe.set_parameters(fallback_gains=False)[0].successful


def test_realtime_priority_is_applied_to_every_thread_once_ready_and_0_is_normal_scheduling(launch):
    """realtime_priority (runtime.set_realtime_priority): 20 → once ready every thread of the controller (executor
    and DDS threads) runs SCHED_FIFO at 20 where the machine grants it (asked in a child first) and diagnostics say
    so; refused, it warns why and runs at normal scheduling. The default (config/controller.yaml) is 0: every
    thread at normal scheduling."""
    from conftest import fifo_allowed, thread_policies
    fifo = launch("omx_controller", "--ros-args", "-r", "__ns:=/fifo", "-p", "realtime_priority:=20")
    plain = launch("omx_controller", "--ros-args", "-r", "__ns:=/normal")
    for proc in (fifo, plain):
        assert wait_for_log(proc, "ready", 30.0), proc.stderr
    if fifo_allowed():
        assert thread_policies(fifo.pid) == {(os.SCHED_FIFO, 20)}
    else:
        assert "realtime_priority 20 refused (" in fifo.stderr
        assert thread_policies(fifo.pid) == {(os.SCHED_OTHER, 0)}
    assert thread_policies(plain.pid) == {(os.SCHED_OTHER, 0)}
    assert fifo.stop() == 0 and plain.stop() == 0


def test_diagnostics_report_the_scheduling_in_force(probe, controller):
    """The loop status names the scheduling outcome (runtime.set_scheduling's status): the module's controller runs
    config/controller.yaml's realtime_priority 0, so normal scheduling with the default time_slice 0.5 ms, which
    every thread has (read from the kernel) where the kernel honours it (Linux >= 6.12); and large allocations are
    kept on the heap (scheduling.keep_large_allocations, through run_node)."""
    from conftest import custom_slices_supported, thread_slices
    values = loop_values(probe, lambda v: "realtime_priority" in v)
    status = values["realtime_priority"]
    assert values["allocator"] == "heap up to 32 MiB"
    if custom_slices_supported():
        assert status == "0 (normal scheduling); slice 0.5 ms"
        assert thread_slices(controller.pid) == {500_000}
    else:
        assert status.startswith("0 (normal scheduling); slice not honoured ("), status


def test_sigint_stops_the_controller_with_status_0(launch):
    proc = launch("omx_controller", "--ros-args", "-r", "__ns:=/sigint")
    assert wait_for_log(proc, "ready", 30.0), proc.stderr
    assert proc.stop() == 0
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("argument, message", [
    ("kp:=[1.0, 2.0]", "kp has 2 values: expected 4"),
    ("control_law:=pid", "control_law 'pid'"),
    ("robot:=no_such_robot", "parameter 'robot' = 'no_such_robot'"),
])
def test_bad_start_parameters_exit_2_with_one_line(tmp_path, argument, message):
    result = subprocess.run([str(BIN / "omx_controller"), "--ros-args", "-p", argument],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.stderr


def test_stalled_lockstep_driver_resumes_with_the_goal_kept(launch):
    """Stamps on another clock (a lockstep driver's sim time from 0) are not compared with ours;
    a wall-clock silence > stale_timeout stops the commands, but when the samples resume with the
    sample clock one period later, nothing has moved: the goal is kept, not dropped."""
    # own namespace: the module's controller is running on the plain topics (a params file keyed
    # `pdgc_controller:` does not reach /stall/pdgc_controller, so the gains go on the command line)
    proc = launch("omx_controller", "--ros-args", "-r", "__ns:=/stall", "-p", "stale_timeout:=0.3",
                  "-p", "kp:=[27.2611, 27.9522, 19.1607, 21.2494]",
                  "-p", "kd:=[1.1672, 1.0416, 1.2212, 0.4937]")
    probe = ControllerProbe("/stall")
    try:
        assert wait_for_log(proc, "ready", 30.0), proc.stderr
        assert probe.wait_for_subscribers(probe.states, timeout=20.0)
        assert probe.wait_for_subscribers(probe.goal, timeout=20.0)
        period = 250_000
        # the controller reads joint_states best effort (runtime.NEWEST_QOS): a state sent before its reader has
        # matched this writer is lost, so the first one is repeated until answered (a lockstep driver does so)
        assert probe.retry_until(lambda: probe.publish_state(np.zeros(4), stamp_ns=0),
                                 lambda: probe.answer("goal_current", 0) is not None, 10.0)
        probe.goal.publish(joint_state(NAMES, 0, position=[0.2, 0.2, 0.2, 0.2]))
        assert wait_for_log(proc, "goal [0.2 0.2 0.2 0.2] accepted", timeout=5.0), proc.stderr
        assert probe.exchange(np.zeros(4), stamp_ns=period) is not None
        assert wait_for_log(proc, "commanding stopped", timeout=3.0)  # wall-clock silence
        msg = probe.exchange(np.zeros(4), stamp_ns=2 * period)
        kp = np.array([27.2611, 27.9522, 19.1607, 21.2494])
        expected = np.clip(ROBOT.gravity(np.zeros(4)) + kp * 0.2, -4, 4)
        assert np.array(msg.effort) * KT == pytest.approx(expected, abs=1e-9)
        assert wait_for_log(proc, "keeping the goal", timeout=3.0), proc.stderr
    finally:
        probe.close()


# ------------------------------------------------------------------------------ non-default settings (issue 12)
def test_torque_constant_and_torque_limit_set_at_runtime_shape_the_command(probe, controller):
    """DESIGN §5: goal_current = sat(u, torque_limit) / torque_constant. With k_t = 2.0 N·m/A and |u| <= 1.5 N·m
    (both set through the parameter service) a saturating state gives ±0.75 A, an inner one u / 2.0, and the
    effort interface sends u itself; the defaults (1.78, 4.0) give other numbers, so a controller ignoring either
    setting fails here."""
    kp = np.array([27.2611, 27.9522, 19.1607, 21.2494])
    assert all(r.successful for r in probe.set_parameters(torque_constant=2.0, torque_limit=1.5))
    try:
        q = np.array([0.5, -0.5, 0.5, -0.5])                 # far from the held 0: saturates at 1.5
        msg = probe.exchange(q)
        u = np.clip(ROBOT.gravity(q) + kp * (0.0 - q), -1.5, 1.5)
        assert np.abs(u).max() == 1.5
        assert np.array(msg.effort) == pytest.approx(u / 2.0, abs=1e-12)
        assert np.array(probe.reference_for(msg).effort) == pytest.approx(u, abs=1e-12)
        q = np.array([0.01, -0.01, 0.01, -0.01])             # inside the limit
        u = ROBOT.gravity(q) + kp * (0.0 - q)
        assert np.abs(u).max() < 1.5
        assert np.array(probe.exchange(q).effort) == pytest.approx(u / 2.0, abs=1e-12)
        assert probe.set_parameters(command_interface="effort")[0].successful
        msg = probe.exchange(q, topic="goal_effort")
        assert np.array(msg.effort) == pytest.approx(u, abs=1e-12)
    finally:
        assert all(r.successful for r in probe.set_parameters(torque_constant=1.78, torque_limit=4.0,
                                                               command_interface="current"))


def pose_message(position, pitch):
    """A goal_pose at `position` (m, world) with the gripper pitched `pitch` rad (yaw towards the target)."""
    msg = PoseStamped()
    msg.header.frame_id = "world"
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
    yaw = math.atan2(position[1], position[0])
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = cy * cp, -sy * sp, cy * sp, sy * cp
    return msg


def test_elbow_down_selects_the_other_ik_branch_for_goal_pose(probe, controller):
    """Seed 000 eqs. 16–24: a reachable pose has an elbow-up and an elbow-down solution; with `elbow: down` the
    reference is the elbow-down one (FK of it is the target, and it differs from elbow-up by > 0.1 rad). The OM-X's
    joint3 limits [-1.5, 1.4] rad leave both branches only for a few poses, stretched forward like this one."""
    target, pitch = np.array([0.35, 0.0, 0.21]), -0.8
    up, down = (ROBOT.ik(target, pitch, elbow=e) for e in ("up", "down"))
    assert np.abs(up - down).max() > 0.1
    assert probe.set_parameters(elbow="down")[0].successful
    try:
        probe.goal_pose.publish(pose_message(target, pitch))
        assert wait_for_log(controller, "goal_pose (0.3500, 0.0000, 0.2100) m", timeout=5.0), controller.stderr
        ref = probe.reference_for(probe.exchange(np.zeros(4)))
        assert np.array(ref.position) == pytest.approx(down, abs=1e-9)
        position, reached_pitch = ROBOT.fk(np.array(ref.position))
        assert position == pytest.approx(target, abs=1e-9) and reached_pitch == pytest.approx(pitch, abs=1e-9)
    finally:
        probe.goal.publish(joint_state(NAMES, probe.now_ns(), position=np.zeros(4)))
        assert wait_for_log(controller, "goal [0. 0. 0. 0.] accepted", timeout=5.0)
        assert probe.set_parameters(elbow="up")[0].successful


def test_trajectory_with_a_header_stamp_starts_at_that_sample_time(probe, controller):
    """A trajectory stamped 0.5 s ahead of the samples' clock: time_from_start counts from that stamp, so the
    reference holds until then and reaches the point 0.5 s after it (0.2 rad on joint1 at time_from_start 0.5)."""
    probe.goal.publish(joint_state(NAMES, probe.now_ns(), position=np.zeros(4)))
    assert wait_for_log(controller, "goal [0. 0. 0. 0.] accepted", timeout=5.0)
    base = probe.now_ns()
    assert probe.exchange(np.zeros(4), stamp_ns=base) is not None
    traj = JointTrajectory()
    traj.joint_names = NAMES
    point = JointTrajectoryPoint()
    point.positions = [0.2, 0.0, 0.0, 0.0]
    point.time_from_start.nanosec = 500_000_000
    traj.points.append(point)
    start_ns = base + 500_000_000
    traj.header.stamp.sec, traj.header.stamp.nanosec = divmod(start_ns, 1_000_000_000)
    before = controller.stderr.count("trajectory of 1 points accepted")
    probe.trajectory.publish(traj)
    assert probe.wait_until(lambda: controller.stderr.count("trajectory of 1 points accepted") > before, 5.0), \
        controller.stderr
    refs = {}
    for offset_ms in (250, 500, 750, 1000, 1100):              # sample time after `base`
        msg = probe.exchange(np.zeros(4), stamp_ns=base + offset_ms * 1_000_000)
        refs[offset_ms] = np.array(probe.reference_for(msg).position)
    assert refs[250] == pytest.approx(np.zeros(4), abs=1e-12)       # before the stamp: held
    assert refs[500] == pytest.approx(np.zeros(4), abs=1e-12)       # at the stamp: the segment starts
    assert 0.0 < refs[750][0] < 0.2                                 # under way
    assert refs[1000] == pytest.approx([0.2, 0.0, 0.0, 0.0], abs=1e-12)
    assert refs[1100] == pytest.approx([0.2, 0.0, 0.0, 0.0], abs=1e-12)
    probe.goal.publish(joint_state(NAMES, probe.now_ns(), position=np.zeros(4)))
    assert probe.wait_until(lambda: controller.stderr.count("goal [0. 0. 0. 0.] accepted") >= 2, 5.0)
    # the next tests stamp their states with the wall clock: let it pass the last sample time used here
    assert probe.wait_until(lambda: probe.now_ns() > base + 1_200_000_000, 5.0)


def test_a_gain_change_is_checked_again_at_the_measured_rate(probe, controller):
    """Issue 11 / stability.check_sample_rate: states at 4 kHz of sample time; kd raised to 0.4 on joint4 (kd·T/m_eff
    far above 2 at 4 kHz: the sampled loop is unstable) -> the controller warns UNSTABLE at 4000 Hz after the
    change (fallback_gains is off in this module), and "stable" once the ISE kd is back."""
    kd = [1.1672, 1.0416, 1.2212, 0.4937]
    stamp = publish_states_at(probe, probe.now_ns(), 250_000, 600)
    warned = controller.stderr.count("UNSTABLE at 4000 Hz")
    assert probe.set_parameters(kd=[1.1672, 1.0416, 1.2212, 40.0])[0].successful
    try:
        for _ in range(10):                                  # until judged (10 Hz housekeeping, steady window)
            stamp = publish_states_at(probe, stamp, 250_000, 200)
            if controller.stderr.count("UNSTABLE at 4000 Hz") > warned:
                break
        assert controller.stderr.count("UNSTABLE at 4000 Hz") > warned, controller.stderr[-3000:]
        assert "fallback_gains is off" in controller.stderr.split("UNSTABLE at 4000 Hz")[-1]
    finally:
        assert probe.set_parameters(kd=kd)[0].successful
    stable = controller.stderr.count("PD gains stable at 4000 Hz")
    for _ in range(10):
        stamp = publish_states_at(probe, stamp, 250_000, 200)
        if controller.stderr.count("PD gains stable at 4000 Hz") > stable:
            break
    assert controller.stderr.count("PD gains stable at 4000 Hz") > stable, controller.stderr[-3000:]


def test_a_goal_received_before_the_first_state_is_applied_at_the_first(launch):
    """A goal (latched, as omx_goal sends it) that arrives before any joint_states is kept and applied at the first
    sample: the first command already steps towards it (u = G(θ) + Kp (θd − θ) − Kd θ̇ with θd = the goal), it
    does not hold the first position."""
    kp = np.array([27.2611, 27.9522, 19.1607, 21.2494])
    proc = launch("omx_controller", "--ros-args", "-r", "__ns:=/early", "-p", "fallback_gains:=false",
                  "-p", f"kp:={kp.tolist()}", "-p", "kd:=[1.1672, 1.0416, 1.2212, 0.4937]")
    probe = ControllerProbe("/early")
    try:
        assert wait_for_log(proc, "ready", 30.0), proc.stderr
        assert probe.wait_for_subscribers(probe.goal, timeout=20.0)
        goal = np.array([0.1, -0.1, 0.1, -0.1])
        probe.goal.publish(joint_state(NAMES, 0, position=goal))
        assert wait_for_log(proc, "received before any joint_states: applied at the first", 10.0), proc.stderr
        assert probe.wait_for_subscribers(probe.states, timeout=20.0)
        q = np.array([0.02, 0.0, 0.0, 0.0])
        assert probe.retry_until(lambda: probe.publish_state(q), lambda: len(probe.received["goal_current"]) > 0,
                                 10.0), proc.stderr
        msg = probe.received["goal_current"][0]
        expected = np.clip(ROBOT.gravity(q) + kp * (goal - q), -4.0, 4.0)
        assert np.array(msg.effort) * KT == pytest.approx(expected, abs=1e-9)
        assert np.array(probe.reference_for(msg).position) == pytest.approx(goal, abs=1e-12)
    finally:
        probe.close()
    assert proc.stop() == 0


def stamp_of(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.parametrize("old_ms", [300, 2])
def test_start_up_answers_a_fresh_state_first_not_one_delivered_late(launch, old_ms):
    """Issue 11 (the first command within one period of the first state): a new reader may get its first states
    late (0.4-1.3 ms, in some start-ups of the realtime loop ~190-340 ms old). With wall-clock stamps the controller
    passes over first states older than START_MAX_AGE_NS = 0.5 ms (`startup_skipped_states` in diagnostics, one log
    line) and answers a fresh one first: here 0.3 s of states stamped `old_ms` ago (300 ms; 2 ms, which the
    earlier 5 ms limit let through: a first command two periods late), then fresh ones; no command answers an
    old one. Diagnostics give the first answer's split (`first_answer_state_age_ms`, `first_answer_ms`)."""
    for attempt in range(3):
        ns = f"/fresh{old_ms}_{attempt}"
        proc = launch("omx_controller", "--ros-args", "-r", f"__ns:={ns}", "-p", "fallback_gains:=false")
        probe = ControllerProbe(ns)
        try:
            assert wait_for_log(proc, "ready", 30.0), proc.stderr
            assert probe.wait_for_subscribers(probe.states, timeout=20.0)
            old = set()
            for _ in range(30):                               # 0.3 s, within START_WAIT_S of the first
                old.add(probe.publish_state(np.zeros(4), stamp_ns=probe.now_ns() - old_ms * 1_000_000))
                probe.spin(0.01)
            fresh = set()
            assert probe.retry_until(lambda: fresh.add(probe.publish_state(np.zeros(4))),
                                     lambda: len(probe.received["goal_current"]) > 0, 10.0, period=0.01), \
                proc.stderr
            answered = [stamp_of(m) for m in probe.received["goal_current"]]
            assert answered[0] in fresh and not old.intersection(answered)
            values = loop_values(probe, lambda v: int(v["answered_states"]) >= 1)
            skipped = int(values["startup_skipped_states"])
            # the controller's own split of its first answer: that state's age when read (one of the fresh ones,
            # not a 300 ms old one), and the time from reading it to its command sent (ms, both)
            assert 0.0 <= float(values["first_answer_state_age_ms"]) < 300.0, values
            assert float(values["first_answer_ms"]) > 0.0, values
            if skipped:
                assert wait_for_log(proc, "older one(s) passed over at start-up", 5.0), proc.stderr
        finally:
            probe.close()
        assert proc.stop() == 0
        # the best-effort states sent before the controller's reader had matched the probe's writer are lost (seen
        # once in a full run: none of the 30 reached it): that run measured nothing, run it again. (skipped also
        # counts fresh states that came > 0.5 ms late, so such a run is not always caught; with the 5 ms limit the
        # 2 ms case failed at once.)
        if skipped:
            break
        print(f"attempt {attempt}: none of the old states reached the controller, run again")
    else:
        pytest.fail("in 3 start-ups no old state reached the controller: nothing measured")
    print(f"passed over {skipped} states at start-up: old ones, and fresh ones that came > 0.5 ms after their stamp")


def test_start_up_with_only_late_states_answers_after_the_start_wait(launch):
    """Stamps that are all 50 ms old (a driver on a clock 50 ms behind): the controller still starts, START_WAIT_S
    = 0.5 s after the first of them arrived, answering one of them (the stale check, stale_timeout 0.2 s, then
    judges every later one as usual: 50 ms is fresh enough)."""
    import time
    proc = launch("omx_controller", "--ros-args", "-r", "__ns:=/late", "-p", "fallback_gains:=false")
    probe = ControllerProbe("/late")
    try:
        assert wait_for_log(proc, "ready", 30.0), proc.stderr
        assert probe.wait_for_subscribers(probe.states, timeout=20.0)
        sent = {}
        assert probe.retry_until(lambda: sent.setdefault(probe.publish_state(np.zeros(4), stamp_ns=probe.now_ns()
                                                                             - 50_000_000), time.monotonic()),
                                 lambda: len(probe.received["goal_current"]) > 0, 10.0, period=0.01), proc.stderr
        first = stamp_of(probe.received["goal_current"][0])
        assert first in sent
        waited = sent[first] - min(sent.values())
        print(f"first answer to a state sent {waited:.3f} s after the first late one")
        assert waited >= 0.45                   # START_WAIT_S after the first one the controller received
        assert wait_for_log(proc, "older one(s) passed over at start-up", 5.0), proc.stderr
    finally:
        probe.close()
    assert proc.stop() == 0


def test_joint_states_with_extra_and_reordered_joints_are_answered(probe, controller):
    """Issue 13: joint_states as ros2_control's joint_state_broadcaster publishes the OM-X — the arm joints plus
    `gripper_left_joint`, in its own order — are answered like the arm's own: the command is G(θ) + Kp(θd − θ) for
    the arm joints picked by name (the gripper's values ignored), and the extra name is noted once (log line,
    diagnostics ignored_joints)."""
    names = ["gripper_left_joint", "joint2", "joint4", "joint1", "joint3"]
    q = np.array([0.01, -0.02, 0.015, -0.01])                      # joint1..joint4
    by_name = dict(zip(NAMES, q)) | {"gripper_left_joint": 0.7}
    answers = []
    for _ in range(3):
        stamp = probe.now_ns()
        probe.states.publish(joint_state(names, stamp, position=[by_name[n] for n in names],
                                         velocity=[0.0] * 5))
        assert probe.wait_until(lambda: probe.answer("goal_current", stamp) is not None, 5.0), controller.stderr
        answers.append(probe.answer("goal_current", stamp))
    kp = np.array([27.2611, 27.9522, 19.1607, 21.2494])
    ref = np.array(probe.reference_for(answers[-1]).position)
    expected = np.clip(ROBOT.gravity(q) + kp * (ref - q), -4.0, 4.0)
    assert list(answers[-1].name) == NAMES
    assert np.array(answers[-1].effort) * KT == pytest.approx(expected, abs=1e-9)
    assert wait_for_log(controller, "joint_states also carry ['gripper_left_joint']: not driven here, ignored", 5.0)
    assert loop_values(probe, lambda v: "gripper_left_joint" in v["ignored_joints"])
    assert controller.stderr.count("not driven here, ignored") == 1


# ------------------------------------------------------------------------------ the tick's fast path (issue 11)
def _state_bytes(position, velocity, effort, stamp_ns, names=NAMES, frame_id=""):
    from rclpy.serialization import serialize_message
    msg = joint_state(names, stamp_ns, position=position, velocity=velocity, effort=effort)
    msg.header.frame_id = frame_id
    return serialize_message(msg)


def _capture(publishers):
    """Replace the rclpy publish of each of `publishers` (runtime.JointStatePublisher) by an append to the list
    returned: (topic, what it would publish), in order."""
    out = []
    for pub in publishers:
        pub.publisher.publish = lambda data, topic=pub.publisher.topic_name: out.append((topic, data))
    return out


def test_fast_path_answers_byte_for_byte_as_the_general_path_and_leaves_other_states_to_it():
    """Issue 11, the tick's cost: `Controller.on_state_bytes` reads a state in the driver's layout in one compiled
    call (wire.JointStateWire.read_into). Two controllers in this process get the same 400 states (random positions
    within ±3 rad and velocities within ±10 rad/s, a goal after 100 of them, each state's effort = the torque
    answered to the one before, so the delay match runs), one through the fast path, one with it switched off:
    their goal_current and reference bytes are equal, message for message, and so are their delay counts. States
    the fast path must not read return None there — NaN, inf, |q| > 100 rad, |dq| > 1000 rad/s, the joints in
    another order, an extra joint, no effort, a frame_id, 4 bytes too many or 1 too few — and the general path
    answers or refuses them as before (NaN effort is read: only the match uses it, as in the general path)."""
    import time

    import rclpy
    from rclpy.serialization import deserialize_message

    from omx_control.nodes.controller import Controller
    from omx_control.ros.wire import parse
    rclpy.init(args=["--ros-args", "--params-file", str(GAINS / "paper_ise.yaml"), "-p", "time_slice:=0.0",
                     "-p", "fallback_gains:=false", "-p", "stale_timeout:=60.0"],
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        fast, general = Controller(), Controller()
        general.states.fast = None
        sent = {node: _capture((node.pub_current, node.pub_reference)) for node in (fast, general)}
        base, now = time.time_ns(), [0]
        for node in (fast, general):
            node._now_ns = lambda: now[0]
        rng = np.random.default_rng(11)
        effort = np.zeros(4)
        for k in range(400):
            stamp = base + k * 1_000_000
            now[0] = stamp + 300_000
            data = _state_bytes(rng.uniform(-3, 3, 4), rng.uniform(-10, 10, 4), effort, stamp)
            if k == 100:
                for node in (fast, general):
                    node.on_goal(parse(_state_bytes([0.5, -0.5, 0.3, 0.2], [], [], 0)))
            for node in (fast, general):
                node.states._deliver(data)
            effort = np.array(deserialize_message(sent[general][-1][1], JointState).effort)   # reference: u
        assert len(sent[fast]) == len(sent[general]) == 800
        assert sent[fast] == sent[general]
        assert fast.lags_recent.count == general.lags_recent.count > 10     # 23: saturated commands are alike
        assert fast.answered_count == general.answered_count == 400
        # what the fast path leaves to on_joint_states
        q, dq, e = np.full(4, 0.1), np.zeros(4), np.zeros(4)
        stamp = base + 400 * 1_000_000
        now[0] = stamp + 300_000
        others = {
            "NaN position": _state_bytes([np.nan, 0, 0, 0], dq, e, stamp),
            "inf velocity": _state_bytes(q, [0, np.inf, 0, 0], e, stamp),
            "|q| > 100 rad": _state_bytes([0, 0, 100.5, 0], dq, e, stamp),
            "|dq| > 1000 rad/s": _state_bytes(q, [0, 0, 0, -1000.5], e, stamp),
            "another order": _state_bytes(q, dq, e, stamp, names=NAMES[::-1]),
            "an extra joint": _state_bytes([*q, 0.0], [*dq, 0.0], [*e, 0.0], stamp, names=NAMES + ["gripper"]),
            "no effort": _state_bytes(q, dq, [], stamp),
            "a frame_id": _state_bytes(q, dq, e, stamp, frame_id="base"),
        }
        good = _state_bytes(q, dq, e, stamp)
        others["4 bytes more"] = good + bytes(4)
        others["1 byte less"] = good[:-1]
        for what, data in others.items():
            assert fast.on_state_bytes(data) is None, what
        assert fast.on_state_bytes(_state_bytes(q, dq, [np.nan, 0, 0, 0], stamp)) is True
        bad_before = fast.bad_states
        for what, data in others.items():
            fast.states._deliver(data)
        # refused by on_joint_states: the non-finite, over-limit and truncated ones; the others are answered
        assert fast.bad_states - bad_before == 5
        for node in (fast, general):
            node.destroy_node()
    finally:
        rclpy.shutdown()


@pytest.mark.parametrize("interface", ["current", "effort"])
def test_start_up_rehearsal_publishes_nothing_and_changes_no_answer(interface):
    """Issue 11 (the first command within one period): a state passed over at start-up (more than START_MAX_AGE_NS
    = 0.5 ms old) gets the first answer's work done on it — law, saturation, the command's bytes — and nothing
    published (`Controller._rehearse`). Two controllers in this process: one gets 5 states 2 ms old, then a fresh
    one, the other the fresh one only. The first publishes nothing for the old ones (its command's bytes built once
    per old state: the rehearsal ran), starts on the fresh one, and its goal_current / goal_effort and reference
    bytes are those of the second, byte for byte (the hold at the fresh state's q, kp (q − q) + g(q))."""
    import time

    import rclpy
    from rclpy.serialization import deserialize_message

    from omx_control.nodes.controller import Controller
    rclpy.init(args=["--ros-args", "--params-file", str(GAINS / "paper_ise.yaml"), "-p", "time_slice:=0.0",
                     "-p", "fallback_gains:=false", "-p", f"command_interface:={interface}"],
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    nodes = []
    try:
        rehearsed, plain = Controller(), Controller()
        nodes = [rehearsed, plain]
        sent, built = {}, {}
        for node in nodes:
            command = node.pub_current if interface == "current" else node.pub_effort
            sent[node] = _capture((command, node.pub_reference))
            built[node] = count = [0]
            serialize = command.serialize

            def counting(*args, serialize=serialize, count=count):
                count[0] += 1
                return serialize(*args)
            command.serialize = counting
        base, now = time.time_ns(), [0]
        for node in nodes:
            node._now_ns = lambda: now[0]
        rng = np.random.default_rng(5)
        for k in range(5):                                  # 2 ms old when read: passed over
            stamp = base + k * 1_000_000
            now[0] = stamp + 2_000_000
            rehearsed.states._deliver(_state_bytes(rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4), np.zeros(4), stamp))
        assert sent[rehearsed] == [] and rehearsed.startup_skipped == 5 and rehearsed._epoch_ns is None
        assert built[rehearsed][0] == 5                     # the rehearsal built a command for each
        q = np.array([0.3, -0.4, 0.5, -0.2])
        stamp = base + 5 * 1_000_000
        now[0] = stamp + 300_000
        for node in nodes:
            node.states._deliver(_state_bytes(q, np.zeros(4), np.zeros(4), stamp))
        assert len(sent[rehearsed]) == 2 and sent[rehearsed] == sent[plain]
        command = deserialize_message(sent[rehearsed][0][1], JointState)
        expected = ROBOT.gravity(q) / (KT if interface == "current" else 1.0)
        assert np.array(command.effort) == pytest.approx(expected, abs=1e-9)
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown()


def test_timer_work_runs_after_the_next_answer_while_states_come_and_at_once_when_they_stop():
    """Issue 11, the tick's thread: the housekeeping (10 Hz) and diagnostics (1 Hz) timers share it, so their work
    (`runtime.DeferredWork`) waits for the next answer while valid states keep coming (one within DEFER_MAX_S =
    20 ms), and runs right after that answer's command and reference are out; asked twice meanwhile, it runs once.
    With no state for longer than DEFER_MAX_S, stale states, or none answered yet, it runs at once."""
    import time

    import rclpy

    from omx_control.nodes.controller import Controller
    from omx_control.ros.runtime import DEFER_MAX_S
    rclpy.init(args=["--ros-args", "--params-file", str(GAINS / "paper_ise.yaml"), "-p", "time_slice:=0.0",
                     "-p", "stale_timeout:=60.0"], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = None
    try:
        node = Controller()
        now = [0]
        node._now_ns = lambda: now[0]                            # each state 0.3 ms old when answered
        events = []
        for pub in (node.pub_current, node.pub_reference):
            pub.publisher.publish = lambda data, topic=pub.publisher.topic_name: events.append(topic)
        work = lambda: events.append("work")                     # noqa: E731
        node.deferred.request(work)
        assert events == ["work"]                                # nothing answered yet: at once
        base = time.time_ns()
        q, zero = np.array([0.0, -1.0, 0.3, 0.7]), np.zeros(4)

        def answer(k):
            now[0] = base + k * 1_000_000 + 300_000
            node.states._deliver(_state_bytes(q, zero, zero, base + k * 1_000_000))

        answer(0)
        events.clear()
        node._last_arrival = time.monotonic()                    # (not a stall of the test process between)
        node.deferred.request(work)
        node.deferred.request(work)
        assert events == []                                      # waits for the next answer
        answer(1)
        assert events == [node.pub_current.publisher.topic_name, node.pub_reference.publisher.topic_name, "work"]
        events.clear()
        answer(2)
        assert "work" not in events                              # ran once
        node._last_arrival = time.monotonic() - 1.5 * DEFER_MAX_S
        events.clear()
        node.deferred.request(work)
        assert events == ["work"]                                # no state for 30 ms: at once
        answer(3)
        node._stale = True
        events.clear()
        node.deferred.request(work)
        assert events == ["work"]                                # stale states are not answered: at once
        # the timers go through the deferred work
        node._stale, deferred = False, []
        node.deferred.request = deferred.append
        for timer in node.timers:
            timer.callback()
        assert deferred == [node.housekeeping, node.publish_diagnostics]
    finally:
        if node is not None:     # also after a failure: a node left in the graph would answer no later test
            node.destroy_node()
        rclpy.shutdown()
