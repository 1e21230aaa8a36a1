"""`omx_recorder`: record topics into a rosbag2 MCAP bag (node `omx_recorder`, DESIGN §3).

    omx_recorder -o DIR [--topics joint_states reference ...] [--duration S] [--ros-args ...]
    omx_recorder --reindex DIR          recover a bag left by a killed recorder

A thin node over `omx_control.bags.writer.BagWriter`: each topic is subscribed once a publisher of it is
seen, with the QoS that matches its publishers (reliable only if every publisher is reliable, transient
local only if every one is: so a latched goal published before the recording is kept too), raw
(``raw=True``: the serialized bytes go to the bag unconverted), on the EventsExecutor (a 1 kHz topic
loses messages with ``spin_once`` on the default executor). Bag time stamp = receive time (system clock, ns),
as ``ros2 bag record``; the messages keep their own ``header.stamp``.

SIGINT/SIGTERM or --duration → the bag is flushed and closed (metadata.yaml written), exit 0. An existing
DIR → one line on stderr, exit 2 (a bag is never overwritten). A write error (disk full, permissions) →
one line naming the file and the reason, exit 1; the chunks already on disk are recovered by --reindex.
Messages wait in memory at most --chunk-period s (default 0.5), so a recorder killed with SIGKILL loses at
most about that much of the recording; --reindex DIR rewrites its MCAP file complete and writes
metadata.yaml (like ``ros2 bag reindex``).
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time

from omx_control.ros import runtime  # first: covers Ctrl-C during the imports below

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args

from omx_control.bags.writer import (DEFAULT_CHUNK_PERIOD_S, BagError, BagWriter, make_qos,
                                     reindex)
from omx_control.errors import ConfigError
from omx_control.ros.log import NodeLog
from omx_control.cli.args import OneLineParser

PROGRAM = "omx_recorder"
DEFAULT_TOPICS = ("joint_states", "reference", "goal_current", "goal_effort", "goal", "goal_pose", "trajectory",
                  "diagnostics")
#: reader history: 1 s of a 1 kHz topic, so a stall of the recorder (GC, a chunk write) loses nothing
READER_DEPTH = 1000
DISCOVERY_PERIOD_S = 0.1


def matching_qos(publishers) -> QoSProfile:
    """Subscription QoS that matches every publisher in ``publishers`` (rclpy TopicEndpointInfo list)."""
    profiles = [info.qos_profile for info in publishers]
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(depth=READER_DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def offered_qos(publishers) -> list:
    """The publishers' QoS profiles as rosbags Qos (the bag's ``offered_qos_profiles``)."""
    return [make_qos(p.reliability, p.durability, p.depth, p.history, p.liveliness)
            for p in (info.qos_profile for info in publishers)]


class Recorder(Node):
    """Subscribes to the requested topics as their publishers appear and writes every message to ``bag``."""

    NODE_NAME = PROGRAM

    def __init__(self, bag: BagWriter, topics, duration_s: float = 0.0) -> None:
        super().__init__(self.NODE_NAME)
        self.log = NodeLog(self.get_logger())   # ~9 µs a line (rclpy's ~0.4 ms): the recorder takes 1 kHz topics
        self.bag = bag
        self.waiting = {self.resolve_topic_name(t): t for t in topics}   # resolved name → as given
        self.error = None
        self._subscriptions_by_topic = {}
        self._all_subscribed = False
        self._silent = set()                 # subscribed topics whose first message has not come yet
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._deadline = time.monotonic() + duration_s if duration_s > 0 else None
        print(f"{PROGRAM}: recording {', '.join(self.waiting)} into {bag.path}", flush=True)
        self._discovery = None
        self.discover()
        if self.waiting:
            self._discovery = self.create_timer(DISCOVERY_PERIOD_S, self.discover, clock=steady)
        self.create_timer(min(0.25, bag.chunk_period_ns * 0.5e-9), self.flush, clock=steady)

    def discover(self) -> None:
        """Subscribe to every waiting topic that has publishers now."""
        for topic in list(self.waiting):
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            msgtype = publishers[0].topic_type
            del self.waiting[topic]
            if not self.bag.knows_type(msgtype):
                self.log.warning(f"{topic}: type {msgtype} unknown to the Jazzy typestore: not recorded")
                continue
            try:
                self.bag.add_topic(topic, msgtype, offered_qos(publishers))
            except BagError as exc:
                self._failed(exc)
                return
            write = self.bag.write

            def on_message(data: bytes, topic: str = topic) -> None:
                try:
                    write(topic, data, time.time_ns())
                except BagError as exc:
                    self._failed(exc)

            self._subscriptions_by_topic[topic] = self.create_subscription(
                runtime.message_type(msgtype), topic, on_message, matching_qos(publishers), raw=True)
            self.log.info(f"recording {topic} ({msgtype})")
            self._silent.add(topic)
        if not self.waiting and not self._all_subscribed:
            self._all_subscribed = True
            print(f"{PROGRAM}: subscribed to every topic", flush=True)
            if self._discovery is not None:
                self._discovery.cancel()

    def flush(self) -> None:
        """Timer: write out what is due; say once per topic when its first message is in the bag (a subscription
        exists before its publishers have matched it: wait on this line, not on "recording", to start a run)."""
        for topic in [t for t in self._silent if self.bag.counts.get(t, 0)]:
            self._silent.discard(topic)
            print(f"{PROGRAM}: receiving {topic}", flush=True)
        try:
            self.bag.flush_due()
        except BagError as exc:
            self._failed(exc)

    def on_spin(self) -> None:
        if self._deadline is not None and time.monotonic() >= self._deadline:
            runtime.request_exit(0)

    def _failed(self, exc: BagError) -> None:
        if self.error is None:
            self.error = str(exc)
            runtime.request_exit(1)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROGRAM, formatter_class=argparse.RawDescriptionHelpFormatter,
                     description="Record topics into a rosbag2 MCAP bag (DESIGN §3).",
                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("-o", "--output", metavar="DIR", help="bag directory to create (must not exist)")
    parser.add_argument("--topics", nargs="+", default=list(DEFAULT_TOPICS), metavar="TOPIC",
                        help="topics to record (default: %(default)s)")
    parser.add_argument("--duration", type=float, default=0.0, metavar="S",
                        help="stop after S seconds (default: until SIGINT/SIGTERM)")
    parser.add_argument("--chunk-period", type=float, default=DEFAULT_CHUNK_PERIOD_S, metavar="S",
                        help="longest a message waits in memory before it is on disk, s (default %(default)s)")
    parser.add_argument("--reindex", metavar="DIR", help="recover a bag left by a killed recorder, then exit")
    return parser


def _fail(message: str, code: int = 2) -> int:
    print(f"{PROGRAM}: error: {' '.join(message.split())}", file=sys.stderr, flush=True)
    return code


def run_reindex(path: str) -> int:
    try:
        report = reindex(path)
    except BagError as exc:
        return _fail(str(exc))
    if report.stopped_by.startswith("complete"):
        print(f"{PROGRAM}: {path}: {report.stopped_by}", flush=True)
        return 0
    counts = ", ".join(f"{t} {n}" for t, n in report.counts.items()) or "none"
    print(f"{PROGRAM}: reindexed {path}: {report.message_count} messages ({counts}); "
          f"{report.stopped_by}, {report.dropped_bytes} bytes dropped", flush=True)
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        own = remove_ros_args(args=[PROGRAM] + argv)[1:]
    except Exception as exc:  # noqa: BLE001 - rcl's parser: RCLError / ValueError with its C source location
        text = " ".join(str(exc).split()).split(", at /")[0].replace("failed to initialize rcl: ", "")
        return _fail(f"bad --ros-args: {text}")
    args = build_parser().parse_args(own)
    if args.reindex:
        if args.output:
            return _fail("--reindex and -o: give one of them")
        return run_reindex(args.reindex)
    if not args.output:
        return _fail("the bag directory is required: -o DIR (or --reindex DIR)")
    if args.duration < 0 or not args.chunk_period > 0:
        return _fail("--duration must be >= 0 and --chunk-period > 0 (seconds)")
    try:
        bag = BagWriter(args.output, chunk_period=args.chunk_period)
    except BagError as exc:
        return _fail(str(exc))
    recorder = []

    def factory() -> Recorder:
        try:
            node = Recorder(bag, args.topics, args.duration)
        except BagError as exc:
            raise ConfigError(str(exc)) from None
        recorder.append(node)
        return node

    try:
        code = runtime.run_node(factory, [PROGRAM] + argv, executor="events", name=PROGRAM)
    finally:
        try:
            bag.close()
            close_error = None
        except BagError as exc:
            close_error = str(exc)
    if code == 2 and bag.message_count == 0:    # the node never started (bad --ros-args): leave no bag behind
        shutil.rmtree(bag.path, ignore_errors=True)
        return code
    error = recorder[0].error if recorder else None
    if error or close_error:
        return _fail(error or close_error, 1)
    counts = ", ".join(f"{t} {n}" for t, n in bag.counts.items()) or "no messages"
    print(f"{PROGRAM}: wrote {bag.path} ({bag.message_count} messages: {counts})", flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
