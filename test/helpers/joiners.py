"""Outside subscribers of `joint_states` (a user's `ros2 topic echo`): plain rclpy with rmw's LOCALHOST transports,
shared memory on, whatever this process's transport is (omx_control/ros/transport.py). For test_transport.py and
bench/bench_transport.py.

    from helpers.joiners import OUTSIDE_TOOL_ENV, outside_env, subscribe, join
    count, threads = subscribe(life_s=30, enough=200)      # one subscriber: states received, its thread names
    counts = join(12)                                      # 12 joining one after another, each living 1.2 s
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from conftest import apply_env_changes

#: environment changes that make a process an outside tool (conftest's `launch` env: None removes a variable)
OUTSIDE_TOOL_ENV = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "FASTRTPS_DEFAULT_PROFILES_FILE": None}

SUBSCRIBER = r"""
import json, os, sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init(); node = rclpy.create_node("outside_subscriber")
got = []
node.create_subscription(JointState, "joint_states", lambda m: got.append(1),
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end and len(got) < int(sys.argv[2]):
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps([len(got), sorted({open(f"/proc/self/task/{t}/comm").read().strip()
                                    for t in os.listdir("/proc/self/task")})]))
"""


def outside_env() -> dict:
    """This process's environment with OUTSIDE_TOOL_ENV applied."""
    return apply_env_changes(dict(os.environ, PYTHONUNBUFFERED="1"), OUTSIDE_TOOL_ENV)


def subscribe(life_s: float, enough: int = 1 << 30) -> tuple:
    """One outside subscriber for `life_s` s (or until `enough` states): (states received, its thread names)."""
    out = subprocess.run([sys.executable, "-c", SUBSCRIBER, str(life_s), str(enough)], env=outside_env(),
                         capture_output=True, text=True, timeout=life_s + 90)
    lines = [line for line in out.stdout.splitlines() if line.startswith("[")]
    if out.returncode or not lines:
        raise RuntimeError(f"outside subscriber exited {out.returncode}: {out.stderr[-2000:]}")
    count, threads = json.loads(lines[-1])
    return count, threads


def join(count: int, life_s: float = 1.2, pause_s: float = 0.3) -> list:
    """`count` outside subscribers joining one after another, each living `life_s` s, `pause_s` s apart: the states
    each received."""
    received = []
    for _ in range(count):
        received.append(subscribe(life_s)[0])
        time.sleep(pause_s)
    return received
