"""`omx_goal`: bad input -> exit 2 with one line, timeouts -> 1, settled -> 0, Ctrl-C -> clean."""
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_controller_driver import GAINS, ROBOT, Loop

from omx_control.nodes import goal as goal_cli

BIN = Path(sys.executable).parent


def omx_goal(*args, timeout=60, loop=None):
    """Run omx_goal (on the loop's private ROS domain when given)."""
    return subprocess.run([str(BIN / "omx_goal"), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=loop.env if loop is not None else None)


def test_help_lists_the_three_goal_forms():
    result = omx_goal("--help")
    assert result.returncode == 0
    for form in ("omx_goal joint", "omx_goal pose", "omx_goal trajectory", "Exit status"):
        assert form in result.stdout


@pytest.mark.parametrize("args, message", [
    (("joint", 0.1, 0.2, 0.3), "3 joint angles given, expected 4"),
    (("joint", 0.0, 0.0, 1.6, 0.0), "joint3 = 1.6 rad outside its limits"),
    (("joint", 0.0, 0.0, 0.0, "abc"), "invalid float value: 'abc'"),
    (("pose", 0.6, 0.0, 0.1, 0.0), "target out of reach"),
    (("trajectory", "1.0:0,0,0"), "3 angles, expected 4"),
    (("trajectory", "1.0:0,0,0,0", "0.5:0,0,0,0"), "strictly increasing"),
    (("joint", 0, 0, 0, 0, "--tolerance", "-1"), "--tolerance -1.0: expected > 0"),
    (("spin", 1), "invalid choice: 'spin'"),
])
def test_bad_input_exits_2_with_one_line(args, message, capsys):
    """Checked before any ROS start-up (in-process here: main() exits before rclpy.init)."""
    with pytest.raises(SystemExit) as stop:
        goal_cli.main([str(a) for a in args])
    assert stop.value.code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("omx_goal: error:") and message in lines[0], lines


def test_bad_input_as_a_process_prints_one_line_and_exits_2():
    result = omx_goal("joint", 0.1, 0.2, 0.3)
    assert result.returncode == 2
    assert result.stderr.strip() == ("omx_goal: error: 3 joint angles given, expected 4 "
                                     "(joint1, joint2, joint3, joint4)")


def test_no_controller_times_out_with_exit_1():
    started = time.monotonic()
    result = omx_goal("joint", 0.1, 0.1, 0.1, 0.1, "--timeout", 1.0)
    assert result.returncode == 1
    assert "no controller subscribed to 'goal' within 1 s" in result.stderr
    assert time.monotonic() - started < 20


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    lp = Loop(tmp_path_factory.mktemp("goal_loop"), ("--params-file", GAINS / "paper_ise.yaml"),
              record_references=False)
    yield lp
    assert lp.close() == [0, 0]


def settled_sample(loop, result):
    """The joint_states sample at which omx_goal declared the arm settled (its stdout names the
    stamp), once this test's probe has recorded it (the probe may lag behind on a busy machine)."""
    assert result.returncode == 0, result.stderr
    match = re.search(r"settled, error \S+ at sample (\S+) s", result.stdout)
    assert match, result.stdout
    stamp = float(match.group(1))
    assert loop.probe.wait_until(lambda: loop.now() >= stamp, 30.0)
    t, q, _ = loop.arrays(stamp - 2e-3, stamp + 2e-3)  # that sample, or a neighbour if dropped
    assert len(t) > 0
    return q[np.argmin(np.abs(t - stamp))]


def test_joint_goal_wait_exits_0_when_settled(loop):
    goal = np.array([0.785, -0.785, -0.785, -0.785])
    result = omx_goal("joint", *goal, "--wait", "--tolerance", 1e-3, "--timeout", 30, loop=loop)
    assert np.abs(settled_sample(loop, result) - goal).max() <= 1e-3


def test_pose_goal_wait_exits_0_within_1mm(loop):
    target = np.array([0.18, -0.06, 0.12])
    result = omx_goal("pose", *target, 0.5, "--wait", "--tolerance", 1e-3, "--timeout", 30,
                      loop=loop)
    assert np.linalg.norm(ROBOT.fk(settled_sample(loop, result))[0] - target) <= 1e-3


def test_trajectory_wait_exits_0_at_the_last_point(loop):
    result = omx_goal("trajectory", "0.5:0.2,0.1,0.1,0.1", "1.0:0.3,-0.2,0.2,0.0", "--wait",
                      "--timeout", 30, loop=loop)
    assert np.abs(settled_sample(loop, result) - [0.3, -0.2, 0.2, 0.0]).max() <= 1e-3


def test_wait_times_out_with_exit_1_when_the_arm_cannot_settle(loop):
    """Plain PD leaves a gravity offset of ~0.02 rad: a 1e-4 rad tolerance is never met."""
    loop.set(control_law="pd")
    try:
        result = omx_goal("joint", 0.2, 0.3, 0.2, -0.5, "--wait", "--tolerance", 1e-4,
                          "--timeout", 6, loop=loop)
    finally:
        loop.set(control_law="pdgc")
    assert result.returncode == 1
    assert "not settled within 0.0001 after 6 s" in result.stderr


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl_c", "sigterm"])
def test_ctrl_c_while_waiting_exits_0_without_a_traceback(loop, signum):
    """README (omx_goal section) and omx_goal's docstring: Ctrl-C (and SIGTERM) stop cleanly with exit 0
    (DESIGN §3 allows 130 or 0; the README promises 0). The signal arrives while --wait is watching: the goal
    has reached the controller (the arm is moving to it) and 1e-12 rad is never met."""
    goal = np.array([0.1, 0.1, 0.1, 0.1]) if signum == signal.SIGINT else np.array([-0.1, 0.2, 0.0, 0.1])
    proc = subprocess.Popen([str(BIN / "omx_goal"), "joint", *map(str, goal), "--wait",
                             "--tolerance", "1e-12", "--timeout", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=loop.env)
    try:
        # positive event: the arm is within 0.05 rad of this goal, so omx_goal has published it and is waiting
        assert loop.probe.wait_until(
            lambda: np.abs(np.array(loop.states[-1].position) - goal).max() < 0.05, 40.0)
        assert proc.poll() is None
    finally:
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "settled" not in out
