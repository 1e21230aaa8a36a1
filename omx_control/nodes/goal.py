"""`omx_goal`: send the controller a goal, optionally wait until the arm settles there.

    omx_goal joint Q1 Q2 Q3 Q4 [--wait] [--tolerance 1e-3] [--timeout 5]      joint angles, rad
    omx_goal pose X Y Z PITCH [--elbow up|down] [--wait] [...]                 world frame, m / rad
    omx_goal trajectory T:Q1,Q2,Q3,Q4 [T:...] [--wait] [...]                   points at T s, rad

`joint` publishes `goal` (JointState), `pose` publishes `goal_pose` (PoseStamped, frame world,
orientation = yaw towards the target, then the pitch: DESIGN §4), `trajectory` publishes
`trajectory` (JointTrajectory; the arm rests at every point: velocities and accelerations 0).
Goals are checked with the robot model first (joint limits, IK reachability).

--wait: watch joint_states until every joint is within --tolerance (rad; for `pose`, the end
effector within --tolerance m by FK) with |θ̇| < 10·tolerance per second, for 50 ms of samples.
Exit status: 0 sent (or settled with --wait), 1 timeout (no controller subscribed, or not settled
within --timeout s), 2 bad input, 0 on Ctrl-C (clean stop).
"""
from __future__ import annotations

import argparse
import math
import sys
import time

from omx_control.ros import runtime  # first: covers Ctrl-C during the imports below
from omx_control.ros.runtime import joint_state, request_exit
from omx_control.cli.args import OneLineParser

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped
from rclpy.duration import Duration as RclDuration
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from omx_control.joint_io import JointInputError, JointOrder
from omx_control.model import load_robot

PROGRAM = "omx_goal"
SETTLE_WINDOW_S = 0.05
CONTROLLER_GRACE_S = 3.0     # s: then a goal goes to whatever reads the topic (a controller named otherwise)


def build_parser():
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--wait", action="store_true", help="wait until the arm settles at the goal")
    common.add_argument("--tolerance", type=float, default=1e-3,
                        help="settling tolerance: rad (joint, trajectory) or m (pose); default 1e-3")
    common.add_argument("--timeout", type=float, default=5.0,
                        help="seconds to wait for a controller / for settling (default 5)")
    common.add_argument("--robot", default="omx_x", help="robot model used to check the goal")
    parser = OneLineParser(prog=PROGRAM, formatter_class=argparse.RawDescriptionHelpFormatter,
                     description="Send a goal to the pdgc_controller (DESIGN §3-4).",
                     epilog=__doc__.split("\n\n", 1)[1])
    sub = parser.add_subparsers(dest="kind", required=True, parser_class=OneLineParser)
    joint = sub.add_parser("joint", parents=[common], help="joint goal (rad)")
    joint.add_argument("q", type=float, nargs="+", help="joint angles, rad, in the robot's order")
    pose = sub.add_parser("pose", parents=[common], help="Cartesian goal (m, rad)")
    pose.add_argument("xyz_pitch", type=float, nargs=4, metavar="X Y Z PITCH",
                      help="end-effector position (m, frame world) and pitch (rad, + tilts down)")
    pose.add_argument("--elbow", choices=("up", "down"), default="up",
                      help="IK branch used to check reachability (the controller uses its own)")
    traj = sub.add_parser("trajectory", parents=[common], help="trajectory of rest points")
    traj.add_argument("points", nargs="+", metavar="T:Q1,Q2,...",
                      help="time from start (s) and joint angles (rad) of each point")
    return parser


def parse_points(texts, n):
    """'T:q1,...,qn' strings -> (times list, positions list); ValueError naming the bad one."""
    times, positions = [], []
    for text in texts:
        try:
            t_text, q_text = text.split(":", 1)
            t = float(t_text)
            q = [float(v) for v in q_text.split(",")]
        except ValueError:
            raise ValueError(f"trajectory point {text!r}: expected T:Q1,...,Q{n}") from None
        if len(q) != n:
            raise ValueError(f"trajectory point {text!r}: {len(q)} angles, expected {n}")
        times.append(t)
        positions.append(q)
    if any(b <= a for a, b in zip(times, times[1:])) or times[0] <= 0.0:
        raise ValueError(f"trajectory times {times}: expected > 0 and strictly increasing")
    return times, positions


def check_goal(robot, args):
    """(joint goal q (n,) or None, pose target (3,) or None, message); ValueError if bad."""
    if not (args.tolerance > 0 and math.isfinite(args.tolerance)):
        raise ValueError(f"--tolerance {args.tolerance}: expected > 0")
    if not (args.timeout > 0 and math.isfinite(args.timeout)):
        raise ValueError(f"--timeout {args.timeout}: expected > 0 s")
    names = list(robot.joint_names)
    if args.kind == "joint":
        q = np.array(args.q, dtype=float)
        if q.size != robot.n:
            raise ValueError(f"{q.size} joint angles given, expected {robot.n} ({', '.join(names)})")
        _check_limits(robot, q, "goal")
        return q, None, joint_state(names, 0, position=q)
    if args.kind == "pose":
        x, y, z, pitch = args.xyz_pitch
        target = np.array([x, y, z])
        if not np.all(np.isfinite(args.xyz_pitch)):
            raise ValueError("pose values must be finite")
        robot.ik(target, pitch, elbow=args.elbow)  # ValueError naming why if unreachable
        msg = PoseStamped()
        msg.header.frame_id = "world"
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
        yaw = math.atan2(y, x) if math.hypot(x, y) > 1e-9 else 0.0
        # q = Rz(yaw) · Ry(pitch)
        cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
        o = msg.pose.orientation
        o.w, o.x, o.y, o.z = cy * cp, -sy * sp, cy * sp, sy * cp
        return None, target, msg
    times, positions = parse_points(args.points, robot.n)
    for q in positions:
        _check_limits(robot, np.array(q), "trajectory point")
    msg = JointTrajectory()
    msg.joint_names = names
    for t, q in zip(times, positions):
        point = JointTrajectoryPoint()
        point.positions = [float(v) for v in q]
        point.velocities = [0.0] * robot.n
        point.accelerations = [0.0] * robot.n
        sec = int(math.floor(t))
        point.time_from_start = Duration(sec=sec, nanosec=int(round((t - sec) * 1e9)))
        msg.points.append(point)
    return np.array(positions[-1]), None, msg


def _check_limits(robot, q, what):
    for i, name in enumerate(robot.joint_names):
        if not (robot.lower[i] <= q[i] <= robot.upper[i]) or not math.isfinite(q[i]):
            raise ValueError(f"{what}: {name} = {q[i]} rad outside its limits "
                             f"[{robot.lower[i]:.4f}, {robot.upper[i]:.4f}] rad")


class GoalCli(Node):
    """Publishes one goal, then (with --wait) watches joint_states until settled or timeout."""

    NODE_NAME = "omx_goal"

    def __init__(self, args, robot, q_goal, target, msg):
        super().__init__(self.NODE_NAME)
        self.args, self.robot, self.q_goal, self.target, self.msg = args, robot, q_goal, target, msg
        topic, kind = {"joint": ("goal", JointState), "pose": ("goal_pose", PoseStamped),
                       "trajectory": ("trajectory", JointTrajectory)}[args.kind]
        self.topic = topic
        self.pub = self.create_publisher(kind, topic, runtime.LATCHED_QOS)
        self.order = JointOrder(robot.joint_names, ignore_extra=True)   # e.g. a gripper beside the arm
        self.started = time.monotonic()
        self.sent_at = None
        self.settled_since = None
        self.last_error = None
        if args.wait:
            self.create_subscription(JointState, "joint_states", self.on_state, runtime.SENSOR_QOS)

    def _controller_matched(self, now) -> bool:
        """Publish once every reader the graph shows on the topic has matched this publisher and one of them is a
        controller's (node name ending in "controller"; after CONTROLLER_GRACE_S any reader will do, for a
        controller renamed otherwise). The controller reads goals volatile (runtime.GOAL_QOS), so a goal sent
        when only a recorder had matched (`omx_recorder`, `ros2 bag record`) would never reach it."""
        matched = self.pub.get_subscription_count()
        if matched == 0:
            return False
        readers = self.get_subscriptions_info_by_topic(self.pub.topic_name)
        if matched < len(readers):
            return False                         # discovered, not matched yet
        return any(r.node_name.endswith("controller") for r in readers) or now - self.started > CONTROLLER_GRACE_S

    def on_spin(self):
        now = time.monotonic()
        if self.sent_at is None:
            if self._controller_matched(now):
                if self.args.kind != "trajectory":  # a trajectory stamped 0 starts on arrival
                    self.msg.header.stamp = self.get_clock().now().to_msg()
                self.pub.publish(self.msg)
                self.pub.wait_for_all_acked(RclDuration(seconds=1.0))
                self.sent_at = now
                self.matched_at_send = self.pub.get_subscription_count()
                if not self.args.wait:
                    request_exit(0)
            elif now - self.started > self.args.timeout:
                print(f"{PROGRAM}: no controller subscribed to '{self.topic}' within "
                      f"{self.args.timeout:g} s", file=sys.stderr, flush=True)
                request_exit(1)
            return
        matched = self.pub.get_subscription_count()
        if matched > self.matched_at_send:
            # a reader that matched after the goal went out (a controller discovered late, beside a recorder that
            # was first): it reads goals volatile and never saw it, so it is sent again (readers that had it get a
            # duplicate of the same goal: the same target)
            self.pub.publish(self.msg)
        self.matched_at_send = matched
        if now - self.sent_at > self.args.timeout:
            detail = f" (last error {self.last_error:.3g})" if self.last_error is not None else \
                " (no joint_states received)"
            print(f"{PROGRAM}: not settled within {self.args.tolerance:g} after "
                  f"{self.args.timeout:g} s{detail}", file=sys.stderr, flush=True)
            request_exit(1)

    def on_state(self, msg):
        if self.sent_at is None:
            return
        try:
            q = self.order.order(msg.name, msg.position, field="position")
            dq = self.order.order(msg.name, msg.velocity, field="velocity")
        except JointInputError:
            return
        if self.target is not None:
            error = float(np.linalg.norm(self.robot.fk(q)[0] - self.target))
        else:
            error = float(np.abs(q - self.q_goal).max())
        self.last_error = error
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        calm = float(np.abs(dq).max()) < 10.0 * self.args.tolerance
        if error <= self.args.tolerance and calm:
            if self.settled_since is None:
                self.settled_since = stamp
            elif stamp - self.settled_since >= SETTLE_WINDOW_S:
                print(f"{PROGRAM}: settled, error {error:.3g} at sample {stamp:.6f} s", flush=True)
                request_exit(0)
        else:
            self.settled_since = None


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    own = remove_ros_args(args=[PROGRAM] + argv)[1:]
    args = build_parser().parse_args(own)
    try:
        robot = load_robot(args.robot)
        q_goal, target, msg = check_goal(robot, args)
    except (ValueError, OSError) as exc:
        print(f"{PROGRAM}: error: {' '.join(str(exc).split())}", file=sys.stderr, flush=True)
        sys.exit(2)
    ros_args = [PROGRAM] + argv
    code = runtime.run_node(lambda: GoalCli(args, robot, q_goal, target, msg), ros_args,
                            executor="single", name=PROGRAM, spin_timeout=0.02)
    sys.exit(code)


if __name__ == "__main__":
    main()
