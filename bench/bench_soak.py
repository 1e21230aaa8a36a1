"""Soak (issue 9): the realtime 1 kHz loop recorded for minutes, then the bag analysed.

    .venv/bin/python bench/bench_soak.py [--minutes 10] [--goal-period 30]

The loop as a user starts it (test/helpers/loop_harness.py: `omx_driver --params-file config/driver.yaml`,
`omx_controller --params-file config/controller.yaml`), plus `omx_recorder` on joint_states, reference,
goal_current, goal and diagnostics. A goal every `--goal-period` s (seed 000's π/4 pose and a move from it),
so the bag has steps to analyse. Every 10 s: the resident memory (VmRSS) of the three processes.

Prints, with the targets of issue 9:
- lost joint_states: the driver's published samples between its first and last diagnostics in the bag (its
  `ticks` counter: one sample per tick) minus the bag's joint_states stamped in that interval (target 0);
- RSS growth of each process after the first minute (target <= 5 MiB);
- bag write throughput (messages/s, MB/s) and size;
- the analysis of the whole bag (`omx_analyze`'s `analyse`): seconds (target <= 10 s) and messages per second,
  beside a baseline measured on the same bag in the same run: reading every joint_states and reference message
  through rosbags' deserializer (what the analyser did before its bulk decoder), and the ratio.
Exit 1 when a target is missed.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "test"), str(REPO)]

import numpy as np  # noqa: E402

from conftest import BIN  # noqa: E402  (conftest: this process's ROS domain, localhost discovery)
from helpers.loop_harness import GOAL, HOLD, RealtimeLoop  # noqa: E402

TOPICS = ("joint_states", "reference", "goal_current", "goal", "diagnostics")
RSS_GROWTH_MIB = 5.0
ANALYSIS_S = 10.0


def rss_mib(pid: int) -> float:
    """Resident memory of a process (MiB), from /proc/PID/status (nan once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def bag_size(bag: Path) -> int:
    return sum(p.stat().st_size for p in bag.glob("*") if p.is_file()) if bag.exists() else 0


def driver_ticks(bag: Path) -> list[tuple[int, int]]:
    """[(stamp ns, ticks)] of the driver's bus status in the bag's diagnostics, in bag order."""
    from rosbags.highlevel import AnyReader
    from omx_control.bags.writer import typestore
    out = []
    with AnyReader([bag], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == "/diagnostics"]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            for status in msg.status:
                if status.name == "omx_driver: bus":
                    values = {kv.key: kv.value for kv in status.values}
                    if "ticks" in values:
                        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                        out.append((stamp, int(values["ticks"])))
    return out


def joint_state_stamps(bag: Path) -> np.ndarray:
    """Every joint_states stamp in the bag (ns), through the analyser's decoder."""
    from rosbags.highlevel import AnyReader
    from omx_control.bags import analyze
    from omx_control.bags.writer import typestore
    with AnyReader([bag], default_typestore=typestore()) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/joint_states"]
        raws = [(log, raw) for _, log, raw in reader.messages(connections=[conn])]
        columns = analyze.decode_joint_states(raws, lambda raw: reader.deserialize(raw, conn.msgtype))
    if len(columns) != len(raws):
        print(f"  note: {len(raws) - len(columns)} joint_states messages repeat a stamp")
    return columns.stamp


def baseline_read(bag: Path) -> tuple[float, int]:
    """Seconds to read every joint_states and reference message through rosbags' deserializer, and how many."""
    from rosbags.highlevel import AnyReader
    from omx_control.bags.writer import typestore
    start, count = time.perf_counter(), 0
    with AnyReader([bag], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in ("/joint_states", "/reference")]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            _ = (msg.header.stamp.sec, msg.position, msg.velocity, msg.effort)
            count += 1
    return time.perf_counter() - start, count


def soak(workdir: Path, minutes: float, goal_period: float) -> tuple[Path, dict, dict]:
    """Run the loop + recorder; returns the bag, the RSS samples {name: [(t s, MiB)]} and the exit codes."""
    bag = workdir / "bag"
    loop = RealtimeLoop(workdir / "loop", observe="sampled")
    rss = {"driver": [], "controller": [], "recorder": []}
    codes = {}
    try:
        loop.wait_answering()
        recorder = loop._launch("recorder", [BIN / "omx_recorder", "-o", bag, "--topics", *TOPICS])
        for topic in ("joint_states", "reference", "diagnostics"):
            assert recorder.wait_for_output(f"receiving /{topic}", 60.0), recorder.stdout + recorder.stderr
        procs = {"driver": loop.driver, "controller": loop.controller, "recorder": recorder}
        started = time.monotonic()
        next_goal, next_sample, target = started, started, HOLD
        print(f"soak: {minutes:g} min of the realtime 1 kHz loop recorded into {bag}", flush=True)
        while (elapsed := time.monotonic() - started) < minutes * 60.0:
            now = time.monotonic()
            if now >= next_goal:
                loop.goal(target)
                target = GOAL if target is HOLD else HOLD
                next_goal += goal_period
            if now >= next_sample:
                for name, proc in procs.items():
                    rss[name].append((elapsed, rss_mib(proc.pid)))
                print(f"  {elapsed:6.0f} s  RSS MiB " + "  ".join(f"{n} {v[-1][1]:.1f}" for n, v in rss.items())
                      + f"  bag {bag_size(bag) / 2**20:.0f} MiB", flush=True)
                next_sample += 10.0
            for name, proc in procs.items():
                if not proc.running:
                    raise RuntimeError(f"{name} exited with {proc.returncode}: {proc.stderr[-2000:]}")
            time.sleep(0.2)
        codes["recorder"] = recorder.stop(timeout=60)
    finally:
        ctrl, drv = loop.stop()
        codes.update(controller=ctrl, driver=drv)
    return bag, rss, codes


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="recording time, minutes (default 10)")
    parser.add_argument("--goal-period", type=float, default=30.0, help="s between goals (default 30)")
    args = parser.parse_args()
    from omx_control.bags import analyze
    with tempfile.TemporaryDirectory(prefix="bench_soak_") as tmp:
        workdir = Path(tmp)
        t_record = time.monotonic()
        bag, rss, codes = soak(workdir, args.minutes, args.goal_period)
        seconds = time.monotonic() - t_record
        ticks = driver_ticks(bag)
        stamps = joint_state_stamps(bag)
        (s0, k0), (s1, k1) = ticks[0], ticks[-1]
        published = k1 - k0
        in_bag = int(np.count_nonzero((stamps > s0) & (stamps <= s1)))
        lost = published - in_bag
        growth = {}
        for name, samples in rss.items():
            after = [v for t, v in samples if t >= 60.0]
            growth[name] = max(after) - after[0] if after else float("nan")
        size = bag_size(bag)
        t = time.perf_counter()
        result = analyze.analyse(bag)
        analysis_s = time.perf_counter() - t
        read_msgs = sum(n for topic, n in result["topics"].items() if topic in ("/joint_states", "/reference"))
        base_s, base_msgs = baseline_read(bag)
        total = sum(result["topics"].values())

        print()
        print(f"exit codes: {codes}")
        print(f"joint_states: driver published {published} between its diagnostics at "
              f"{(s1 - s0) * 1e-9:.1f} s apart, bag holds {in_bag} of them: lost {lost} (target 0)")
        for name in rss:
            first = [v for t, v in rss[name] if t >= 60.0]
            print(f"RSS {name:10s}: {first[0] if first else float('nan'):.1f} MiB at 1 min, growth after it "
                  f"{growth[name]:+.2f} MiB (target <= {RSS_GROWTH_MIB:g})")
        print(f"bag: {total} messages ({', '.join(f'{k} {v}' for k, v in sorted(result['topics'].items()))}), "
              f"{size / 2**20:.1f} MiB; write throughput {total / seconds:.0f} messages/s, "
              f"{size / seconds / 1e6:.2f} MB/s over {seconds:.0f} s")
        print(f"analysis (omx_analyze): {analysis_s:.2f} s for the whole bag (target <= {ANALYSIS_S:g} s), "
              f"{read_msgs / analysis_s:.0f} joint_states + reference messages/s, {len(result['segments'])} segments")
        print(f"baseline (rosbags' deserializer, same bag): {base_s:.2f} s for {base_msgs} messages, "
              f"{base_msgs / base_s:.0f} messages/s; the analyser is {base_s / analysis_s:.1f}x faster "
              "(and does the analysis too)")
        ok = (lost == 0 and all(c == 0 for c in codes.values()) and analysis_s <= ANALYSIS_S
              and all(g <= RSS_GROWTH_MIB for g in growth.values()))
        print("targets:", "met" if ok else "NOT met")
        return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
