"""The ros2_control side of the loop (issue 13): our controller with `command_interface: forward_effort` against the
simulated driver standing in for ROBOTIS' Jazzy stack (`interface: ros2_control`: Float64MultiArray N·m on
/effort_controller/commands, joint_states with the gripper joint in the joint_state_broadcaster's order, 100 Hz, a
command acting one period after the state it answered), and the files for a real install (config/ros2_control/
omx_effort_controllers.yaml, launch/real_arm.launch.py) parsed and checked against the nodes' parameters: without
ros2_control and launch installed here they cannot run. The Float64MultiArray codec against rclpy.serialization is
in test_wire.py.
"""
import ast
import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO, Probe, Proc
from helpers.service import call_service
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from omx_control import laws, metrics, stability
from omx_control.model import load_robot
from omx_control.nodes.controller import DEFAULT_COMMAND_TOPIC
from omx_control.ros.runtime import LATCHED_QOS, SENSOR_QOS, joint_state, stamp_to_ns
from omx_sim_driver.driver import DriverConfig, DriverCore
from omx_sim_driver.node import ROS2_CONTROL_COMMAND_TOPIC, ROS2_CONTROL_RATE_HZ, ROS2_CONTROL_STATE_JOINTS

ROBOT = load_robot("omx_x")
NAMES = list(ROBOT.joint_names)
BIN = Path(sys.executable).parent
GAINS = REPO / "config" / "gains"
TUNED = GAINS / "tuned_ise_100hz.yaml"
CONTROLLERS_YAML = REPO / "config" / "ros2_control" / "omx_effort_controllers.yaml"
LAUNCH = REPO / "launch" / "real_arm.launch.py"
STEP = np.array([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4])   # seed 000's π/4 step (URDF angles)
RATE = 100


def start(tmp_path, tag, executable, *args):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return Proc([str(BIN / executable), *map(str, args)], tmp_path, env, tag)


def gains(path):
    params = yaml.safe_load(path.read_text())
    params = params.get("/**/pdgc_controller") or params["pdgc_controller"]
    return np.array(params["ros__parameters"]["kp"]), np.array(params["ros__parameters"]["kd"])


def declared_parameters(source):
    """Names a node module declares with runtime.declare(self, "name", ...)."""
    return set(re.findall(r'declare\(self, "([a-z_]+)"', source.read_text()))


class StandInLoop:
    """The simulated ros2_control stack (driver, interface ros2_control) + our controller (forward_effort) + a probe
    recording joint_states and the commands; goals from the probe."""

    def __init__(self, tmp_path, gain_file=TUNED, mode="lockstep", controller_args=(), driver_args=()):
        self.probe = Probe("r2c_probe")
        self.driver = self.controller = None
        try:
            node = self.probe.node
            self.states = self.probe.collect("joint_states", JointState, 100000)
            self.commands = self.probe.collect(DEFAULT_COMMAND_TOPIC, Float64MultiArray, 100000)
            self.diagnostics = self.probe.collect("diagnostics", DiagnosticArray, 100)
            self.references = self.probe.collect("reference", JointState, 100000)
            self.goal_pub = node.create_publisher(JointState, "goal", LATCHED_QOS)
            self.driver = start(tmp_path, "driver", "omx_driver", "--ros-args", "-p", "interface:=ros2_control",
                                "-p", f"mode:={mode}", "-p", "command_timeout:=2.0", *driver_args)
            assert self.probe.wait_until(lambda: len(self.states) > 0, 60.0), self.driver.stderr
            self.controller = start(tmp_path, "controller", "omx_controller", "--ros-args",
                                    "-p", "command_interface:=forward_effort", "--params-file", gain_file,
                                    *controller_args)
            assert self.probe.wait_for_subscribers(self.goal_pub, timeout=60.0), self.controller.stderr
            assert self.probe.wait_until(lambda: len(self.commands) > 10, 60.0), self.logs()
        except BaseException:
            self.close()
            raise

    def logs(self):
        return "".join(p.stderr[-3000:] for p in (self.driver, self.controller) if p is not None)

    def close(self):
        codes = [p.stop() for p in (self.controller, self.driver) if p is not None]
        self.probe.close()
        return codes

    def now(self):
        return stamp_to_ns(self.states[-1].header.stamp) * 1e-9

    def run_for(self, seconds):
        t_start = self.now()
        assert self.probe.wait_until(lambda: self.now() >= t_start + seconds, 30.0 + 20 * seconds), self.logs()

    def arrays(self):
        """(t (N,), q (N, 4), dq (N, 4)) of the recorded states (one per stamp), the arm's joints picked by name."""
        by_stamp = {stamp_to_ns(m.header.stamp): m for m in list(self.states)}
        msgs = [by_stamp[k] for k in sorted(by_stamp)]
        index = [list(msgs[0].name).index(j) for j in NAMES]
        t = np.array([stamp_to_ns(m.header.stamp) * 1e-9 for m in msgs])
        return t, np.array([np.array(m.position)[index] for m in msgs]), \
            np.array([np.array(m.velocity)[index] for m in msgs])

    def loop_status(self, condition=lambda values: True, timeout=10.0):
        """The controller's latest diagnostics "pdgc_controller: loop" as {key: value} once `condition` holds."""
        def latest():
            for array in reversed(list(self.diagnostics)):
                for status in array.status:
                    if status.name.endswith(": loop"):
                        return {kv.key: kv.value for kv in status.values}
            return None
        assert self.probe.wait_until(lambda: latest() is not None and condition(latest()), timeout), latest()
        return latest()

    def reset_statistics(self):
        from std_srvs.srv import Trigger
        client = self.probe.node.create_client(Trigger, "/omx_driver/reset_statistics")
        assert client.wait_for_service(timeout_sec=10.0), "no ~/reset_statistics"
        assert call_service(client, Trigger.Request(), self.probe.wait_until).success
        self.diagnostics.clear()

    def bus_status(self):
        for array in reversed(list(self.diagnostics)):
            for status in array.status:
                if status.name.endswith(": bus"):
                    return {kv.key: kv.value for kv in status.values}
        return None


def step_indices(loop, seconds=3.0):
    """Seed 000's π/4 step sent once the arm rests on its held start; (indices over [t0, t0 + 1 s], t, q, t0) from the
    recorded states, t0 = the stamp of the first state the controller answered with the step as θd (its `reference`)."""
    def at_rest():       # back on the held first position after the sag of the first period (no command yet)
        recent = list(loop.states)[-20:]
        return len(recent) == 20 and all(np.abs(m.velocity).max() < 1e-4 for m in recent) and \
            all(np.abs(np.array(m.position) - np.array(recent[0].position)).max() < 1e-6 for m in recent)
    assert loop.probe.wait_until(at_rest, 60.0), loop.logs()
    loop.goal_pub.publish(joint_state(NAMES, 0, position=STEP))
    assert loop.probe.wait_until(lambda: any(np.allclose(m.position, STEP, atol=1e-12) for m in
                                             list(loop.references)[-5:]), 30.0), loop.logs()
    loop.run_for(seconds)
    t0 = next(stamp_to_ns(m.header.stamp) * 1e-9 for m in list(loop.references)
              if np.allclose(m.position, STEP, atol=1e-12))
    t, q, dq = loop.arrays()
    return metrics.performance_indices(t, STEP - q, de=-dq, t0=t0, tf=t0 + 1.0), t, q, t0


# --------------------------------------------------------------------------- the simulated stand-in, pure core
def test_a_forward_command_acts_one_period_after_the_state_it_answers():
    """The controller manager's cycle (read, update: the broadcaster publishes, the forward controller takes the
    newest message, write): the command answering state k is in force over period k+1 -> k+2, so state k+1 reports
    the command before it (effort = k_t × present current) and state k+2 this one."""
    core = DriverCore(DriverConfig(mode="lockstep", rate_hz=RATE))
    first, second = np.array([0.1, 0.2, 0.3, 0.4]), np.array([-0.1, 0.5, 0.0, 0.2])
    for command, expected_effort in ((first, np.zeros(4)), (second, first)):
        assert core.forward_command(command).answers
        core.advance()
        assert core.sample()[3] == pytest.approx(expected_effort, abs=1e-12)
        assert core.write_pending().reason is None
    core.advance()
    assert core.sample()[3] == pytest.approx(second, abs=1e-12)


@pytest.mark.parametrize("values, reason", [([0.1, 0.2, 0.3], "length mismatch"),
                                            ([0.1, float("nan"), 0.3, 0.4], "NaN or inf value"),
                                            ([0.1, 1e6, 0.3, 0.4], "absurd magnitude")])
def test_a_bad_forward_command_is_rejected_and_the_last_one_stays(values, reason):
    """A Float64MultiArray that is not 4 finite, sane values (N·m) is refused by reason; the registers keep the
    last valid command (zero-order hold)."""
    core = DriverCore(DriverConfig(mode="lockstep", rate_hz=RATE))
    core.forward_command(np.array([0.1, 0.2, 0.3, 0.4]))
    core.write_pending()
    outcome = core.forward_command(np.array(values))
    assert outcome.reason == reason and not outcome.answers
    assert core.write_pending() is None
    core.advance()
    assert core.sample()[3] == pytest.approx([0.1, 0.2, 0.3, 0.4], abs=1e-12)
    assert core.rejections[reason] == 1


# --------------------------------------------------------------------------- the loop over DDS
def test_stand_in_publishes_the_broadcaster_joints_at_100_hz_with_the_gripper_at_zero(tmp_path):
    """joint_states of the stand-in: joint1..joint4 and gripper_left_joint in the order of ROBOTIS'
    omx.ros2_control.xacro, stamps 10 ms apart (update_rate 100), the gripper at position, velocity and effort 0;
    the controller's diagnostics name the interface and topic, and the extra joint as ignored."""
    loop = StandInLoop(tmp_path)
    try:
        loop.run_for(0.5)
        msgs = list(loop.states)[-20:]
        values = loop.loop_status(lambda v: v["ignored_joints"] != "[]")
    finally:
        assert loop.close() == [0, 0]
    assert all(list(m.name) == list(ROS2_CONTROL_STATE_JOINTS) for m in msgs)
    steps = np.diff([stamp_to_ns(m.header.stamp) for m in msgs])
    assert set(steps[steps > 0].tolist()) == {10_000_000}
    assert all(m.position[4] == 0.0 and m.velocity[4] == 0.0 and m.effort[4] == 0.0 for m in msgs)
    assert values["command_interface"] == "forward_effort"
    assert values["command_topic"] == "/effort_controller/commands"
    assert values["ignored_joints"] == "['gripper_left_joint']"


def test_step_reaches_its_goal_at_the_ros2_control_rate_with_tuned_gains(tmp_path):
    """tuned_ise_100hz.yaml in the stand-in loop (lockstep, 100 Hz, commands one period late): the π/4 step settles
    within 1e-3 rad by 3 s and stays; its indices over [t0, t0 + 1 s] (t0: the first state answered with the step)
    as measured when the gains were chosen (README: IAE 1.138, ISE 0.714, ITAE 0.333, ITSE 0.160; the step starts
    from rest, so runs agree to ~1e-6). The controller measured the one period of delay and keeps the configured
    gains (stable there)."""
    loop = StandInLoop(tmp_path)
    try:
        got, t, q, t0 = step_indices(loop, seconds=3.5)
        values = loop.loop_status(lambda v: v["command_delay_periods"] != "unknown")
    finally:
        assert loop.close() == [0, 0]
    print("ros2_control stand-in, 100 Hz, tuned_ise_100hz:", {k: round(float(v), 4) for k, v in got.items()})
    late = t >= t0 + 3.0
    assert np.abs(STEP - q[late]).max() < 1e-3
    outside = np.flatnonzero(np.abs(STEP - q).max(axis=1) >= 1e-3)
    print(f"within 1e-3 rad for good from t0 + {t[outside[-1] + 1] - t0:.2f} s")
    for key, value in {"IAE": 1.138, "ISE": 0.714, "ITAE": 0.333, "ITSE": 0.160}.items():
        assert got[key] == pytest.approx(value, rel=0.02), (key, got[key])
    assert values["command_delay_periods"] == "1" and values["gains"] == "configured"
    assert values["answered_rate_hz"] == "100.0"


def test_paper_gains_are_flagged_unstable_at_the_ros2_control_rate(tmp_path):
    """Seed 000's Table III ISE gains at 100 Hz: the controller's sample-rate check says UNSTABLE — at the measured
    timing (commands one period late: spectral radius 4.5-6.5 where the arm is then), or before the delay is known
    (21-46 without it) — and, with fallback_gains on, switches to gains stable there."""
    loop = StandInLoop(tmp_path, gain_file=GAINS / "paper_ise.yaml")
    try:
        assert loop.controller.wait_for_output("switched to fallback gains", 20.0, stream="stderr"), loop.logs()
        log = loop.controller.stderr
    finally:
        assert loop.close() == [0, 0]
    line = next(text for text in log.splitlines() if "PD gains UNSTABLE at 100 Hz" in text)
    print(line)
    radius = float(re.search(r"spectral radius ([0-9.]+)", line).group(1))
    # the verdict comes at the first check whose rate is judged: with the delay measured by then ("commands 1.00
    # period late", ρ 4.5-6.5 by pose) or not yet (judged without it, ρ 21-46: seen once in five full runs)
    assert radius > 2.0
    late = re.search(r"commands ([0-9.]+) periods? late", line)
    assert late is None or float(late.group(1)) == 1.0, line
    kp, kd = gains(GAINS / "paper_ise.yaml")
    assert stability.check_sample_rate(ROBOT, np.zeros(4), kp, kd, RATE, delay=1).spectral_radius > 1.0


def test_realtime_stand_in_answers_the_states_and_holds_a_goal(tmp_path):
    """The stand-in in realtime (wall clock, 100 Hz): nearly every published state is answered (a command counts as
    the answer to the newest published sample), and a goal of ±0.3 rad on every joint is reached within 1e-3 rad
    (the gains are soft: ~3 s)."""
    goal = np.array([0.3, -0.3, 0.3, -0.3])
    loop = StandInLoop(tmp_path, mode="realtime")
    try:
        loop.reset_statistics()              # the states published while the controller started are not counted
        loop.goal_pub.publish(joint_state(NAMES, 0, position=goal))
        loop.run_for(5.0)
        _, q, _ = loop.arrays()
        assert loop.probe.wait_until(lambda: loop.bus_status() is not None
                                     and int(loop.bus_status()["answered_samples"]) > 200, 10.0), loop.logs()
        bus = loop.bus_status()
    finally:
        assert loop.close() == [0, 0]
    print("realtime stand-in:", {k: bus[k] for k in ("answered_samples", "unanswered_fraction",
                                                     "answer_latency_p50_s", "answer_latency_p99_s")})
    assert bus["interface"] == "ros2_control" and bus["command_topics"] == "/effort_controller/commands"
    assert float(bus["unanswered_fraction"]) < 0.05
    assert np.abs(goal - q[-1]).max() < 1e-3


@pytest.mark.parametrize("names", [
    ["gripper_left_joint", "joint1", "joint2", "joint3", "joint4"],              # sorted, as older broadcasters did
    ["joint3", "gripper_left_joint", "joint1", "joint4", "gripper_right_joint", "joint2"],   # any order, the mimic
], ids=["sorted", "shuffled_with_mimic"])
def test_states_with_extra_and_reordered_joints_are_answered_in_joint_order(tmp_path, names):
    """joint_states carrying the gripper joints, in another order than `joints`: each state is answered with one
    Float64MultiArray of the law's torques in joint1..joint4 order (pdgc holding the first position:
    u = G(θ) + Kp (θ0 − θ) − Kd θ̇, the gripper's values ignored)."""
    proc = start(tmp_path, "controller", "omx_controller", "--ros-args", "-p", "command_interface:=forward_effort",
                 "--params-file", TUNED, "-p", "stale_timeout:=30.0", "-p", "fallback_gains:=false")
    probe = Probe("r2c_states")
    try:
        states = probe.node.create_publisher(JointState, "joint_states", SENSOR_QOS)
        commands = probe.collect(DEFAULT_COMMAND_TOPIC, Float64MultiArray, 1000)
        assert proc.wait_for_output("ready", 30.0, stream="stderr"), proc.stderr
        assert probe.wait_for_subscribers(states, timeout=20.0)
        rng = np.random.default_rng(13)
        q0 = np.array([0.1, -0.2, 0.3, -0.1])

        def send(q, dq):
            by_name = dict(zip(NAMES, q)) | {"gripper_left_joint": 0.01, "gripper_right_joint": 0.01}
            velocity = dict(zip(NAMES, dq)) | {"gripper_left_joint": 5.0, "gripper_right_joint": 5.0}
            states.publish(joint_state(names, probe.node.get_clock().now().nanoseconds,
                                       position=[by_name[n] for n in names], velocity=[velocity[n] for n in names]))

        # the first state sets the hold position; repeated until answered (a best-effort reader may miss the first)
        assert probe.retry_until(lambda: send(q0, np.zeros(4)), lambda: len(commands) > 0, 20.0), proc.stderr
        kp, kd = gains(TUNED)
        expected = []
        for _ in range(10):
            q, dq = q0 + 0.05 * rng.standard_normal(4), 0.2 * rng.standard_normal(4)
            expected.append(laws.saturate(laws.LAWS["pdgc"](ROBOT, q, dq, q0, np.zeros(4), np.zeros(4), kp, kd),
                                          4.0))
            count = len(commands)
            send(q, dq)
            assert probe.wait_until(lambda: len(commands) > count, 5.0), proc.stderr
        answers = [np.array(m.data) for m in list(commands)[-10:]]
    finally:
        probe.close()
        code = proc.stop()
    assert code == 0
    for got, want in zip(answers, expected):
        assert got == pytest.approx(want, abs=1e-12)
    assert "bad joint_states" not in proc.stderr


# --------------------------------------------------------------------------- files for a real install
def test_ros2_control_yaml_names_match_the_controller_and_the_stand_in():
    """config/ros2_control/omx_effort_controllers.yaml: controller_manager at ROBOTIS' 100 Hz with the
    joint_state_broadcaster and an effort_controllers/JointGroupEffortController whose name gives the controller's
    default command_topic and whose joints are the controller's `joints` in order."""
    config = yaml.safe_load(CONTROLLERS_YAML.read_text())
    manager = config["controller_manager"]["ros__parameters"]
    assert manager["update_rate"] == ROS2_CONTROL_RATE_HZ == RATE
    assert manager["joint_state_broadcaster"]["type"] == "joint_state_broadcaster/JointStateBroadcaster"
    groups = [name for name, value in manager.items()
              if isinstance(value, dict) and value.get("type") == "effort_controllers/JointGroupEffortController"]
    assert groups == ["effort_controller"]
    assert f"/{groups[0]}/commands" == DEFAULT_COMMAND_TOPIC == ROS2_CONTROL_COMMAND_TOPIC
    assert config["effort_controller"]["ros__parameters"]["joints"] == NAMES
    assert set(ROS2_CONTROL_STATE_JOINTS) - set(NAMES) == {"gripper_left_joint"}


def test_real_arm_launch_names_match_the_parameters():
    """launch/real_arm.launch.py (parsed, launch is not installed here): the parameters it gives omx_controller are
    ones the controller declares, with command_interface forward_effort on the YAML's effort controller topic and
    the controller's joints; the controllers it spawns are the YAML's; every LaunchConfiguration it reads is
    declared; its default gains file exists and is stable at 100 Hz with one period of command delay."""
    source = LAUNCH.read_text()
    tree = ast.parse(source)
    constants = {node.targets[0].id: ast.literal_eval(node.value) for node in tree.body
                 if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name)
                 and isinstance(node.value, (ast.Constant, ast.List))}
    constants["COMMAND_TOPIC"] = f"/{constants['EFFORT_CONTROLLER']}/commands"
    declared = {call.args[0].value for call in ast.walk(tree) if isinstance(call, ast.Call)
                and getattr(call.func, "id", "") == "DeclareLaunchArgument"}
    used = {call.args[0].value for call in ast.walk(tree) if isinstance(call, ast.Call)
            and getattr(call.func, "id", "") == "LaunchConfiguration"}
    assert used <= declared, used - declared
    controller_call = next(call for call in ast.walk(tree) if isinstance(call, ast.Call)
                           and getattr(call.func, "id", "") == "Node"
                           and any(k.arg == "executable" and k.value.value == "omx_controller" for k in call.keywords))
    params = next(k.value for k in controller_call.keywords if k.arg == "parameters")
    overrides = next(item for item in params.elts if isinstance(item, ast.Dict))
    keys = [key.value for key in overrides.keys]
    assert set(keys) <= declared_parameters(REPO / "omx_control" / "nodes" / "controller.py"), keys
    literal = {key.value: value for key, value in zip(overrides.keys, overrides.values)}
    assert literal["command_interface"].value == "forward_effort"
    assert constants[literal["command_topic"].id] == DEFAULT_COMMAND_TOPIC
    assert constants[literal["joints"].id] == NAMES
    config = yaml.safe_load(CONTROLLERS_YAML.read_text())["controller_manager"]["ros__parameters"]
    spawner = next(call for call in ast.walk(tree) if isinstance(call, ast.Call)
                   and any(k.arg == "executable" and k.value.value == "spawner" for k in call.keywords))
    arguments = next(k.value for k in spawner.keywords if k.arg == "arguments").elts
    spawned = [constants[a.id] if isinstance(a, ast.Name) else a.value for a in arguments[:2]]
    assert spawned[:2] == ["joint_state_broadcaster", "effort_controller"] and all(s in config for s in spawned[:2])
    default_gains = next(call for call in ast.walk(tree) if isinstance(call, ast.Call)
                         and getattr(call.func, "id", "") == "DeclareLaunchArgument" and call.args[0].value == "gains")
    gain_file = GAINS / (next(k.value.value for k in default_gains.keywords if k.arg == "default_value") + ".yaml")
    kp, kd = gains(gain_file)
    for s in (0.0, 0.5, 1.0):
        assert stability.check_sample_rate(ROBOT, s * STEP, kp, kd, RATE, delay=1).stable


def test_driver_parameters_of_the_stand_in_are_declared():
    """The stand-in's parameter names the tests and README use are what the driver declares."""
    assert {"interface", "command_topic", "state_joints", "rate", "mode"} <= \
        declared_parameters(REPO / "omx_sim_driver" / "node.py")


@pytest.mark.parametrize("args, message", [
    (("-p", "interface:=ros2_control", "-p", "state_joints:=[joint1, joint1, joint2, joint3, joint4]"),
     "state_joints ['joint1', 'joint1', 'joint2', 'joint3', 'joint4']: expected each of"),
    (("-p", "interface:=ros2_control", "-p", "state_joints:=[joint1, joint2, gripper_left_joint]"),
     "expected each of ['joint1', 'joint2', 'joint3', 'joint4'] once"),
    (("-p", "interface:=ethercat"), "interface 'ethercat': expected dynamixel | ros2_control"),
], ids=["duplicate", "missing arm joint", "unknown interface"])
def test_stand_in_refuses_a_bad_configuration_in_one_line(tmp_path, args, message):
    """A state_joints list without every arm joint once, or an unknown interface: exit 2 with one line naming it."""
    proc = start(tmp_path, "driver", "omx_driver", "--ros-args", *args)
    assert proc.wait(60.0) == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
