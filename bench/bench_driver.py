"""omx_driver through DDS: lockstep closed-loop speed and realtime timing (issue 3 "Performance").

1. Baseline: DDS round trip with a trivial echo process (test/helpers/sample_node.py, ping -> pong), the
   floor any lockstep loop between two Python processes pays.
2. Lockstep closed loop: omx_driver (lockstep) + a trivial answering node in this process (goal_effort =
   G(q0), constant): steps per second and real-time factor at 1 kHz (target >= 2x) and 4 kHz.
3. Realtime at 1 kHz for --realtime-seconds (default 60), with normal scheduling and with realtime_priority 50
   (SCHED_FIFO period thread): missed periods (target <= 0.1 %) and jitter from the driver's diagnostics,
   against a bare 1 kHz EventsExecutor timer process measured the same way.
Prints figures and ratios; no asserts on time. Every process started is stopped.

    .venv/bin/python bench/bench_driver.py [--steps 5000] [--realtime-seconds 60] [--no-realtime]
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
sys.path.insert(0, str(REPO))
from omx_control.domains import own_ros_graph  # noqa: E402  (after the path insert)

_DOMAIN = own_ros_graph()               # a free domain id held while the bench runs; localhost, UDPv4 as the nodes


def start(argv):
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(REPO))
    return subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=str(REPO),
                            start_new_session=True, text=True)


def stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode


def timer_baseline(seconds: float) -> int:
    """Child mode: a bare 1 kHz EventsExecutor timer, scheduled and measured like the driver's realtime mode."""
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from omx_sim_driver.driver import PeriodScheduler
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bench_timer_baseline")
    sched = PeriodScheduler(1_000_000, time.monotonic_ns())
    node.create_timer(1e-3, lambda: sched.due(time.monotonic_ns()), clock=Clock(clock_type=ClockType.STEADY_TIME))
    exe = EventsExecutor()
    exe.add_node(node)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        exe.spin_once(timeout_sec=0.05)
    s = sched.stats()
    print(f"{s['missed_fraction']} {s['jitter_p99_s']} {s['jitter_max_s']} {s['missed_periods']} {s['ticks']}",
          flush=True)
    exe.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


class Harness:
    """In-process rclpy node on an EventsExecutor, for answering / collecting."""

    def __init__(self):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.rclpy = rclpy
        self.node = rclpy.create_node(f"bench_driver_{os.getpid()}")
        self.exe = EventsExecutor()
        self.exe.add_node(self.node)

    def spin_until(self, predicate, timeout):
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                return False
            self.exe.spin_once(timeout_sec=0.01)
        return True

    def close(self):
        self.exe.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def measure_rate(h, counter, steps, timeout, active, sub):
    """Events per second while counter[0] grows by `steps` (within `timeout` s); then stops the answering
    (active[0] = False) and drops the subscription."""
    t0, c0 = time.perf_counter(), counter[0]
    h.spin_until(lambda: counter[0] >= c0 + steps, timeout)
    rate = (counter[0] - c0) / (time.perf_counter() - t0)
    active[0] = False
    h.node.destroy_subscription(sub)
    return rate


def echo_baseline(h, steps):
    """Round trips per second through test/helpers/sample_node.py (ping -> pong)."""
    from sensor_msgs.msg import JointState

    from omx_control.ros.runtime import SENSOR_QOS, joint_state
    proc = start([sys.executable, str(REPO / "test/helpers/sample_node.py")])
    try:
        ping = h.node.create_publisher(JointState, "ping", SENSOR_QOS)
        count, active = [0], [True]
        names = ["a", "b"]

        def on_pong(msg):
            count[0] += 1
            if active[0]:
                ping.publish(joint_state(names, count[0], position=[0.0, 0.0]))
        sub = h.node.create_subscription(JointState, "pong", on_pong, SENSOR_QOS)
        if not h.spin_until(lambda: ping.get_subscription_count() > 0 and h.node.count_publishers("pong") > 0, 30):
            raise RuntimeError("echo node did not come up")
        ping.publish(joint_state(names, 0, position=[0.0, 0.0]))
        h.spin_until(lambda: count[0] >= 100, 30)
        return measure_rate(h, count, steps, 120, active, sub)
    finally:
        stop(proc)


def lockstep_rate(h, steps, rate_hz):
    """Steps per second of omx_driver lockstep with a trivial answering node (constant goal_effort)."""
    import numpy as np
    from sensor_msgs.msg import JointState

    from omx_control.model import load_robot
    from omx_control.ros.runtime import COMMAND_QOS, SENSOR_QOS, joint_state
    q0 = [0.0, -1.0, 1.0, 0.0]
    effort = load_robot("omx_x").gravity(np.array(q0))
    proc = start([str(BIN / "omx_driver"), "--ros-args", "-p", "mode:=lockstep", "-p", f"rate:={rate_hz}",
                  "-p", "initial_positions:=[0.0,-1.0,1.0,0.0]", "-p", "command_timeout:=1.0"])
    try:
        pub = h.node.create_publisher(JointState, "goal_effort", COMMAND_QOS)
        seen, active = [0], [True]

        def on_state(msg):
            seen[0] += 1
            if active[0]:
                pub.publish(joint_state(msg.name, msg.header.stamp, effort=effort))
        sub = h.node.create_subscription(JointState, "joint_states", on_state, SENSOR_QOS)
        if not h.spin_until(lambda: seen[0] >= 200, 60):
            raise RuntimeError(f"lockstep driver did not run: {proc.stderr.read() if proc.poll() is not None else ''}")
        return measure_rate(h, seen, steps, 300, active, sub)
    finally:
        stop(proc)


def realtime_timing(h, seconds, priority=0):
    """Driver realtime 1 kHz for `seconds`: (missed fraction, p99 jitter s, max jitter s, missed, ticks,
    samples received, priority status)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from omx_control.ros.runtime import SENSOR_QOS
    proc = start([str(BIN / "omx_driver"), "--ros-args", "-p", "mode:=realtime", "-p", "rate:=1000.0",
                  "-p", "diagnostics_rate:=1.0", "-p", f"realtime_priority:={priority}"])
    try:
        got, diags = [0], []
        sub = h.node.create_subscription(JointState, "joint_states", lambda m: got.__setitem__(0, got[0] + 1),
                                         SENSOR_QOS)
        dsub = h.node.create_subscription(DiagnosticArray, "diagnostics", diags.append, 10)
        if not h.spin_until(lambda: got[0] > 0 and diags, 60):
            raise RuntimeError("realtime driver did not come up")
        first = len(diags)
        h.spin_until(lambda: False, seconds)
        h.spin_until(lambda: len(diags) > first + seconds - 2, 5)
        bus = next(s for s in diags[-1].status if s.name.endswith(": bus"))
        values = {kv.key: kv.value for kv in bus.values}
        h.node.destroy_subscription(sub)
        h.node.destroy_subscription(dsub)
        return (float(values["missed_fraction"]), float(values["jitter_p99_s"]), float(values["jitter_max_s"]),
                int(values["missed_periods"]), int(values["ticks"]), got[0], values.get("realtime_priority", "?"))
    finally:
        stop(proc)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="lockstep steps per measurement (default 5000)")
    parser.add_argument("--realtime-seconds", type=float, default=60.0, help="realtime run length, s (default 60)")
    parser.add_argument("--no-realtime", action="store_true", help="skip the realtime measurements")
    parser.add_argument("--timer-baseline", type=float, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.timer_baseline is not None:
        return timer_baseline(args.timer_baseline)
    if args.steps < 100 or args.realtime_seconds <= 0:
        parser.error("--steps must be >= 100 and --realtime-seconds > 0")
    h = Harness()
    try:
        echo = echo_baseline(h, args.steps)
        print(f"baseline: DDS echo round trips (sample_node ping->pong): {echo:8.0f} /s")
        for rate in (1000.0, 4000.0):
            per_s = lockstep_rate(h, args.steps, rate)
            print(f"lockstep {rate / 1000:.0f} kHz closed loop: {per_s:8.0f} steps/s = {per_s / rate:5.2f}x real time "
                  f"({per_s / echo:.2f} of the echo baseline){'  [target >= 2x]' if rate == 1000.0 else ''}")
        if args.no_realtime:
            return 0
        base_seconds = min(args.realtime_seconds, 10.0)
        child = subprocess.run([sys.executable, __file__, "--timer-baseline", str(base_seconds)], capture_output=True,
                               text=True, timeout=base_seconds + 60, env=dict(os.environ, PYTHONPATH=str(REPO)))
        b_missed, b_p99, b_max, _, _ = (float(x) for x in child.stdout.split())
        print(f"baseline: bare 1 kHz EventsExecutor timer ({base_seconds:.0f} s): missed {b_missed * 100:.3f} %, "
              f"jitter p99 {b_p99 * 1e6:.0f} us, max {b_max * 1e6:.0f} us")
        for priority in (0, 50):
            missed, p99, jmax, n_missed, ticks, received, status = realtime_timing(h, args.realtime_seconds, priority)
            print(f"realtime 1 kHz driver, realtime_priority {status} ({args.realtime_seconds:.0f} s): missed "
                  f"{missed * 100:.3f} % ({n_missed} periods, target <= 0.1 %), jitter p99 {p99 * 1e6:.0f} us "
                  f"(x{p99 / b_p99 if b_p99 else float('nan'):.2f} the bare timer), max {jmax * 1e6:.0f} us; "
                  f"{received} joint_states received")
    finally:
        h.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
