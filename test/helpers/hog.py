"""One CPU-bound process beside the loop (issue 11's "busy machine"), for tests and benchmarks. No ROS, no
conftest: the benchmarks that set up their own ROS domain import it too.

    with cpu_hog():              # a Python busy loop until the block ends (killed, reaped)
        ...
    with cpu_hog(cpu=1):         # pinned to CPU 1 (bench_time_slice: the loop and the hog on one CPU)
        ...
"""
from __future__ import annotations

import os
import subprocess
import sys
from contextlib import contextmanager


@contextmanager
def cpu_hog(cpu: int | None = None):
    """One CPU-bound process (a Python busy loop, its own session) for the duration of the block; `cpu`: the one
    CPU it may run on (default: any)."""
    pin = None if cpu is None else (lambda: os.sched_setaffinity(0, {cpu}))
    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                            preexec_fn=pin)
    try:
        yield proc
    finally:
        proc.kill()
        proc.wait()
