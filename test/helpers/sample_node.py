"""A tiny node exercising omx_control.ros.runtime, run as ``sys.executable test/helpers/sample_node.py``
(with the repository on PYTHONPATH, as the ``launch`` fixture does).

Echo: every ``ping`` JointState (names must be ``names``) is answered on ``pong`` with
position × ``gain``, the same names and the same stamp. Bad pings are counted through
ThrottledWarnings (one stderr line per reason per second). Prints ``sample_node: ready`` on stdout
once spinning, ``sample_node: covered`` as soon as the start-up signal handlers are installed
(before rclpy is imported) and ``sample_node: initialising`` when __init__ starts.

Parameters (all with descriptors):
    gain         double in [0, 10]        multiplier of the echoed positions
    names        string array             expected joint names (default ["a", "b"])
    offsets      double array, empty      unused; proves an empty typed array can be declared
    init_delay   double >= 0, s           sleep in __init__ (Ctrl-C during start-up tests)
    fail_config  bool                     raise ConfigError from __init__ (exit 2 path)
    exit_after   double, s (<= 0: never)  request_exit(exit_code) after this long
    exit_code    int in [0, 255]
    ping_delay   double >= 0, s           sleep inside the ping callback (a slow / stuck callback)
    exit_spins   int >= 0                 request_exit(exit_code) from on_spin after this many spins
                                          (0: never); prints "sample_node: spins N" then
"""
import omx_control.ros  # first: start-up signal cover (needs the repo on sys.path)
print("sample_node: covered", flush=True)   # marker: signals from here on must be quiet

import sys  # noqa: E402
import time  # noqa: E402

from omx_control.ros import runtime  # noqa: E402  (rclpy, numpy: ~0.2-0.3 s)
from omx_control.errors import ConfigError  # noqa: E402
from omx_control.joint_io import JointInputError, JointOrder  # noqa: E402

from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402


class SampleNode(Node):
    """Echo node: ping → pong (position × gain, same stamp)."""

    NODE_NAME = "sample_node"

    def __init__(self) -> None:
        super().__init__(self.NODE_NAME)
        print("sample_node: initialising", flush=True)
        self.gain = runtime.declare(self, "gain", 2.0, "multiplier of echoed positions, 1",
                                    float_range=(0.0, 10.0))
        names = runtime.declare(self, "names", ["a", "b"], "expected joint names")
        self.offsets = runtime.declare(self, "offsets", [], "unused empty double array, rad",
                                       array_type=float)
        delay = runtime.declare(self, "init_delay", 0.0, "sleep in __init__, s",
                                float_range=(0.0, 60.0))
        fail = runtime.declare(self, "fail_config", False, "raise ConfigError in __init__")
        exit_after = runtime.declare(self, "exit_after", 0.0, "request_exit after this, s (<=0 never)")
        self.exit_code = runtime.declare(self, "exit_code", 0, "status for request_exit",
                                         int_range=(0, 255))
        self.exit_spins = runtime.declare(self, "exit_spins", 0, "on_spin calls before request_exit",
                                          int_range=(0, 1_000_000))
        self.ping_delay = runtime.declare(self, "ping_delay", 0.0, "sleep in the ping callback, s",
                                          float_range=(0.0, 3600.0))
        if fail:
            raise ConfigError("fail_config is true: expected false (test of the exit-2 path)")
        if delay > 0:
            time.sleep(delay)
        self.order = JointOrder(names)
        self.names = list(names)
        self.warnings = runtime.ThrottledWarnings(self, period=1.0)
        self.pong = self.create_publisher(JointState, "pong", runtime.SENSOR_QOS)
        self.create_subscription(JointState, "ping", self.on_ping, runtime.SENSOR_QOS)
        if exit_after > 0:
            self._exit_timer = self.create_timer(exit_after, self.on_exit_timer)
        self.spins = 0
        print("sample_node: ready", flush=True)

    def on_ping(self, msg: JointState) -> None:
        if self.ping_delay > 0:
            print("sample_node: ping received", flush=True)
            time.sleep(self.ping_delay)
        try:
            q = self.order.order(msg.name, msg.position, field="position", limit=1e6)
        except JointInputError as err:
            self.warnings.note(err.reason, str(err))
            return
        self.pong.publish(runtime.joint_state(self.names, msg.header.stamp, position=q * self.gain))

    def on_exit_timer(self) -> None:
        runtime.request_exit(self.exit_code)

    def on_spin(self) -> None:
        self.spins += 1
        if self.spins == self.exit_spins:
            print(f"sample_node: spins {self.spins}", flush=True)
            runtime.request_exit(self.exit_code)


def main(args=None) -> int:
    import os
    # SAMPLE_NODE_EXECUTOR=single|events: which executor run_node spins with (measure_runtime.py)
    return runtime.run_node(SampleNode, args, executor=os.environ.get("SAMPLE_NODE_EXECUTOR", "events"))


if __name__ == "__main__":
    sys.exit(main())
