"""A separate publisher process for the recorder tests (test_bags.py), run as
``sys.executable test/helpers/bag_publisher.py --out FILE.npz [--rate 1000] [--duration 10] [--step-at 2]``.

Publishes, at ``rate`` Hz for ``duration`` s, a synthetic closed loop: ``joint_states`` (θ, θ̇, effort) and
``reference`` (θd, θ̇d, u saturated at ±4 N·m) with the same stamps (stamp k = 1000 s + k/rate), reliable
QoS (depth 1000); θd steps from 0 to STEP at ``step-at`` s (one latched ``goal`` message is published then),
θ answers like a damped second-order system per joint. Waits until a subscriber matched every topic first
on joint_states and reference (prints ``bag_publisher: matched``), then ``bag_publisher: publishing``; at the end waits until the
messages are acknowledged, prints ``bag_publisher: published joint_states N reference N goal 1`` and saves the
published arrays (stamps_ns, q, dq, effort, qd, dqd, u) to ``--out``.
"""
import argparse
import sys
import time

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

NAMES = ["joint1", "joint2", "joint3", "joint4"]
STEP = np.array([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4])
OMEGA = np.array([30.0, 25.0, 40.0, 60.0])    # rad/s
ZETA = np.array([0.6, 0.8, 0.5, 0.9])
KP, KD, LIMIT = 27.0, 1.0, 4.0
BASE_NS = 1_000_000_000_000


def signals(rate, duration, step_at):
    """(stamps_ns, q, dq, effort, qd, dqd, u) of the synthetic loop, (N,) and (N, 4)."""
    count = int(round(rate * duration))
    k = np.arange(count)
    stamps = BASE_NS + (k * 1_000_000_000) // int(rate)
    t = k / rate
    tau = np.clip(t - step_at, 0.0, None)[:, None]
    on = (t >= step_at)[:, None]
    wd = OMEGA * np.sqrt(1 - ZETA ** 2)
    decay = np.exp(-ZETA * OMEGA * tau)
    shape = 1 - decay * (np.cos(wd * tau) + ZETA * OMEGA / wd * np.sin(wd * tau))
    q = np.where(on, STEP * shape, 0.0)
    dq = np.where(on, STEP * decay * (OMEGA ** 2 / wd) * np.sin(wd * tau), 0.0)
    qd = np.where(on, STEP, 0.0) * np.ones((count, 4))
    dqd = np.zeros((count, 4))
    u = np.clip(KP * (qd - q) - KD * dq, -LIMIT, LIMIT)
    effort = u.copy()
    return stamps, q, dq, effort, qd, dqd, u


def message(stamp_ns, position, velocity, effort):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.name = NAMES
    msg.position, msg.velocity, msg.effort = position.tolist(), velocity.tolist(), effort.tolist()
    return msg


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", required=True)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--step-at", type=float, default=2.0)
    args = parser.parse_args()
    stamps, q, dq, effort, qd, dqd, u = signals(args.rate, args.duration, args.step_at)
    states = [message(*row) for row in zip(stamps, q, dq, effort)]
    refs = [message(*row) for row in zip(stamps, qd, dqd, u)]

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bag_publisher")
    qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub_states = node.create_publisher(JointState, "joint_states", qos)
    pub_refs = node.create_publisher(JointState, "reference", qos)
    pub_goal = node.create_publisher(JointState, "goal", latched)
    pubs = (pub_states, pub_refs, pub_goal)
    deadline = time.monotonic() + 60.0
    while not all(p.get_subscription_count() > 0 for p in pubs[:2]):  # goal: latched, read when found
        if time.monotonic() > deadline:
            print("bag_publisher: no subscriber", flush=True)
            return 1
        time.sleep(0.01)
    print("bag_publisher: matched", flush=True)
    time.sleep(1.0)  # discovery is not symmetric: let the reader side match our writers too
    print("bag_publisher: publishing", flush=True)
    counts = {"joint_states": 0, "reference": 0, "goal": 0}
    step_index = int(round(args.step_at * args.rate))
    start = time.monotonic()
    period = 1.0 / args.rate
    late = 0.0
    for k in range(len(states)):
        due = start + k * period
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        else:
            late = max(late, -wait)
        if k == step_index:
            pub_goal.publish(message(0, STEP, np.zeros(0), np.zeros(0)))
            counts["goal"] += 1
        pub_states.publish(states[k])
        counts["joint_states"] += 1
        pub_refs.publish(refs[k])
        counts["reference"] += 1
    elapsed = time.monotonic() - start
    acked = all(p.wait_for_all_acked(Duration(seconds=10)) for p in pubs)
    np.savez(args.out, stamps_ns=stamps, q=q, dq=dq, effort=effort, qd=qd, dqd=dqd, u=u)
    print("bag_publisher: published " + " ".join(f"{k} {v}" for k, v in counts.items())
          + f" in {elapsed:.3f} s (latest {late * 1e3:.1f} ms), acked {acked}", flush=True)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
