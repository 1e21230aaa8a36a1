"""The nodes' time slice (issue 11; `time_slice`, omx_control.ros.scheduling): wake-up lateness of a 1 kHz loop
beside a CPU-bound process, with the kernel's default slice and with the nodes' default, measured in one run.

    .venv/bin/python bench/bench_time_slice.py [--seconds 4] [--repeats 2] [--cpu N]

Both processes are pinned to one CPU (the last, or --cpu), so the figures show the scheduler's choice, not where
the load balancer put them. The loop stands in for a node at normal scheduling: every 1 ms it sleeps until
`spin` before its deadline, busy-waits to it, records how late it got there, then works `work` µs. Profiles:
- "callback": spin 0, 150 µs of work: a node woken by its sample (the controller's state, the driver's command);
- "tick": spin 200 µs, 100 µs of work: the driver's tick (config/driver.yaml spin_wait) and its publish.
Each profile runs idle (no other process on the CPU) and busy, with time_slice 0 (the kernel's default, 1.5-3 ms
for a CPU-bound process) and with the nodes' TIME_SLICE_S, set by `request_time_slice` (the nodes' code; it also
sets 1 µs of timer slack, in every case). Prints per case the lateness p50 / p99 / p99.9 / max (µs) and the
periods more than 1 ms late, and per busy profile the ratios default / nodes' slice. No asserts on time.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "test"), str(REPO)]
from helpers.hog import cpu_hog  # noqa: E402  (no ROS, no conftest)

PROFILES = {"callback": (0.0, 150.0), "tick": (200.0, 100.0)}     # (spin µs, work µs)


def child(spin_us: float, work_us: float, slice_s: float, seconds: float) -> None:
    """The measured loop (this process, pinned by the parent): prints its lateness samples' figures as JSON."""
    import numpy as np

    from omx_control.ros.scheduling import request_time_slice
    status = request_time_slice(slice_s)
    clock, period = time.monotonic_ns, 1_000_000
    spin, work = int(spin_us * 1e3), int(work_us * 1e3)
    late = np.zeros(int(seconds * 1000) + 10, dtype=np.int64)
    count = 0
    deadline = clock() + period
    end = deadline + int(seconds * 1e9)
    while deadline < end and count < len(late):
        wait = deadline - spin - clock()
        if wait > 0:
            time.sleep(wait * 1e-9)
        while clock() < deadline:
            pass
        late[count] = clock() - deadline
        count += 1
        start = clock()
        while clock() - start < work:
            pass
        deadline += period
        while deadline < clock():                       # periods missed entirely: late by more than a period
            late[count] = clock() - deadline
            count += 1
            deadline += period
    us = late[:count] * 1e-3
    print(json.dumps({"status": status, "n": count, "p50": float(np.percentile(us, 50)),
                      "p99": float(np.percentile(us, 99)), "p999": float(np.percentile(us, 99.9)),
                      "max": float(us.max()), "over_1ms": float(np.mean(us > 1000.0))}))


def run_case(cpu: int, profile: str, slice_s: float, busy: bool, seconds: float) -> dict:
    spin, work = PROFILES[profile]
    with cpu_hog(cpu=cpu) if busy else contextlib.nullcontext():
        time.sleep(0.2)
        out = subprocess.run([sys.executable, __file__, "--child", str(spin), str(work), str(slice_s), str(seconds)],
                             capture_output=True, text=True, timeout=seconds + 60,
                             preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))
    if out.returncode != 0:
        raise SystemExit(f"bench_time_slice: the loop failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(*(float(a) for a in sys.argv[2:6]))
        return
    from omx_control.ros.scheduling import TIME_SLICE_S
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="per case (default 4)")
    parser.add_argument("--repeats", type=int, default=2, help="rounds of every case, interleaved (default 2)")
    parser.add_argument("--cpu", type=int, default=None, help="the CPU to pin to (default: the last allowed)")
    args = parser.parse_args()
    cpu = args.cpu if args.cpu is not None else max(os.sched_getaffinity(0))
    slices = {"default slice": 0.0, f"time_slice {TIME_SLICE_S * 1e3:g} ms": TIME_SLICE_S}
    print(f"bench_time_slice: 1 kHz loop pinned to CPU {cpu}, {args.seconds:g} s per case, {args.repeats} round(s); "
          f"kernel {os.uname().release}; lateness in µs")
    results: dict = {}
    for rnd in range(args.repeats):
        for profile in PROFILES:
            for busy in (False, True):
                for label, slice_s in slices.items():
                    r = run_case(cpu, profile, slice_s, busy, args.seconds)
                    key = (profile, "busy" if busy else "idle", label)
                    results.setdefault(key, []).append(r)
                    print(f"  round {rnd} {profile:8s} {key[1]:4s} {label:18s}: p50 {r['p50']:7.1f}"
                          f"  p99 {r['p99']:7.1f}  p99.9 {r['p999']:7.1f}  max {r['max']:7.1f}"
                          f"  > 1 ms {100 * r['over_1ms']:5.2f} %"
                          f"  ({r['status']})", flush=True)
    print("summary (worst round per case; ratio = default slice / nodes' time_slice, busy):")
    default, ours = slices
    for profile in PROFILES:
        for load in ("idle", "busy"):
            for label in slices:
                rs = results[(profile, load, label)]
                print(f"  {profile:8s} {load:4s} {label:18s}: p99 {max(r['p99'] for r in rs):7.1f}  p99.9 "
                      f"{max(r['p999'] for r in rs):7.1f}  > 1 ms {100 * max(r['over_1ms'] for r in rs):5.2f} %")
        a, b = results[(profile, "busy", default)], results[(profile, "busy", ours)]
        p999 = max(r["p999"] for r in a) / max(max(r["p999"] for r in b), 1e-9)
        over_a, over_b = max(r["over_1ms"] for r in a), max(r["over_1ms"] for r in b)
        print(f"  {profile:8s} busy ratio: p99.9 {p999:.1f}x, periods > 1 ms late {100 * over_a:.2f} % vs "
              f"{100 * over_b:.2f} %")


if __name__ == "__main__":
    main()
