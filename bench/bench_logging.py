"""What one log line costs the thread that logs it (issue 11): rclpy's logger against omx_control.ros.log.NodeLog
(rcutils directly), measured in one run.

    .venv/bin/python bench/bench_logging.py [--lines 200] [--runs 3]

Each run is a fresh process running this file (the first line of a process is the costly one for rclpy's logger:
its caller lookup reads source through linecache) with one node, /rosout enabled as in the nodes, stderr to a pipe
drained by this process. Per logger: the first line, then `--lines` lines of ~120 characters, each with its own
text (the controller's refusals do not repeat). Prints per run and logger the first line and the median / p99 / max
of the rest (µs), and the ratios rclpy / NodeLog. No asserts on time.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: the children: this repo first, a domain of their own on this host (their /rosout stays theirs)
ENV = dict(os.environ, PYTHONPATH=str(REPO), ROS_DOMAIN_ID=str(random.randint(150, 230)),
           ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def child(kind: str, count: int) -> None:
    """The measured process (``--child KIND COUNT``): one node, `count` + 1 warning lines, their times (ns) as JSON."""
    import time

    import rclpy

    from omx_control.ros.log import NodeLog
    rclpy.init()
    node = rclpy.create_node("bench_logging")
    logger = node.get_logger() if kind == "rclpy" else NodeLog(node.get_logger())
    clock, times = time.perf_counter_ns, []
    for i in range(count + 1):
        text = f"unreadable goal_pose bytes (kind {i}): " + "x" * 80 + f" ({i} times in the last 1 s)"
        start = clock()
        logger.warning(text)
        times.append(clock() - start)
    print(json.dumps(times), flush=True)


def measure(kind: str, lines: int) -> np.ndarray:
    done = subprocess.run([sys.executable, __file__, "--child", kind, str(lines)], capture_output=True, text=True,
                          timeout=300, cwd=REPO, env=ENV)
    if done.returncode != 0:
        raise SystemExit(f"bench_logging: the {kind} child failed:\n{done.stderr[-2000:]}")
    return np.array(json.loads(done.stdout.strip().splitlines()[-1]), dtype=float) * 1e-3   # µs


def main() -> None:
    if sys.argv[1:2] == ["--child"]:
        return child(sys.argv[2], int(sys.argv[3]))
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--lines", type=int, default=200, help="lines per logger and run after the first (200)")
    parser.add_argument("--runs", type=int, default=3, help="fresh processes per logger (3)")
    args = parser.parse_args()
    print(f"bench_logging: one warning line of ~120 characters, /rosout on, {args.lines} lines after the first, "
          f"{args.runs} runs, µs per line")
    summary = {"rclpy": [], "NodeLog": []}
    for run in range(args.runs):
        for kind in ("rclpy", "NodeLog"):
            t = measure(kind, args.lines)
            rest = t[1:]
            figures = (t[0], np.median(rest), np.percentile(rest, 99), rest.max())
            summary[kind].append(figures)
            print(f"  run {run} {kind:8s}: first {figures[0]:9.1f}, median {figures[1]:7.1f}, p99 {figures[2]:7.1f}, "
                  f"max {figures[3]:8.1f}", flush=True)
    print("summary (medians over the runs) and ratio rclpy / NodeLog:")
    med = {k: np.median(np.array(v), axis=0) for k, v in summary.items()}
    for label, i in (("first line", 0), ("median line", 1), ("p99 line", 2)):
        print(f"  {label:11s}: rclpy {med['rclpy'][i]:9.1f} µs, NodeLog {med['NodeLog'][i]:7.1f} µs, "
              f"ratio {med['rclpy'][i] / med['NodeLog'][i]:6.1f}")


if __name__ == "__main__":
    main()
