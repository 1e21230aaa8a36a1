"""Controller latency in the loop: realtime driver at 1 kHz, `omx_controller` answering every state.

    .venv/bin/python bench/bench_controller.py [--duration 30] [--rounds 3] [--rate 1000] [--driver-priority 0]
                                               [--time-slice 0.0005] [--busy]

`--rounds` times two phases of `--duration` s each, alternating (the host's load drifts: alternating short phases
compare the two nodes under the same conditions), each with a fresh `omx_driver` (realtime, ideal motor):
  1. baseline: a trivial echo node (this file with --echo) answers each joint_states sample on goal_current
     with its stamp and zero current, nothing computed; same runtime (run_node, EventsExecutor, joint_state),
     the same reader QoS (runtime.NEWEST_QOS) and scheduling (`time_slice`) as the controller;
  2. `omx_controller` with config/controller.yaml (gains stable at every pose with commands up to 3 periods
     late, see that file); the π/4 step and the return are commanded during the phase, so the law works on a
     moving arm.
The figures come from the driver itself (its diagnostics, issue 4's definition): latency = arrival of the
command at the driver's callback − the stamp (sample time) of the state it answers, p50 / p99 / p99.9 / max,
answers later than one period, and the fraction of published states without an answer. Only the two loop
processes run during a phase (this process listens to diagnostics at 2 Hz), so nothing else shares the
2 cores; with `--busy`, one CPU-bound process (a Python busy loop) runs beside them through every phase.
Each phase also prints the hypervisor's steal time over it (/proc/stat, % of all CPU time): this VM shares its host,
and a phase with steal measures the host as much as the node (2026-12-25: an echo phase with 9-49 jiffies/s of steal,
up to a quarter of the machine, had p99 4.1 ms and 508 missed periods; the phases without, 0.5-1.3 ms).
Targets: controller p99 within 1.2x the echo's in every round (issue 11); p99 <= 1 ms, <= 0.1 % unanswered
(issue 4).
On a loaded machine the realtime driver misses periods (it then integrates two with one command:
an effective 500 Hz loop) and the controller may warn that its gains are unstable at that rate.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "test"), str(REPO)]
from helpers.hog import cpu_hog  # noqa: E402  (no ROS, no conftest: this bench sets up its own domain)
from helpers.service import call_service  # noqa: E402
BIN = Path(sys.executable).parent
NAMES = ["joint1", "joint2", "joint3", "joint4"]


def echo_main():
    """The baseline node: answers each joint_states sample on goal_current with its stamp, zero current."""
    from omx_control.ros import runtime
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    class Echo(Node):
        NODE_NAME = "bench_echo"

        def __init__(self):
            super().__init__(self.NODE_NAME)
            self.pub = self.create_publisher(JointState, "goal_current", runtime.COMMAND_QOS)
            self.zero = [0.0, 0.0, 0.0, 0.0]
            self.create_subscription(JointState, "joint_states", self.on_state, runtime.NEWEST_QOS)
            # scheduled as the controller once ready (omx_control.ros.scheduling), so the baseline differs only
            # in the work per state
            runtime.set_scheduling(0, float(os.environ.get("BENCH_TIME_SLICE", runtime.TIME_SLICE_S)))

        def on_state(self, msg):
            self.pub.publish(runtime.joint_state(NAMES, msg.header.stamp, effort=self.zero))

    sys.exit(runtime.run_node(Echo))


def tick_cost(samples=5000):
    """Per-call cost (ns) of the controller's joint_states callback (bytes in, as its raw subscription gets
    them: decode + law + both publishes) and of the echo's (message in: its conversion is not counted),
    in-process (same rclpy context, no subscribers); and of the controller's two timer callbacks, which run in
    the tick's thread (a state arriving meanwhile waits): `housekeeping` (10 Hz) after every 100th state and
    `publish_diagnostics` (1 Hz) after every 250th."""
    import numpy as np
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from omx_control.ros import runtime
    from omx_control.nodes.controller import Controller

    controller = Controller()
    on_bytes = next(s.callback for s in controller.subscriptions if s.topic_name.endswith("/joint_states"))
    echo_node = Node("bench_echo_inprocess")
    echo_pub = echo_node.create_publisher(JointState, "echo_inprocess", runtime.COMMAND_QOS)
    zero = [0.0] * 4

    def echo(msg):
        echo_pub.publish(runtime.joint_state(NAMES, msg.header.stamp, effort=zero))

    costs = {}
    rng = np.random.default_rng(0)
    for name, callback in (("controller", on_bytes), ("echo", echo)):
        times = np.empty(samples)
        now = controller.get_clock().now().nanoseconds
        for k in range(samples):
            msg = runtime.joint_state(NAMES, now + k * 1_000_000, position=0.1 * rng.standard_normal(4),
                                      velocity=0.1 * rng.standard_normal(4), effort=np.zeros(4))
            arg = serialize_message(msg) if name == "controller" else msg
            start = time.perf_counter_ns()
            callback(arg)
            times[k] = time.perf_counter_ns() - start
            for timer, period in (("housekeeping", 100), ("publish_diagnostics", 250)):
                if name == "controller" and k % period == period - 1:
                    start = time.perf_counter_ns()
                    getattr(controller, timer)()
                    costs.setdefault(timer, []).append(time.perf_counter_ns() - start)
        costs[name] = times[samples // 10:]
    controller.destroy_node()
    echo_node.destroy_node()
    return costs


def cpu_jiffies():
    """(steal, total) jiffies of all CPUs so far (/proc/stat): the time the hypervisor ran something else while this
    VM wanted the CPU, beside everything counted. (0, 0) where there is no /proc/stat."""
    try:
        with open("/proc/stat") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return 0, 0
    steal = fields[7] if len(fields) > 7 else 0
    return steal, sum(fields[:8])


def steal_percent(before, after):
    total = after[1] - before[1]
    return 100.0 * (after[0] - before[0]) / total if total > 0 else float("nan")


def percentiles(values_ns):
    import numpy as np
    v = np.asarray(values_ns, dtype=float) * 1e-6
    return dict(p50=np.percentile(v, 50), p99=np.percentile(v, 99), p999=np.percentile(v, 99.9), max=v.max())


def bus_values(diagnostics):
    """The driver's bus status of a DiagnosticArray as {key: value} (None if absent)."""
    for status in diagnostics.status:
        if status.name.endswith(": bus"):
            return {kv.key: kv.value for kv in status.values}
    return None


class Phase:
    """One measured phase: a fresh realtime driver + one answering node; the driver's last diagnostics."""

    def __init__(self, args, logs, env):
        self.args, self.logs, self.env = args, logs, env

    def run(self, tag, answer_argv, goals):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.experimental import EventsExecutor
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        from omx_control.ros.runtime import LATCHED_QOS, joint_state

        procs = []

        def launch(name, argv):
            out = open(self.logs / f"{tag}_{name}.log", "w")
            procs.append((subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=self.env), out))

        node = rclpy.create_node(f"bench_{tag}")
        latest = {}

        def on_diagnostics(msg):
            values = bus_values(msg)
            if values is not None and "answered_samples" in values:
                latest["bus"] = values

        node.create_subscription(DiagnosticArray, "diagnostics", on_diagnostics, 10)
        goal = node.create_publisher(JointState, "goal", LATCHED_QOS)
        executor = EventsExecutor()
        executor.add_node(node)

        def spin_for(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)

        def wait_until(predicate, seconds):
            end = time.monotonic() + seconds
            while not predicate() and time.monotonic() < end:
                spin_for(0.05)
            return predicate()

        args = self.args
        try:
            launch("driver", [str(BIN / "omx_driver"), "--ros-args", "-p", f"rate:={args.rate}",
                              "-p", "mode:=realtime", "-p", "motor_model:=ideal", "-p", "diagnostics_rate:=2.0",
                              "-p", f"realtime_priority:={args.driver_priority}", "-p",
                              f"time_slice:={args.time_slice}"])
            launch(tag, answer_argv)
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and int(latest.get("bus", {}).get("answered_samples", 0)) < 100:
                spin_for(0.1)
            if "bus" not in latest:
                raise SystemExit(f"bench_controller: the {tag} loop did not start within 60 s (see {self.logs})")
            spin_for(2.0)                                   # warm-up
            startup = dict(latest["bus"])                   # since the driver started (the node's start-up)
            reset = node.create_client(Trigger, "/omx_driver/reset_statistics")
            if not reset.wait_for_service(timeout_sec=10.0):
                raise SystemExit("bench_controller: /omx_driver/reset_statistics not available")
            call_service(reset, Trigger.Request(), wait_until)
            if goals:
                while goal.get_subscription_count() == 0:
                    spin_for(0.05)
            t0, jiffies = time.monotonic(), cpu_jiffies()
            for k, target in enumerate(goals):
                goal.publish(joint_state(NAMES, 0, position=target))
                spin_for(args.duration * (k + 1) / len(goals) - (time.monotonic() - t0))
            spin_for(args.duration - (time.monotonic() - t0))
            steal = steal_percent(jiffies, cpu_jiffies())
            latest.pop("bus", None)
            while "bus" not in latest:                      # the next diagnostics message
                spin_for(0.05)
            last = dict(latest["bus"])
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
        last["steal_percent"] = steal
        return startup, last


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=30.0, help="measured seconds per phase (default 30)")
    parser.add_argument("--rounds", type=int, default=3, help="echo / controller phase pairs (default 3)")
    parser.add_argument("--rate", type=float, default=1000.0, help="driver rate, Hz (default 1000)")
    parser.add_argument("--driver-priority", type=int, default=0,
                        help="the driver's realtime_priority (SCHED_FIFO, 0 = normal scheduling; default 0)")
    parser.add_argument("--time-slice", type=float, default=None,
                        help="s, the time_slice of the driver, the controller and the echo node (default: the nodes' "
                             "default, omx_control.ros.scheduling.TIME_SLICE_S; 0 = the kernel's)")
    parser.add_argument("--busy", action="store_true",
                        help="one CPU-bound process beside the loop through every phase (default: none)")
    parser.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.echo:
        echo_main()
        return
    if args.time_slice is None:
        from omx_control.ros.scheduling import TIME_SLICE_S
        args.time_slice = TIME_SLICE_S
    os.environ["BENCH_TIME_SLICE"] = str(args.time_slice)       # the echo node's (it runs this file)

    from omx_control.domains import own_ros_graph
    held = own_ros_graph()              # a free domain id held while the bench runs; localhost, UDPv4 as the nodes
    import rclpy

    logs = Path("/tmp") / f"bench_controller_{os.getpid()}"
    logs.mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    rclpy.init()
    rounds = []
    try:
        costs = tick_cost()
        with cpu_hog() if args.busy else contextlib.nullcontext():
            phase = Phase(args, logs, env)
            step = [0.7853981633974483, -0.7853981633974483, -0.7853981633974483, -0.7853981633974483]
            for k in range(args.rounds):
                echo = phase.run(f"echo{k}", [sys.executable, str(Path(__file__).resolve()), "--echo"], [])
                controller = phase.run(f"controller{k}", [str(BIN / "omx_controller"), "--ros-args", "--params-file",
                                                          str(REPO / "config" / "controller.yaml"), "-p",
                                                          f"time_slice:={args.time_slice}"], [step, [0.0] * 4])
                rounds.append({"echo": echo, "controller": controller})
    finally:
        rclpy.try_shutdown()

    print(f"bench_controller: realtime driver at {args.rate:g} Hz, {args.rounds} rounds of {args.duration:g} s per "
          f"node (driver realtime_priority {args.driver_priority}, time_slice {args.time_slice:g} s for the three "
          f"nodes; {'one CPU-bound process beside them' if args.busy else 'nothing beside them'}; logs: {logs})")
    head = f"  {'':34s} {'p50 ms':>8s} {'p99 ms':>8s} {'p99.9 ms':>9s} {'max ms':>8s}"
    print("  in-process callback cost (no DDS), ms:")
    print(head)

    def row(label, p, extra=""):
        print(f"  {label:34s} {p['p50']:8.3f} {p['p99']:8.3f} {p['p999']:9.3f} {p['max']:8.3f}{extra}")

    cost_c, cost_e = percentiles(costs["controller"]), percentiles(costs["echo"])
    row("controller on_joint_states", cost_c)
    row("echo callback", cost_e)
    row("controller housekeeping (10 Hz)", percentiles(costs["housekeeping"][5:]))
    row("controller diagnostics (1 Hz)", percentiles(costs["publish_diagnostics"][2:]))
    print(f"  in the loop, at the driver: command arrival − state stamp, ms ({args.duration:g} s after a 2 s warm-up"
          f" and ~/reset_statistics):")
    print(head + f" {'late':>7s} {'unanswered':>10s} {'missed periods':>14s} {'steal':>6s}")
    ratios, p99s = [], {"echo": [], "controller": []}
    for k, result in enumerate(rounds):
        figures = {}
        for name in ("echo", "controller"):
            startup, last = result[name]
            p = {key: 1e3 * float(last[f"answer_latency_{key}_s"]) for key in ("p50", "p99", "p999", "max")}
            unanswered = float(last["unanswered_fraction"])
            row(f"round {k}: " + ("baseline echo node" if name == "echo" else "controller goal_current"), p,
                f" {int(last['late_answers']):7d} {100 * unanswered:9.3f}% {int(last['missed_periods']):14d}"
                f" {last['steal_percent']:5.1f}%")
            figures[name] = (p, unanswered)
            p99s[name].append(p["p99"])
        ratios.append(figures["controller"][0]["p99"] / figures["echo"][0]["p99"])
        print(f"  {'':34s} ratio controller / echo: p50 "
              f"{figures['controller'][0]['p50'] / figures['echo'][0]['p50']:.2f}, p99 {ratios[-1]:.2f}")
    import numpy as np
    print(f"  median over the rounds: p99 controller {np.median(p99s['controller']):.3f} ms, echo "
          f"{np.median(p99s['echo']):.3f} ms; ratio p99 per round {', '.join(f'{r:.2f}' for r in ratios)} "
          f"(callback p50 ratio {cost_c['p50'] / cost_e['p50']:.2f})")
    print(f"  target controller p99 <= 1.2x the echo's in every round: {'met' if max(ratios) <= 1.2 else 'NOT met'} "
          f"(worst {max(ratios):.2f}); p99 <= 1 ms: {'met' if max(p99s['controller']) <= 1.0 else 'NOT met'}")
    for k in range(args.rounds):
        if "UNSTABLE" in (logs / f"controller{k}_controller{k}.log").read_text():
            print(f"  note: in round {k} the controller found its gains unstable at the loop's timing "
                  "(and switched to fallback gains)")


if __name__ == "__main__":
    main()
