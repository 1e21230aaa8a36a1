"""An outside node flooding every input topic of the driver and the controller with malformed messages (issue 11).

    python test/helpers/flood.py [--rate 100] [--duration 1.0] [--topics joint_states goal_current ...]

Per topic, `--rate` × `--duration` messages (a fixed count), paced at `--rate` messages/s and cycling through that
topic's malformed kinds (below); when the host falls behind, the flood sends the late rounds back to back (a
harsher flood, never a smaller one) and the summary's "seconds" says how long it took. The messages are
serialized once up front and published as bytes, so the flood process itself costs little.
Nothing it sends is a usable message: each kind must be refused by the node that reads it. It waits until
every topic has a subscriber (with --go-on-stdin it then prints ``flood: ready`` and waits for a line on
stdin), prints ``flood: start`` and, when done, one JSON line ``flood: {...}`` with the
count sent per topic and kind (with --go-on-stdin it then waits for a second line, so that a measurement of the
flood ends before the graph change of this node leaving), then exits 0.

Kinds (JointState topics: joint_states, goal_current, goal_effort, goal): NaN / inf values, an unknown, a
duplicate, an empty or a 5000-character name, 1000 joints, 65 joints, names and values of different lengths,
no names with values, an empty message, absurd magnitudes (1e9), a 5000-character frame_id, and raw bytes:
empty, the header only, truncated, random, a huge sequence count, another representation's header with
garbage. goal_pose (PoseStamped): NaN position, frame 'camera', out of reach, a zero quaternion, a
5000-character frame_id, garbage bytes. trajectory (JointTrajectory): no points, unknown joints, NaN, times not
increasing, a point with 3 positions for 4 joints, positions outside the joint limits, 1000 joints, 10000 points
(~0.5 MB) with a NaN in the last, garbage bytes.
"""
import argparse
import json
import math
import os
import sys
import time
from collections import Counter

import numpy as np

NAMES = ["joint1", "joint2", "joint3", "joint4"]
JOINT_STATE_TOPICS = ("joint_states", "goal_current", "goal_effort", "goal")
TOPICS = JOINT_STATE_TOPICS + ("goal_pose", "trajectory")


def joint_state_kinds(topic):
    """(kind, bytes) of malformed JointStates for `topic` (positions for joint_states / goal, efforts else)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    field = "position" if topic in ("joint_states", "goal") else "effort"

    def msg(names, values, frame_id="", extra_velocity=True):
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
        m.header.frame_id = frame_id
        m.name = list(names)
        setattr(m, field, [float(v) for v in values])
        if field == "position" and extra_velocity:
            m.velocity = [0.0] * len(values)
        return serialize_message(m)

    valid_shape = msg(NAMES, [0.0] * 4)
    rng = np.random.default_rng(11)
    huge_count = bytearray(valid_shape)
    huge_count[20:24] = (2**32 - 1).to_bytes(4, "little")
    kinds = {
        "nan": msg(NAMES, [0.0, math.nan, 0.0, 0.0]),
        "inf": msg(NAMES, [0.0, 0.0, -math.inf, 0.0]),
        "unknown name": msg(["joint1", "joint2", "joint3", "wrist"], [0.0] * 4),
        "duplicate name": msg(["joint1", "joint1", "joint3", "joint4"], [0.0] * 4),
        "empty name": msg(["joint1", "", "joint3", "joint4"], [0.0] * 4),
        "5000-character name": msg(["j" * 5000, "joint2", "joint3", "joint4"], [0.0] * 4),
        "1000 joints": msg([f"joint{i}" for i in range(1000)], np.zeros(1000)),
        "65 joints": msg([f"joint{i}" for i in range(65)], np.zeros(65)),
        "length mismatch": msg(NAMES, [0.0] * 3, extra_velocity=False),
        "values without names": msg([], [0.0] * 4),
        "empty message": msg([], []),
        "absurd magnitude": msg(NAMES, [1e9, 0.0, 0.0, 0.0]),
        "5000-character frame_id": msg(NAMES, [math.nan] * 4, frame_id="f" * 5000),
        "bytes: empty": b"",
        "bytes: header only": b"\x00\x01\x00\x00",
        "bytes: truncated": bytes(valid_shape[: len(valid_shape) // 2]),
        "bytes: random": rng.integers(0, 256, 200, dtype=np.uint8).tobytes(),
        "bytes: huge sequence count": bytes(huge_count),
        "bytes: big-endian garbage": b"\x00\x00\x00\x00" + rng.integers(0, 256, 120, dtype=np.uint8).tobytes(),
    }
    if field == "position":
        kinds["velocity length mismatch"] = _with_velocity(NAMES, [0.0] * 4, [0.0] * 2)
    if topic == "goal":
        kinds["outside the joint limits"] = msg(NAMES, [0.0, 0.0, 1.6, 0.0])
    return kinds


def _with_velocity(names, position, velocity):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    m = JointState()
    m.name, m.position, m.velocity = list(names), list(position), list(velocity)
    return serialize_message(m)


def pose_kinds():
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import serialize_message

    def pose(x, y, z, frame="world", quaternion=(0.0, 0.0, 0.0, 1.0)):
        m = PoseStamped()
        m.header.frame_id = frame
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
        o = m.pose.orientation
        o.x, o.y, o.z, o.w = quaternion
        return serialize_message(m)
    rng = np.random.default_rng(12)
    return {"nan": pose(math.nan, 0.0, 0.2), "frame camera": pose(0.2, 0.0, 0.2, frame="camera"),
            "out of reach": pose(0.6, 0.0, 0.1), "zero quaternion": pose(0.2, 0.0, 0.2, quaternion=(0, 0, 0, 0)),
            "5000-character frame_id": pose(0.2, 0.0, 0.2, frame="w" * 5000),
            "bytes: random": rng.integers(0, 256, 64, dtype=np.uint8).tobytes(), "bytes: empty": b""}


def trajectory_kinds():
    from rclpy.serialization import serialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    def trajectory(names, points):
        m = JointTrajectory()
        m.joint_names = list(names)
        for t, q in points:
            p = JointTrajectoryPoint(positions=[float(v) for v in q])
            p.time_from_start.sec, p.time_from_start.nanosec = int(t), int(round(t % 1 * 1e9))
            m.points.append(p)
        return serialize_message(m)
    rng = np.random.default_rng(13)
    many = [(1.0 + 1e-3 * k, [0.1, 0.1, 0.1, math.nan if k == 9999 else 0.1]) for k in range(10000)]
    return {"no points": trajectory(NAMES, []),
            "unknown joints": trajectory(["a", "b", "c", "d"], [(1.0, [0.1] * 4)]),
            "nan": trajectory(NAMES, [(1.0, [0.1, math.nan, 0.1, 0.1])]),
            "times not increasing": trajectory(NAMES, [(1.0, [0.1] * 4), (0.5, [0.2] * 4)]),
            "3 positions for 4 joints": trajectory(NAMES, [(1.0, [0.1] * 3)]),
            "outside the joint limits": trajectory(NAMES, [(1.0, [0.0, 0.0, 1.6, 0.0])]),
            "1000 joints": trajectory([f"joint{i}" for i in range(1000)], [(1.0, np.zeros(1000))]),
            "10000 points, NaN at the end": trajectory(NAMES, many),
            "bytes: random": rng.integers(0, 256, 300, dtype=np.uint8).tobytes(), "bytes: empty": b""}


def message_types():
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory
    return {**{t: JointState for t in JOINT_STATE_TOPICS}, "goal_pose": PoseStamped, "trajectory": JointTrajectory}


def kinds_for(topic):
    if topic in JOINT_STATE_TOPICS:
        return joint_state_kinds(topic)
    return pose_kinds() if topic == "goal_pose" else trajectory_kinds()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rate", type=float, default=100.0, help="messages per second per topic (default 100)")
    parser.add_argument("--duration", type=float, default=1.0,
                        help="seconds of flood at --rate (default 1); the count sent is rate x duration per topic")
    parser.add_argument("--topics", nargs="+", default=list(TOPICS), choices=TOPICS)
    parser.add_argument("--wait", type=float, default=30.0, help="s to wait for the subscribers (default 30)")
    parser.add_argument("--go-on-stdin", action="store_true",
                        help="once matched, print 'flood: ready' and wait for a line on stdin before flooding "
                             "(so that a measurement leaves out this process's own start-up)")
    args = parser.parse_args(argv)

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"flood_{os.getpid()}")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    types = message_types()
    publishers = {t: node.create_publisher(types[t], t, qos) for t in args.topics}
    plan = [(topic, kind, data) for topic in args.topics for kind, data in kinds_for(topic).items()]
    deadline = time.monotonic() + args.wait
    while any(p.get_subscription_count() == 0 for p in publishers.values()):
        if time.monotonic() > deadline:
            missing = [t for t, p in publishers.items() if p.get_subscription_count() == 0]
            print(f"flood: no subscriber on {missing} after {args.wait:g} s", file=sys.stderr, flush=True)
            return 1
        time.sleep(0.01)
    cycles = {topic: [(kind, data) for t, kind, data in plan if t == topic] for topic in args.topics}
    sent = Counter()
    if args.go_on_stdin:
        print("flood: ready", flush=True)
        sys.stdin.readline()
    print("flood: start", flush=True)
    period = 1.0 / args.rate
    rounds = max(1, round(args.rate * args.duration))
    start = time.monotonic()
    for k in range(rounds):
        for topic in args.topics:
            kind, data = cycles[topic][k % len(cycles[topic])]
            publishers[topic].publish(data)
            sent[f"{topic}: {kind}"] += 1
        delay = start + (k + 1) * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    print("flood: " + json.dumps({"messages": sum(sent.values()), "seconds": time.monotonic() - start,
                                  "sent": dict(sent)}), flush=True)
    if args.go_on_stdin:
        sys.stdin.readline()          # stay matched until told: the measurement ends before this node leaves
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
