"""How a loop node is scheduled once it is ready (the driver's and the controller's `realtime_priority` and
`time_slice` parameters, issue 11): SCHED_FIFO when asked and granted, otherwise normal scheduling with a short
time slice and 1 µs of timer slack. No rclpy here (the benchmark of the time slice imports it alone).

Why a time slice: Linux >= 6.12 schedules normal tasks with EEVDF, where a task may ask for its own slice
(sched_attr.sched_runtime, no privilege needed). A task that wakes with a shorter slice than the running one
preempts it (PREEMPT_SHORT); with the default slice (0.75 ms × (1 + log2 CPUs), 1.5 ms on 2 CPUs) a node woken by
its sample waits for a CPU-bound process's slice to end. The slice must cover the node's longest burst of work
after a wake-up: a task running past its slice beside a CPU-bound one is preempted and waits a whole slice of
the other's. bench/bench_time_slice.py measures both effects, on one CPU beside one CPU-bound process.
"""
from __future__ import annotations

import ctypes
import os

__all__ = ["HEAP_MMAP_THRESHOLD", "HEAP_TRIM_THRESHOLD", "PR_SET_TIMERSLACK", "TIMER_SLACK_NS", "TIME_SLICE_DOC",
           "TIME_SLICE_S", "keep_large_allocations", "request_time_slice", "set_realtime_priority", "set_scheduling"]

#: sched_setattr / sched_getattr system call numbers (Linux; the Python os module has neither)
_SCHED_ATTR_SYSCALLS = {"x86_64": (314, 315), "aarch64": (274, 275)}
PR_SET_TIMERSLACK = 29
#: Timer slack of the thread that spins the executor at normal scheduling, ns. Linux's default, 50 µs, is how late
#: a timed wait (rcl_wait's) may end; rclpy's waits are the loop's sleeps (a thread at SCHED_FIFO has none).
TIMER_SLACK_NS = 1_000
#: s, the nodes' default `time_slice`: longer than a node's burst of work after a wake-up (the driver's tick:
#: `spin_wait` 0.2 ms + the publish; a command or state callback: ~0.1-0.2 ms), shorter than a CPU-bound
#: process's default slice (1.5-3 ms). The kernel clamps requests to 0.1-100 ms.
TIME_SLICE_S = 5e-4
#: The nodes' `time_slice` parameter description.
TIME_SLICE_DOC = ("at normal scheduling: the time slice asked of the fair scheduler for the node's threads once it "
                  "is ready, s (Linux >= 6.12, clamped to 0.1-100 ms: a node that wakes with a shorter slice "
                  "preempts a CPU-bound process), 0 = the kernel's default")


def set_realtime_priority(priority: int) -> str:
    """SCHED_FIFO at `priority` (1-99) for every thread of this process — the executor's and the DDS threads that
    receive the samples (a state waiting in a normal-priority DDS thread waits behind any CPU-bound process);
    threads started later inherit it. What ros2_control's `thread_priority` does for its loop. 0 = normal
    scheduling. Refused (no CAP_SYS_NICE / RLIMIT_RTPRIO) -> the process keeps normal scheduling. Returns the
    status for diagnostics: "P (SCHED_FIFO)", "P refused (reason): normal scheduling" or "0 (normal
    scheduling)". Measured here (realtime 1 kHz loop, one CPU-bound process beside it, bench_loop_stress
    --scheduling normal fifo): 88-91 % of the samples answered in the worst 1 s window at normal scheduling,
    99.2-100 % with the driver at 40 and the controller at 30. All threads or none: a refusal undoes the rest."""
    if not priority:
        return "0 (normal scheduling)"
    param = os.sched_param(int(priority))
    tids = _threads()
    for k, tid in enumerate(tids):
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:
            continue                                   # a thread that has just ended
        except (OSError, AttributeError) as exc:
            for done in tids[:k]:                      # undo: all threads or none
                try:
                    os.sched_setscheduler(done, os.SCHED_OTHER, os.sched_param(0))
                except OSError:
                    pass
            return f"{priority} refused ({exc}): normal scheduling"
    return f"{priority} (SCHED_FIFO)"


class _SchedAttr(ctypes.Structure):
    """struct sched_attr (include/uapi/linux/sched/types.h): sched_runtime is, for a SCHED_OTHER task, the time
    slice it asks the fair scheduler for (Linux >= 6.12, EEVDF; clamped to 0.1-100 ms; 0 = the default)."""
    _fields_ = [("size", ctypes.c_uint32), ("sched_policy", ctypes.c_uint32), ("sched_flags", ctypes.c_uint64),
                ("sched_nice", ctypes.c_int32), ("sched_priority", ctypes.c_uint32),
                ("sched_runtime", ctypes.c_uint64), ("sched_deadline", ctypes.c_uint64),
                ("sched_period", ctypes.c_uint64), ("sched_util_min", ctypes.c_uint32),
                ("sched_util_max", ctypes.c_uint32)]


def _threads() -> list:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def request_time_slice(slice_s: float) -> str:
    """At normal scheduling: ask the fair scheduler for a `slice_s` time slice for every thread of this process
    (sched_attr.sched_runtime; threads started later inherit it) and 1 µs of timer slack for the calling thread.
    No privilege needed. On Linux >= 6.12 (EEVDF) a waking task whose slice is shorter than the running one's
    preempts it: a node that sleeps between samples is no longer made to wait out a CPU-bound process's slice
    when its sample comes (the module docstring; figures in bench/bench_time_slice.py). Older kernels accept and
    ignore the request: the status says which happened (read back with sched_getattr). Returns "slice X ms" /
    "slice not honoured (...)" / "default slice" (slice_s 0: the kernel's, not changed)."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_TIMERSLACK, TIMER_SLACK_NS, 0, 0, 0)   # cannot fail for a valid value; if it did: +50 µs
    if not slice_s:
        return "default slice"
    calls = _SCHED_ATTR_SYSCALLS.get(os.uname().machine)
    if calls is None:
        return f"slice not honoured (no sched_setattr number known for {os.uname().machine})"
    runtime_ns = int(round(slice_s * 1e9))
    for tid in _threads():
        attr = _SchedAttr(size=ctypes.sizeof(_SchedAttr), sched_policy=os.SCHED_OTHER,
                          sched_nice=os.getpriority(os.PRIO_PROCESS, tid), sched_runtime=runtime_ns)
        if libc.syscall(calls[0], tid, ctypes.byref(attr), 0) != 0:
            errno = ctypes.get_errno()
            if errno == 3:                              # ESRCH: a thread that has just ended
                continue
            return f"slice not honoured (sched_setattr: {os.strerror(errno)})"
    got = _SchedAttr()
    if libc.syscall(calls[1], 0, ctypes.byref(got), ctypes.sizeof(_SchedAttr), 0) != 0 or not got.sched_runtime:
        return "slice not honoured (this kernel has no per-task slice: Linux >= 6.12)"
    return f"slice {got.sched_runtime * 1e-6:g} ms"


#: mallopt parameters (glibc malloc.h) and the values `keep_large_allocations` sets: allocations up to 32 MiB (glibc's
#: largest threshold on 64-bit) come from the heap, and up to 64 MiB of freed heap is kept, not returned
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
HEAP_MMAP_THRESHOLD = 32 << 20
HEAP_TRIM_THRESHOLD = 64 << 20


def keep_large_allocations() -> str:
    """Keep large allocations on the heap (glibc's mallopt: M_MMAP_THRESHOLD 32 MiB, M_TRIM_THRESHOLD 64 MiB),
    the first step of the usual realtime memory set-up. glibc maps each block above its threshold (128 KiB at
    first, raised as mapped blocks are freed) fresh from the kernel and unmaps it when freed, and trims the heap's
    freed top: every page of such a block is then a page fault on first touch, again for each message. Measured
    here: taking one 0.72 MB JointTrajectory (raw bytes, what `subscribe_bounded` does before it can refuse it
    by its size) held the GIL for 1.3 ms (p50 of 110), 0.17 ms with this setting: one oversized goal in a flood
    cost the loop an answer. The memory kept is bounded by the largest messages in flight (a node's subscription
    depths × the largest message, 32 MiB a block at most), and it is reused, not grown. Returns the status for
    diagnostics: "heap up to 32 MiB" or "not set (...)" (no glibc: another C library keeps its own policy)."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError) as exc:
        return f"not set ({exc})"
    if not (mallopt(M_MMAP_THRESHOLD, HEAP_MMAP_THRESHOLD) and mallopt(M_TRIM_THRESHOLD, HEAP_TRIM_THRESHOLD)):
        return "not set (mallopt refused)"
    return f"heap up to {HEAP_MMAP_THRESHOLD >> 20} MiB"


def set_scheduling(priority: int, slice_s: float) -> str:
    """The scheduling of a loop node once it is ready: SCHED_FIFO at `priority` (1-99, `set_realtime_priority`);
    at normal scheduling (0, or refused) the `slice_s` time slice (`request_time_slice`). Returns the status for
    diagnostics, e.g. "40 (SCHED_FIFO)" or "0 (normal scheduling); slice 0.1 ms"."""
    status = set_realtime_priority(priority)
    if "SCHED_FIFO" in status:
        return status
    return f"{status}; {request_time_slice(slice_s)}"
