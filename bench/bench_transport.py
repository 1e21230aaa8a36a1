"""The nodes' DDS transport (omx_control/ros/transport.py): subscribers joining the realtime driver, on UDPv4 (the
package's default) against Fast DDS's shared memory (OMX_DDS_TRANSPORT=middleware), measured in one run.

    .venv/bin/python bench/bench_transport.py [--rounds 3] [--joiners 12] [--loops 5]

Each measurement runs in a child process whose environment is its variant's, so every participant of ours —
the bench's probe, an observer process (SCHED_FIFO 20), the driver, the controller — uses that transport:
"udpv4" is the package as shipped, "shm" is the package before transport.py (rmw's LOCALHOST: shared memory +
UDPv4). Joiners: the realtime driver alone (config/driver.yaml, 1 kHz), then `--joiners` plain rclpy
subscribers (outside tools: rmw's LOCALHOST, shared memory on, in both variants), one after another, each
living 1.2 s. Prints the driver's skipped periods (its own count of sample periods it could not serve), its
longest stall (`missed_periods_in_a_row`: the most periods missed at one tick), the observer's longest gap between
states, and the rounds with a stall: a gap >= 100 ms (the stall is one block of
~333 ms; skipped periods also add up from many short delays on a loaded host: 198 in a UDPv4 round whose
longest gap was 23.6 ms).
Variants alternate within a round, so both see the same machine.
Loop: `--loops` start-ups of driver + controller per variant, alternating: the answered fraction and answer
latency p50 / p99 over 3 s, 2 s after "ready", from the driver's diagnostics. No asserts.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

import numpy as np  # noqa: E402

#: the environment of every process of a variant (the bench's probe, the observer, the driver, the controller):
#: the package's default, and Fast DDS as rmw sets it up for LOCALHOST (shared memory + UDPv4), as before
#: omx_control.ros.transport. The joining subscribers stand for outside tools: rmw's LOCALHOST in both.
TRANSPORTS = {"udpv4": {"OMX_DDS_TRANSPORT": "udp"},
              "shm": {"OMX_DDS_TRANSPORT": "middleware"}}

OBSERVER = r"""
import os, signal, struct, sys, time
import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node(f"transport_observer_{os.getpid()}")
log = np.zeros((1 << 18, 2), np.int64); n = [0]; stop = [False]
for sig in (signal.SIGINT, signal.SIGTERM):
    signal.signal(sig, lambda *a: stop.__setitem__(0, True))
def on_state(data):
    if n[0] < len(log):
        sec, nsec = struct.unpack_from("<iI", data, 4)
        log[n[0]] = (time.time_ns(), sec * 1_000_000_000 + nsec); n[0] += 1
node.create_subscription(JointState, "joint_states", on_state,
                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)
exe = EventsExecutor(); exe.add_node(node)
for tid in os.listdir("/proc/self/task"):
    try:
        os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(20))
    except OSError:
        pass
print("ready", flush=True)
while not stop[0]:
    exe.spin_once(timeout_sec=0.02)
np.save(sys.argv[1], log[:n[0]])
"""

def joiners_round(joiners, workdir):
    """(In a variant's child.) One driver, one observer, `joiners` subscribers joining: (skipped periods, longest
    observer gap ms, the driver's longest stall in periods)."""
    from helpers.joiners import join
    from helpers.loop_harness import RealtimeLoop   # conftest: this process's ROS domain and the variant's transport
    workdir.mkdir(parents=True, exist_ok=True)
    loop = RealtimeLoop(workdir, start_controller=False, observe="sampled")
    out = workdir / "observer.npy"
    observer = subprocess.Popen([sys.executable, "-c", OBSERVER, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        observer.stdout.readline()
        assert loop.probe.wait_until(lambda: bool(loop.bus()), 60), loop.logs()
        time.sleep(2.0)
        before = int(loop.bus()["skipped_periods"])
        loop.reset_statistics()                     # missed_periods_in_a_row from here
        t0 = time.time_ns()
        join(joiners)                               # outside tools: rmw's LOCALHOST, shared memory on
        time.sleep(1.0)
        bus = loop.fresh_bus(time.time_ns())
        after, in_a_row = int(bus["skipped_periods"]), int(bus["missed_periods_in_a_row"])
    finally:
        observer.send_signal(signal.SIGINT)
        observer.wait(timeout=30)
        loop.stop()
    arrivals = np.load(out)[:, 0]
    arrivals = arrivals[arrivals > t0]
    gap = float(np.diff(arrivals).max() * 1e-6) if arrivals.size > 1 else float("nan")
    return int(after - before), gap, in_a_row


def loop_startup(workdir):
    """(In a variant's child.) Driver + controller: (answered %, latency p50 ms, p99 ms) over 3 s, 2 s after
    ready."""
    from helpers.loop_harness import RealtimeLoop
    loop = RealtimeLoop(workdir, observe="sampled")
    try:
        loop.wait_answering()
        time.sleep(2.0)
        loop.reset_statistics()
        time.sleep(3.0)
        bus = loop.fresh_bus(loop.now_ns())
    finally:
        loop.stop()
    return (100.0 * (1.0 - float(bus["unanswered_fraction"])), 1e3 * float(bus["answer_latency_p50_s"]),
            1e3 * float(bus["answer_latency_p99_s"]))


def run_child(transport, what, joiners, workdir):
    """One measurement in a fresh process whose whole environment is the variant's; returns its JSON figures."""
    env = dict(os.environ, **TRANSPORTS[transport], ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for key in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_BUILTIN_TRANSPORTS", "ROS_DOMAIN_ID"):
        env.pop(key, None)
    out = subprocess.run([sys.executable, __file__, "--child", what, "--joiners", str(joiners),
                          "--workdir", str(workdir)], env=env, capture_output=True, text=True, timeout=900)
    lines = [line for line in out.stdout.splitlines() if line.startswith("RESULT ")]
    if out.returncode or not lines:
        raise RuntimeError(f"{transport} {what} child exited {out.returncode}: {out.stderr[-2000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="joiner rounds per transport (default 3)")
    parser.add_argument("--joiners", type=int, default=12, help="subscribers joining per round (default 12)")
    parser.add_argument("--loops", type=int, default=5, help="loop start-ups per transport (default 5; 0: none)")
    parser.add_argument("--child", choices=("joiners", "loop"), help=argparse.SUPPRESS)
    parser.add_argument("--workdir", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        sys.path[:0] = [str(REPO / "test"), str(REPO)]
        result = joiners_round(args.joiners, args.workdir) if args.child == "joiners" else loop_startup(args.workdir)
        print("RESULT " + json.dumps(result), flush=True)
        return
    workdir = Path(tempfile.mkdtemp(prefix="bench_transport_"))
    print(f"bench_transport: realtime driver 1 kHz; {args.rounds} rounds x {args.joiners} joining subscribers "
          f"per transport; logs in {workdir}", flush=True)
    joins = {t: [] for t in TRANSPORTS}
    for k in range(args.rounds):
        for transport in TRANSPORTS:
            skipped, gap, in_a_row = run_child(transport, "joiners", args.joiners, workdir / f"join_{transport}_{k}")
            joins[transport].append((skipped, gap, in_a_row))
            print(f"  round {k} {transport:6s}: driver skipped {skipped:4d} periods, its longest stall {in_a_row:4d} "
                  f"periods, observer's longest gap {gap:6.1f} ms", flush=True)
    loops = {t: [] for t in TRANSPORTS}
    for k in range(args.loops):
        for transport in TRANSPORTS:
            row = run_child(transport, "loop", 0, workdir / f"loop_{transport}_{k}")
            loops[transport].append(row)
            print(f"  loop {k} {transport:6s}: answered {row[0]:6.2f} %, latency p50 {row[1]:.3f} ms, "
                  f"p99 {row[2]:.3f} ms", flush=True)
    print("bench_transport summary:")
    for transport in TRANSPORTS:
        rows = np.array(joins[transport], float)
        line = f"  {transport:6s}:"
        if len(rows):
            stalls = int((rows[:, 1] >= 100).sum())
            line += (f" joiner rounds with a stall {stalls} of {len(rows)} ({args.joiners * len(rows)} "
                     f"subscribers); skipped periods max {int(rows[:, 0].max())}, the driver's longest stall "
                     f"{int(rows[:, 2].max())} periods, observer's longest gap {rows[:, 1].max():.1f} ms")
        if loops[transport]:
            med = np.median(np.array(loops[transport]), axis=0)
            line += f"; loop median: answered {med[0]:.2f} %, p50 {med[1]:.3f} ms, p99 {med[2]:.3f} ms"
        print(line)


if __name__ == "__main__":
    main()
