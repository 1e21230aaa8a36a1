"""The controller node over DDS with a probe node standing in for the driver (issue 4).

The probe publishes joint_states with chosen stamps and collects goal_current / goal_effort /
reference, so each behaviour (stamp matching, bumpless start, refusals, stale states, bad input)
is checked sample by sample. The closed-loop behaviours with the simulated driver are in
test_controller_driver.py.
"""
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 200)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from omx_control.model import load_robot  # noqa: E402
from omx_control.nodes.runtime import (COMMAND_QOS, LATCHED_QOS, SENSOR_QOS,  # noqa: E402
                                       joint_state, stamp_to_ns)

ROBOT = load_robot("omx_x")
NAMES = list(ROBOT.joint_names)
BIN = Path(sys.executable).parent
KT = 1.78


class Process:
    """A node started as its own process, output to a file, always stopped by `stop()`."""

    def __init__(self, tmp_path, name, argv):
        self.log_path = tmp_path / f"{name}.log"
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=dict(os.environ))

    def output(self):
        return self.log_path.read_text()

    def wait_for(self, text, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        return text in self.output()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


class Probe:
    """In-process node: publishes joint_states and goals, collects the controller's output."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("probe", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states = self.node.create_publisher(JointState, "joint_states", SENSOR_QOS)
        self.goal = self.node.create_publisher(JointState, "goal", LATCHED_QOS)
        self.goal_pose = self.node.create_publisher(PoseStamped, "goal_pose", LATCHED_QOS)
        self.trajectory = self.node.create_publisher(JointTrajectory, "trajectory", LATCHED_QOS)
        self.received = {"goal_current": [], "goal_effort": [], "reference": []}
        for topic, store in self.received.items():
            self.node.create_subscription(JointState, topic, store.append, COMMAND_QOS)
        self.set_client = self.node.create_client(SetParameters, "/pdgc_controller/set_parameters")

    def spin(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def spin_until(self, condition, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.005)
        return condition()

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
        self.spin_until(lambda: self.answer(topic, stamp) is not None
                        and self.answer("reference", stamp) is not None, timeout)
        return self.answer(topic, stamp)

    def answer(self, topic, stamp):
        for msg in self.received[topic]:
            if stamp_to_ns(msg.header.stamp) == stamp:
                return msg
        return None

    def reference_for(self, msg):
        return self.answer("reference", stamp_to_ns(msg.header.stamp))

    def set_parameters(self, **values):
        """Set parameters on the controller; returns the list of SetParametersResult."""
        assert self.set_client.wait_for_service(timeout_sec=10.0)
        request = SetParameters.Request()
        for name, value in values.items():
            p = ParameterMsg(name=name)
            if isinstance(value, str):
                p.value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
            elif isinstance(value, (list, tuple)):
                p.value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                         double_array_value=[float(v) for v in value])
            else:
                p.value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
            request.parameters.append(p)
        future = self.set_client.call_async(request)
        assert self.spin_until(future.done, 10.0)
        return future.result().results

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope="module")
def probe():
    p = Probe()
    yield p
    p.close()


@pytest.fixture(scope="module")
def controller(tmp_path_factory, probe):
    """One controller (pdgc, ISE gains, current output) for the probe tests; stale_timeout 30 s so
    the pauses between tests do not count as stale states (the stale test lowers it)."""
    tmp = tmp_path_factory.mktemp("controller")
    gains = Path(__file__).resolve().parents[1] / "config" / "gains" / "paper_ise.yaml"
    proc = Process(tmp, "controller", [str(BIN / "omx_controller"), "--ros-args",
                                      "--params-file", str(gains), "-p", "stale_timeout:=30.0"])
    assert proc.wait_for("ready"), proc.output()
    assert probe.spin_until(lambda: probe.states.get_subscription_count() > 0, 20.0)
    # first state: the controller's clock epoch and hold position
    assert probe.exchange(np.zeros(4)) is not None, proc.output()
    yield proc
    assert proc.stop() == 0, proc.output()


def test_every_state_is_answered_once_with_its_stamp(probe, controller):
    """DESIGN §4: one goal_current per joint_states sample, header.stamp copied."""
    probe.spin(0.1)
    probe.clear()
    base = probe.now_ns()
    stamps = [base + k * 250_000 for k in range(40)]
    for stamp in stamps:
        probe.publish_state(np.zeros(4), stamp_ns=stamp)
        probe.spin(0.002)
    assert probe.spin_until(lambda: len(probe.received["goal_current"]) >= 40, 5.0)
    probe.spin(0.1)
    answered = [stamp_to_ns(m.header.stamp) for m in probe.received["goal_current"]]
    assert sorted(answered) == stamps
    refs = [stamp_to_ns(m.header.stamp) for m in probe.received["reference"]]
    assert sorted(refs) == stamps
    assert list(probe.received["goal_current"][0].name) == NAMES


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
    (["joint1", "joint2", "joint3", "jointX"], [0.0] * 4, "unknown joint"),
    (NAMES, [0.0, 0.0, 0.0], "length mismatch"),
])
def test_bad_joint_states_are_skipped_and_reported(probe, controller, names, position, reason):
    """NaN, missing/unknown names, wrong lengths: no command, a throttled warning, no crash."""
    probe.clear()
    stamp = probe.now_ns()
    probe.states.publish(joint_state(names, stamp, position=position, velocity=[0.0] * len(position)))
    probe.spin(0.2)
    assert not [m for m in probe.received["goal_current"] if stamp_to_ns(m.header.stamp) == stamp]
    assert controller.wait_for(f"bad joint_states skipped ({reason}", timeout=3.0), controller.output()
    assert probe.exchange(np.zeros(4)) is not None  # still alive and answering


def test_goal_outside_joint_limits_is_refused_and_the_hold_stays(probe, controller):
    probe.goal.publish(joint_state(NAMES, probe.now_ns(), position=[0.0, 0.0, 1.6, 0.0]))
    assert controller.wait_for("goal refused: goal puts joint3 at 1.6000 rad, outside its limits",
                               timeout=5.0), controller.output()
    msg = probe.exchange(np.zeros(4))
    assert np.array(msg.effort) * KT == pytest.approx(ROBOT.gravity(np.zeros(4)), abs=1e-9)


def test_unreachable_goal_pose_is_refused(probe, controller):
    pose = PoseStamped()
    pose.header.frame_id = "world"
    pose.pose.position.x, pose.pose.position.z = 0.6, 0.1
    probe.goal_pose.publish(pose)
    assert controller.wait_for("goal_pose refused: target out of reach", timeout=5.0), \
        controller.output()
    wrong_frame = PoseStamped()
    wrong_frame.header.frame_id = "camera"
    wrong_frame.pose.position.x = 0.2
    probe.goal_pose.publish(wrong_frame)
    assert controller.wait_for("goal_pose refused: frame 'camera': expected 'world'", timeout=5.0)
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
    assert controller.wait_for("refused: trajectory time_from_start must increase strictly",
                               timeout=5.0), controller.output()
    traj.joint_names = ["a", "b", "c", "d"]
    probe.trajectory.publish(traj)
    assert controller.wait_for("trajectory refused: positions: unknown joint name", timeout=5.0), \
        controller.output()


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
    assert controller.wait_for("below the seed 001 eq. 23 bound", timeout=5.0)
    assert "joint2 kp 1 <= 1.5737" in controller.output()
    probe.set_parameters(control_law="pdgc", kp=[27.2611, 27.9522, 19.1607, 21.2494])


def test_stale_states_stop_commands_and_fresh_ones_resume_bumplessly(probe, controller):
    """A state stamped 1 s ago (> stale_timeout 0.3 s) is not answered; the first fresh state then
    holds its own measured position: u = G(θ) with no jump towards the old goal."""
    assert probe.set_parameters(stale_timeout=0.3)[0].successful
    probe.goal.publish(joint_state(NAMES, probe.now_ns(), position=[0.2, 0.2, 0.2, 0.2]))
    assert controller.wait_for("goal [0.2 0.2 0.2 0.2] accepted", timeout=5.0)
    old = probe.exchange(np.zeros(4), stamp_ns=probe.now_ns() - 1_000_000_000, timeout=0.5)
    assert old is None
    assert controller.wait_for("commanding stopped", timeout=3.0)
    q_back = np.array([0.05, -0.1, 0.1, 0.0])
    msg = probe.exchange(q_back)
    assert msg is not None
    assert np.array(msg.effort) * KT == pytest.approx(ROBOT.gravity(q_back), abs=1e-9)
    assert controller.wait_for("fresh joint_states again", timeout=3.0)
    # silence longer than stale_timeout is detected by the timer, and resume holds again
    probe.spin(0.6)
    assert controller.output().count("commanding stopped") >= 2
    msg = probe.exchange(np.zeros(4))
    assert np.array(msg.effort) * KT == pytest.approx(ROBOT.gravity(np.zeros(4)), abs=1e-9)
    assert probe.set_parameters(stale_timeout=30.0)[0].successful


def test_sigint_stops_the_controller_with_status_0(tmp_path):
    proc = Process(tmp_path, "c2", [str(BIN / "omx_controller"), "--ros-args", "-r",
                                    "__node:=pdgc_controller_sigint"])
    assert proc.wait_for("ready")
    assert proc.stop() == 0
    assert "Traceback" not in proc.output()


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
