"""`omx_tuner --apply [NODE]`: load tuned gains into a running controller through its parameter service (the
"tuner node" of the design), after the controller's own sample-rate check (omx_control.stability).

The rate checked is the controller's: the median stamp step of `joint_states` heard for up to 1 s (what the
controller itself measures), or the tuning rate when no sample arrives. The gains must be stable at that rate
at the step's start, middle and goal poses and at the arm's current pose; otherwise the gains are refused with
the reason, unless `force`.
"""
from __future__ import annotations

import time

import numpy as np


def measured_rate(node, topic="joint_states", listen_s=1.0):
    """(rate Hz or None, last position (n,) or None) from the stamps of `topic` heard for listen_s."""
    import rclpy
    from sensor_msgs.msg import JointState
    stamps, last = [], {}

    def on_msg(msg):
        stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        last["q"] = np.asarray(msg.position, dtype=float)

    sub = node.create_subscription(JointState, topic, on_msg, 100)
    end = time.monotonic() + listen_s
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_subscription(sub)
    steps = np.diff(np.unique(stamps))
    rate = float(1.0 / np.median(steps)) if len(steps) >= 8 and np.median(steps) > 0 else None
    return rate, last.get("q")


def check_gains(task, kp, kd, rate_hz, current_q=None):
    """(stable, message): omx_control.stability.check_sample_rate at start, middle, goal (and the current pose)."""
    from omx_control import stability
    from omx_control.model import load_robot
    robot = load_robot(task.robot)
    q0 = np.asarray(task.q0, dtype=float)
    poses = {"start": q0, "mid": 0.5 * (q0 + task.goal), "goal": task.goal}
    if current_q is not None and current_q.shape == q0.shape:
        poses["current"] = current_q
    for name, q in poses.items():
        check = stability.check_sample_rate(robot, q, kp, kd, rate_hz, law=task.law, delay=task.delay_periods)
        if not check.stable:
            return False, f"at the {name} pose: {check.message(robot.joint_names)}"
    return True, f"stable at {rate_hz:.0f} Hz at the {', '.join(poses)} poses"


def apply_to_node(node_name: str, kp, kd, task, force: bool = False, timeout_s: float = 10.0) -> str:
    """Set kp, kd (and control_law) on `node_name`; returns a one-line report, RuntimeError with the reason."""
    import rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    name = node_name if node_name.startswith("/") else "/" + node_name
    from omx_control.ros.transport import configure
    configure()                       # UDPv4, as the nodes (omx_control/ros/transport.py)
    rclpy.init()
    node = rclpy.create_node("omx_tuner_apply")
    try:
        rate, current = measured_rate(node)
        checked_rate = rate if rate is not None else task.rate_hz
        stable, why = check_gains(task, np.asarray(kp, float), np.asarray(kd, float), checked_rate, current)
        source = "measured on joint_states" if rate is not None else "the tuning rate (no joint_states heard)"
        if not stable and not force:
            raise RuntimeError(f"refused: gains unstable at {checked_rate:.0f} Hz ({source}) {why} "
                               f"(--force to apply anyway)")
        client = node.create_client(SetParameters, f"{name}/set_parameters")
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise RuntimeError(f"no parameter service {name}/set_parameters within {timeout_s:.0f} s")

        def array(values):
            return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                  double_array_value=[float(v) for v in values])
        request = SetParameters.Request(parameters=[
            Parameter(name="control_law", value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                               string_value=task.law)),
            Parameter(name="kp", value=array(kp)), Parameter(name="kd", value=array(kd))])
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
        if not future.done() or future.result() is None:
            raise RuntimeError(f"{name}/set_parameters did not answer within {timeout_s:.0f} s")
        failed = [r.reason for r in future.result().results if not r.successful]
        if failed:
            raise RuntimeError(f"{name} rejected the gains: {'; '.join(failed)}")
        verdict = why if stable else f"FORCED although unstable: {why}"
        return f"applied to {name}: kp {np.round(kp, 4).tolist()} kd {np.round(kd, 4).tolist()} ({verdict})"
    finally:
        node.destroy_node()
        rclpy.shutdown()
