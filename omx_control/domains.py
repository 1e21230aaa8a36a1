"""ROS domain ids held for the lifetime of a process, so concurrent test sessions (and `omx_demo` runs) on one host
never share one.

ROS 2 documents domain ids 0–101 as safe on Linux (above 101 the DDS ports of a participant reach the
ephemeral port range, where the kernel hands the same ports to other sockets and discovery flakes), and 0 is
every ROS install's default. `hold_domain` picks a free id in [1, 101] and holds it with an exclusive `flock` on
a file under the temp dir: the lock lives as long as the returned handle (or the process: the kernel drops it
when the process dies, however it dies), and is not inherited by child processes (close_fds). Sessions that use
this module never collide; a process outside it that picks a held id by chance is not prevented, but the tests
that need a quiet graph check for foreign publishers first.
"""
from __future__ import annotations

import fcntl
import os
import random
import tempfile
from pathlib import Path

FIRST, LAST = 1, 101                       # the safe range without 0 (the default domain)
LOCKS = Path(tempfile.gettempdir()) / "omx_control_ros_domains"


class HeldDomain:
    """One held domain id: `id` (int); `release()` frees it (also at garbage collection / process exit)."""

    def __init__(self, domain_id: int, handle) -> None:
        self.id = domain_id
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()           # closing the file drops the flock
            self._handle = None


def hold_domain(exclude=(), rng=None) -> HeldDomain:
    """A domain id in [1, 101] no other holder has (and not in `exclude`), held until released; RuntimeError when
    all 101 are held."""
    rng = rng or random.Random(os.getpid() * 1_000_003 + int.from_bytes(os.urandom(4), "little"))
    LOCKS.mkdir(exist_ok=True)
    candidates = [d for d in range(FIRST, LAST + 1) if d not in set(exclude)]
    rng.shuffle(candidates)
    for domain_id in candidates:
        handle = open(LOCKS / f"{domain_id}.lock", "a+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")   # for a human looking: who holds it
        handle.flush()
        return HeldDomain(domain_id, handle)
    raise RuntimeError(f"all ROS domain ids {FIRST}-{LAST} are held by other processes (locks in {LOCKS})")


def is_held_elsewhere(domain_id: int) -> bool:
    """True when another open handle (this process's or another's) holds `domain_id`'s lock."""
    LOCKS.mkdir(exist_ok=True)
    with open(LOCKS / f"{domain_id}.lock", "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(handle, fcntl.LOCK_UN)
        return False


def own_ros_graph(*, keep_caller: bool = False, held: HeldDomain | None = None) -> HeldDomain | None:
    """Put this process, and every process it starts with os.environ, on a ROS graph of its own; call it before
    rclpy.init. ROS_DOMAIN_ID becomes a free id, held until the process ends (`held`: the one this process already
    holds, e.g. a test session re-asserting its own). Discovery is limited to localhost:
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, and the deprecated ROS_LOCALHOST_ONLY is removed. Then comes the
    package's transport (`omx_control.ros.transport.configure`: UDPv4, no shared memory, as the nodes use).
    keep_caller (omx_demo): a ROS_DOMAIN_ID or discovery range the caller set is kept. Returns the held domain (None
    when the caller's id was kept); keep a reference to it while the graph is in use."""
    from .ros.transport import configure          # no rclpy there

    if not (keep_caller and "ROS_DOMAIN_ID" in os.environ):
        held = held or hold_domain()
        os.environ["ROS_DOMAIN_ID"] = str(held.id)
    if not (keep_caller and "ROS_AUTOMATIC_DISCOVERY_RANGE" in os.environ):
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ.pop("ROS_LOCALHOST_ONLY", None)
    configure()
    return held
