"""Controller latency in the loop: realtime driver at 1 kHz, `omx_controller` answering every state.

    .venv/bin/python bench/bench_controller.py [--duration 60] [--rate 1000]

Runs `omx_driver` (realtime, ideal motor), `omx_controller` (config/controller.yaml defaults: gains
stable sampled at 1 kHz at every pose, see that file) and, as the baseline in the same
run on the same samples, a trivial echo node (this file with --echo: joint_states -> `echo`, same
stamp, nothing computed) built on the same runtime (run_node, EventsExecutor, joint_state).
This process records, for every joint_states stamp, when the state, its goal_current and its echo
arrived (wall clock, the driver's stamps are wall time in realtime mode).

Figures: latency = arrival of the answer − the state's stamp (p50, p99, p99.9, max), and the
fraction of states without an answer. Targets (issue 4): controller p99 <= 1 ms, <= 0.1 % missed.
The π/4 step and the return are commanded during the run, so the law works on a moving arm.
On a loaded machine the realtime driver misses periods (it then integrates two with one command:
an effective 500 Hz loop) and the controller may warn that its gains are unstable at that rate.
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
BIN = Path(sys.executable).parent
NAMES = ["joint1", "joint2", "joint3", "joint4"]


def echo_main():
    """The baseline node: answers each joint_states sample on `echo` with its stamp."""
    from omx_control.nodes import runtime
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    class Echo(Node):
        NODE_NAME = "bench_echo"

        def __init__(self):
            super().__init__(self.NODE_NAME)
            self.pub = self.create_publisher(JointState, "echo", runtime.COMMAND_QOS)
            self.zero = [0.0, 0.0, 0.0, 0.0]
            self.create_subscription(JointState, "joint_states", self.on_state, runtime.SENSOR_QOS)

        def on_state(self, msg):
            self.pub.publish(runtime.joint_state(NAMES, msg.header.stamp, effort=self.zero))

    sys.exit(runtime.run_node(Echo))


def tick_cost(samples=5000):
    """Per-call cost (ns) of the controller's joint_states callback and of the echo's, in-process
    (same rclpy context, no subscribers: message conversion + law + publishes)."""
    import numpy as np
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from omx_control.nodes import runtime
    from omx_control.nodes.controller import Controller

    controller = Controller()
    echo_node = Node("bench_echo_inprocess")
    echo_pub = echo_node.create_publisher(JointState, "echo_inprocess", runtime.COMMAND_QOS)
    zero = [0.0] * 4

    def echo(msg):
        echo_pub.publish(runtime.joint_state(NAMES, msg.header.stamp, effort=zero))

    costs = {}
    rng = np.random.default_rng(0)
    for name, callback in (("controller", controller.on_joint_states), ("echo", echo)):
        times = np.empty(samples)
        now = controller.get_clock().now().nanoseconds
        for k in range(samples):
            msg = runtime.joint_state(NAMES, now + k * 1_000_000, position=0.1 * rng.standard_normal(4),
                                      velocity=0.1 * rng.standard_normal(4))
            start = time.perf_counter_ns()
            callback(msg)
            times[k] = time.perf_counter_ns() - start
        costs[name] = times[samples // 10:]
    controller.destroy_node()
    echo_node.destroy_node()
    return costs


def percentiles(values_ns):
    import numpy as np
    v = np.asarray(values_ns, dtype=float) * 1e-6
    if v.size == 0:
        return dict(p50=float("nan"), p99=float("nan"), p999=float("nan"), max=float("nan"))
    return dict(p50=np.percentile(v, 50), p99=np.percentile(v, 99), p999=np.percentile(v, 99.9),
                max=v.max())


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="measured seconds (default 60)")
    parser.add_argument("--rate", type=float, default=1000.0, help="driver rate, Hz (default 1000)")
    parser.add_argument("--driver-priority", type=int, default=0,
                        help="the driver's realtime_priority (SCHED_FIFO, 0 = normal scheduling; default 0)")
    parser.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.echo:
        echo_main()
        return

    os.environ["ROS_DOMAIN_ID"] = str(random.randint(102, 200))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import numpy as np
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    from omx_control.nodes.runtime import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS, joint_state

    logs = Path("/tmp") / f"bench_controller_{os.getpid()}"
    logs.mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs = []

    def launch(tag, argv):
        out = open(logs / f"{tag}.log", "w")
        procs.append((subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env), out))

    rclpy.init()
    costs = tick_cost()
    node = rclpy.create_node("bench_probe")
    arrivals = {"state": {}, "command": {}, "echo": {}}

    def recorder(store):
        def on_msg(msg, now=time.time_ns):
            stamp = msg.header.stamp
            store[stamp.sec * 1_000_000_000 + stamp.nanosec] = now()
        return on_msg

    node.create_subscription(JointState, "joint_states", recorder(arrivals["state"]), SENSOR_QOS)
    node.create_subscription(JointState, "goal_current", recorder(arrivals["command"]), COMMAND_QOS)
    node.create_subscription(JointState, "echo", recorder(arrivals["echo"]), COMMAND_QOS)
    # goal_current has two readers (the driver and this probe): give the echo two as well, since a
    # publish costs per matched reader (~85 µs each here with Fast DDS)
    node.create_subscription(JointState, "echo", lambda msg: None, COMMAND_QOS)
    goal = node.create_publisher(JointState, "goal", LATCHED_QOS)
    executor = EventsExecutor()
    executor.add_node(node)

    def spin_for(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)

    try:
        launch("driver", [str(BIN / "omx_driver"), "--ros-args", "-p", f"rate:={args.rate}",
                          "-p", "mode:=realtime", "-p", "motor_model:=ideal",
                          "-p", f"realtime_priority:={args.driver_priority}"])
        launch("controller", [str(BIN / "omx_controller"), "--ros-args", "--params-file",
                              str(REPO / "config" / "controller.yaml")])
        launch("echo", [sys.executable, str(Path(__file__).resolve()), "--echo"])
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (arrivals["command"] and arrivals["echo"]):
            spin_for(0.1)
        if not (arrivals["command"] and arrivals["echo"]):
            raise SystemExit("bench_controller: the loop did not start within 60 s (see " + str(logs) + ")")
        spin_for(2.0)  # warm-up
        for store in arrivals.values():
            store.clear()
        deadline = time.monotonic() + 30
        while goal.get_subscription_count() == 0 and time.monotonic() < deadline:
            spin_for(0.05)
        t0 = time.monotonic()
        step = [0.7853981633974483, -0.7853981633974483, -0.7853981633974483, -0.7853981633974483]
        goal.publish(joint_state(NAMES, 0, position=step))
        spin_for(args.duration / 2)
        goal.publish(joint_state(NAMES, 0, position=[0.0] * 4))
        spin_for(args.duration - (time.monotonic() - t0))
        spin_for(0.2)  # late answers to the last states
    finally:
        for proc, out in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc, out in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            out.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    states = arrivals["state"]
    measured = sorted(states)[:-200]  # the last 0.2 s may still be in flight at the end
    print(f"bench_controller: realtime driver at {args.rate:g} Hz, controller.yaml gains, "
          f"{len(measured)} states over {args.duration:g} s (logs: {logs})")
    head = f"  {'':36s} {'p50 ms':>8s} {'p99 ms':>8s} {'p99.9 ms':>9s} {'max ms':>8s} {'missed':>8s}"

    def row(label, values_ns, missed=None):
        p = percentiles(values_ns)
        tail = f"{100 * missed:7.3f}%" if missed is not None else ""
        print(f"  {label:36s} {p['p50']:8.3f} {p['p99']:8.3f} {p['p999']:9.3f} {p['max']:8.3f} {tail:>8s}")
        return p

    print("  in-process callback cost (no DDS), ms:")
    print(head)
    cost_c = row("controller on_joint_states", costs["controller"])
    cost_e = row("echo callback", costs["echo"])
    print("  in the loop: answer arrival at this probe - state stamp, ms:")
    print(head)
    row("joint_states itself (driver -> probe)", [states[s] - s for s in measured])
    results = {}
    for name, label in (("command", "controller goal_current"), ("echo", "baseline echo node")):
        answers = arrivals[name]
        latency = [answers[s] - s for s in measured if s in answers]
        missed = 1.0 - len(latency) / max(len(measured), 1)
        results[name] = (row(label, latency, missed), missed)
    print("  turnaround seen by the probe: answer arrival - state arrival, ms:")
    print(head)
    for name, label in (("command", "controller goal_current"), ("echo", "baseline echo node")):
        answers = arrivals[name]
        row(label, [answers[s] - states[s] for s in measured if s in answers])
    (pc, mc), (pe, _) = results["command"], results["echo"]
    print(f"  ratio controller / echo: callback p50 {cost_c['p50'] / cost_e['p50']:.2f}; "
          f"loop p50 {pc['p50'] / pe['p50']:.2f}, p99 {pc['p99'] / pe['p99']:.2f}")
    ok = pc["p99"] <= 1.0 and mc <= 0.001
    print(f"  target p99 <= 1 ms and <= 0.1 % missed: {'met' if ok else 'NOT met'} "
          f"(p99 {pc['p99']:.3f} ms, missed {100 * mc:.3f} %; echo baseline p99 {pe['p99']:.3f} ms)")
    controller_log = (logs / "controller.log").read_text()
    if "UNSTABLE" in controller_log:
        print("  note: the controller warned that its gains are unstable at this rate")


if __name__ == "__main__":
    main()
