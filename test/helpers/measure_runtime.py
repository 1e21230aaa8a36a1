"""Figures for the runtime report: node start-up time and an rclpy pub/sub round trip.

    .venv/bin/python test/helpers/measure_runtime.py [--pings 2000] [--runs 3]

Prints (no asserts — speed is measured, not tested):
- start-up: Popen → "sample_node: ready" on stdout, and Popen → the probe sees the node's
  ``ping`` subscription (graph discovery), per run and the median;
- exit: SIGINT → process gone;
- round trip: probe publishes ``ping`` (JointState, 2 joints), the sample node answers ``pong``;
  one message in flight at a time; median / p90 / p99 / max in ms over ``--pings``.
Runs in its own random ROS domain (same isolation as test/conftest.py).
"""
from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))          # test/ → conftest (Probe, isolation)
sys.path.insert(0, str(HERE.parents[1]))      # repo root → omx_control

from conftest import REPO, Probe, _isolate_ros_graph  # noqa: E402


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pings", type=int, default=2000)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--executor", choices=("events", "single"), default="events",
                        help="executor of the sample node (run_node's executor=)")
    parser.add_argument("--probe-executor", choices=("events", "single"), default="single")
    opts = parser.parse_args()
    domain = _isolate_ros_graph()
    import os

    from sensor_msgs.msg import JointState

    from omx_control.ros import runtime

    env = dict(os.environ, PYTHONUNBUFFERED="1", SAMPLE_NODE_EXECUTOR=opts.executor,
               PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    probe = Probe("measure", executor=opts.probe_executor)
    ping = probe.publisher("ping", JointState)
    arrived = threading.Event()
    t_arrival = [0.0]

    def on_pong(msg: JointState) -> None:
        t_arrival[0] = time.perf_counter()
        arrived.set()

    probe.subscribe("pong", JointState, on_pong)
    ready_s, discovered_s, exit_s, rtts = [], [], [], []
    try:
        for run in range(opts.runs):
            t0 = time.perf_counter()
            proc = subprocess.Popen([sys.executable, str(HERE / "sample_node.py")], env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    start_new_session=True, cwd=str(REPO))
            line = proc.stdout.readline()
            while line and "ready" not in line:       # start-up markers come first
                line = proc.stdout.readline()
            ready_s.append(time.perf_counter() - t0)
            assert "ready" in line, (line, proc.stderr.read() if proc.poll() is not None else "")
            ok = probe.wait_for_subscribers(ping, 1, timeout=20)
            discovered_s.append(time.perf_counter() - t0)
            assert ok
            probe.wait_until(lambda: probe.node.count_subscribers("pong") >= 1 and
                             probe.node.count_publishers("pong") >= 1, timeout=20)
            time.sleep(0.3)
            n = opts.pings if run == 0 else 0
            for k in range(n + 50):       # 50 warm-up pings
                arrived.clear()
                t_send = time.perf_counter()
                ping.publish(runtime.joint_state(["a", "b"], k, position=[0.1, 0.2]))
                if not arrived.wait(2.0):
                    print(f"ping {k}: no answer within 2 s", file=sys.stderr)
                    continue
                if k >= 50:
                    rtts.append((t_arrival[0] - t_send) * 1e3)
            t1 = time.perf_counter()
            proc.send_signal(signal.SIGINT)
            code = proc.wait(10)
            exit_s.append(time.perf_counter() - t1)
            err = proc.stderr.read()
            print(f"run {run}: ready {ready_s[-1]:.3f} s, discovered {discovered_s[-1]:.3f} s, "
                  f"SIGINT→exit {exit_s[-1] * 1e3:.0f} ms, code {code}, stderr {len(err)} chars")
    finally:
        probe.close()
    print(f"executor {opts.executor}, probe {opts.probe_executor}, domain {domain}; start-up median: ready {statistics.median(ready_s):.3f} s, "
          f"discovered {statistics.median(discovered_s):.3f} s; exit median {statistics.median(exit_s) * 1e3:.0f} ms")
    if rtts:
        print(f"round trip over {len(rtts)} pings (ms): median {statistics.median(rtts):.3f}, "
              f"p90 {percentile(rtts, 90):.3f}, p99 {percentile(rtts, 99):.3f}, max {max(rtts):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
