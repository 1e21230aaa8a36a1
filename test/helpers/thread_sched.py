"""The kernel's view of a process's threads' scheduling (no pytest, no rclpy: also imported by the child process of
test_runtime's time-slice test)."""
from __future__ import annotations

import os


def thread_slices(pid: int) -> set:
    """{se.slice in ns} over every thread of process `pid` (from the kernel, /proc/PID/task/TID/sched)."""
    out = set()
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/sched") as f:
                out.update(int(line.split(":")[1]) for line in f if line.startswith("se.slice"))
        except (FileNotFoundError, ProcessLookupError):
            continue
    return out
