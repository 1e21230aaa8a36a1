"""omx_control.ros.runtime: run_node's exit contract, parameter helpers, stamps, throttled warnings.

Process tests start test/helpers/sample_node.py (an echo node built on the runtime) in the
session's isolated ROS domain (conftest) and talk to it with the in-process probe.
"""
from __future__ import annotations

import re
import subprocess
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from omx_control.ros import runtime
from sensor_msgs.msg import JointState

SAMPLE = "test/helpers/sample_node.py"


def start_sample(launch, *params: str):
    args = [sys.executable, SAMPLE]
    if params:
        args += ["--ros-args", *[a for p in params for a in ("-p", p)]]
    return launch(*args)


def echo_ready(probe, proc, ping, pongs) -> None:
    """Wait until the sample node answers (retrying a ping), then forget the warm-up answers."""
    assert probe.wait_for_subscribers(ping, 1, timeout=20), proc.stderr
    warm = runtime.joint_state(["a", "b"], 0, position=[0.0, 0.0])
    assert probe.retry_until(lambda: ping.publish(warm), lambda: len(pongs) >= 1, timeout=20), proc.stderr
    time.sleep(0.1)
    pongs.clear()


def assert_clean(stderr: str) -> None:
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr


# --------------------------------------------------------------------------- exit contract
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_while_spinning_exits_0_without_output_on_stderr(launch, sig):
    proc = start_sample(launch)
    assert proc.wait_for_output("sample_node: ready", timeout=20), proc.stderr
    proc.send_signal(sig)
    assert proc.wait(10) == 0
    assert proc.stderr.strip() == ""


def test_sigint_during_node_init_exits_0_without_traceback(launch):
    proc = start_sample(launch, "init_delay:=5.0")
    # the node sleeps 5 s in __init__: interrupt inside that window
    assert proc.wait_for_output("sample_node: initialising", timeout=20)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(10) == 0
    assert_clean(proc.stderr)
    assert "ready" not in proc.stdout


@pytest.mark.parametrize("delay_s", [0.0, 0.05, 0.1, 0.2])
def test_sigint_during_imports_and_rclpy_init_exits_0_without_traceback(launch, delay_s):
    # Python's own start-up (~50 ms here) is before any package code can run and is not covered;
    # from `import omx_control.ros` on (rclpy/numpy imports ~0.25 s, rclpy.init, factory) it is.
    proc = start_sample(launch)
    assert proc.wait_for_output("sample_node: covered", timeout=20)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    code = proc.wait(10)
    assert_clean(proc.stderr)
    assert code == 0, (code, proc.stderr)


def test_startup_interrupt_raised_where_python_cannot_propagate_it_still_exits_0_quietly():
    """The start-up cover's sys.unraisablehook: SIGINT landing in importlib's module-lock weakref callback raised
    StartupInterrupt there, Python swallowed it ("Exception ignored in ... cb", a traceback; seen in CI) and the
    process went on. A StartupInterrupt out of a weakref callback must end the process at once: exit 0, quiet; any
    other exception there is still reported as Python does."""
    code = ("import weakref, omx_control.ros as ros\n"
            "class A: pass\n"
            "def cb(ref): raise {exc}\n"
            "a = A(); r = weakref.ref(a, cb); del a\n"
            "print('went on')\n")
    env = {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}
    done = subprocess.run([sys.executable, "-c", code.format(exc="ros.StartupInterrupt('SIGINT')")], cwd=REPO,
                          capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 0 and "went on" not in done.stdout, (done.stdout, done.stderr)
    assert_clean(done.stderr)
    other = subprocess.run([sys.executable, "-c", code.format(exc="ValueError('kept')")], cwd=REPO,
                           capture_output=True, text=True, timeout=60, env=env)
    assert other.returncode == 0 and "went on" in other.stdout
    assert "Exception ignored" in other.stderr and "ValueError: kept" in other.stderr


def test_bad_parameter_value_exits_2_with_exactly_one_stderr_line(launch):
    proc = start_sample(launch, "gain:=30.0")          # range is [0, 10]
    assert proc.wait(20) == 2
    assert proc.stderr.splitlines() == [
        "sample_node: error: parameter 'gain' = 30.0: expected a value in [0, 10]"], proc.stderr


def test_wrong_parameter_type_exits_2_with_exactly_one_stderr_line(launch):
    proc = start_sample(launch, "gain:=abc")
    assert proc.wait(20) == 2
    assert proc.stderr.splitlines() == [
        "sample_node: error: parameter 'gain' = 'abc' is a string: expected a double"], proc.stderr


def test_malformed_ros_args_exit_2_with_exactly_one_stderr_line(launch):
    proc = launch(sys.executable, SAMPLE, "--ros-args", "-p", "gain")
    assert proc.wait(20) == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sample_node: error: bad --ros-args"), proc.stderr


def test_config_error_from_node_init_exits_2_with_its_message(launch):
    proc = start_sample(launch, "fail_config:=true")
    assert proc.wait(20) == 2
    assert proc.stderr.strip().splitlines() == [
        "sample_node: error: fail_config is true: expected false (test of the exit-2 path)"]


HALF_BUILT = """
import omx_control.ros
from omx_control.errors import ConfigError
from omx_control.ros import StartupInterrupt, runtime
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
built = []
class Half(Node):
    def __init__(self):
        super().__init__("half_built")
        self.pub = self.create_publisher(Float64MultiArray, "half_built", 1)
        built.append(self)
        raise {exc}
code = runtime.run_node(Half, ["half_built"], name="half_built")
node = built[0]
try:
    node.get_name()
    alive = True
except Exception:
    alive = False
print("result", code, len(list(node.publishers)), alive, flush=True)
"""


@pytest.mark.parametrize("exc, code", [("ConfigError('half')", 2), ("StartupInterrupt('SIGINT')", 0)])
def test_a_factory_that_raises_has_its_half_built_node_destroyed_before_the_context(launch, exc, code):
    """run_node, a factory raising ConfigError (exit 2) or interrupted by a signal (exit 0) after its node and a
    publisher exist: the half-built node is destroyed (no publisher left, its handle gone) before rclpy shuts
    down, as a node that started is, not left to the interpreter's exit (runtime._destroy_partial_nodes)."""
    proc = launch(sys.executable, "-c", HALF_BUILT.format(exc=exc))
    assert proc.wait(30) == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == f"result {code} 0 False", (proc.stdout, proc.stderr)


def test_request_exit_returns_the_requested_code(launch):
    proc = start_sample(launch, "exit_after:=0.3", "exit_code:=3")
    assert proc.wait(20) == 3
    assert proc.stderr.strip() == ""


def test_integer_given_for_double_parameter_is_accepted(launch):
    proc = start_sample(launch, "gain:=3", "offsets:=[1, 2]", "exit_after:=0.2")
    assert proc.wait(20) == 0, proc.stderr
    assert proc.stderr.strip() == ""


def test_spin_hook_on_spin_is_called_after_each_spin_and_can_request_exit(launch):
    # each spin_once waits at most 50 ms, so 5 spins of an idle node end well within 10 s
    proc = start_sample(launch, "exit_spins:=5", "exit_code:=4")
    assert proc.wait(20) == 4, proc.stderr
    assert "sample_node: spins 5" in proc.stdout
    assert proc.stderr.strip() == ""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_right_after_package_import_exits_0_quietly(launch, sig):
    # the start-up cover itself: a signal while a node module is still importing its dependencies
    code = ("import omx_control.ros, os, signal, time\n"
            f"os.kill(os.getpid(), {int(sig)})\n"
            "time.sleep(5)\nprint('not reached')")
    proc = launch(sys.executable, "-c", code)
    assert proc.wait(10) == 0
    assert proc.stderr == "" and "not reached" not in proc.stdout


OWN_GRAPH_CHILD = """
import json, os, sys
from omx_control.domains import hold_domain, own_ros_graph
keep = sys.argv[1] == "keep"
first = own_ros_graph(keep_caller=keep)
env = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY")}
again = own_ros_graph(held=first) if first is not None else None
print(json.dumps({"held": None if first is None else first.id, "env": env,
                  "again": None if again is None else [again.id, os.environ["ROS_DOMAIN_ID"]],
                  "profile": os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE")}))
"""


def test_own_ros_graph_holds_a_domain_on_localhost_udpv4_or_keeps_the_callers(launch):
    """domains.own_ros_graph (conftest, omx_demo, the benches): without keep_caller a caller's ROS_DOMAIN_ID 7 and
    SUBNET range give way to a held id in [1, 101] on LOCALHOST discovery (ROS_LOCALHOST_ONLY removed;
    transport.configure makes it SYSTEM_DEFAULT + its localhost UDPv4 profile), and re-asserting with held= keeps
    that id; keep_caller (omx_demo) leaves the caller's 7 and SUBNET alone and holds nothing."""
    import json

    caller = {"ROS_DOMAIN_ID": "7", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_LOCALHOST_ONLY": "1",
              "FASTRTPS_DEFAULT_PROFILES_FILE": None, "FASTDDS_BUILTIN_TRANSPORTS": None, "OMX_DDS_TRANSPORT": None}
    out = {}
    for mode in ("own", "keep"):
        proc = launch(sys.executable, "-c", OWN_GRAPH_CHILD, mode, env=caller)
        assert proc.wait(60) == 0, proc.stderr
        out[mode] = json.loads(proc.stdout)
    own, keep = out["own"], out["keep"]
    assert 1 <= own["held"] <= 101 and own["env"] == {"ROS_DOMAIN_ID": str(own["held"]),
                                                      "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT",
                                                      "ROS_LOCALHOST_ONLY": None}
    assert own["again"] == [own["held"], str(own["held"])] and own["profile"].endswith(".xml")
    assert keep == {"held": None, "again": None, "profile": None,
                    "env": {"ROS_DOMAIN_ID": "7", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_LOCALHOST_ONLY": "1"}}


def test_session_domain_is_held_in_1_101_localhost_and_inherited_by_children(launch, ros_domain):
    """Issue 12 item 5: the session's domain is in ROS 2's safe range [1, 101], held (a concurrent session asking
    for one never gets it: 100 draws here, each held while the next is drawn, never return it), and children see
    it with discovery limited to localhost (on UDPv4: conftest applies omx_control.ros.transport)."""
    import os

    from omx_control.domains import hold_domain, is_held_elsewhere
    assert 1 <= ros_domain <= 101 and os.environ["ROS_DOMAIN_ID"] == str(ros_domain)
    assert is_held_elsewhere(ros_domain)
    held = []
    try:
        for _ in range(100):
            try:
                held.append(hold_domain())
            except RuntimeError:          # all the others held (by these draws and other sessions)
                break
        ids = [h.id for h in held]
        assert ros_domain not in ids and len(set(ids)) == len(ids) and all(1 <= d <= 101 for d in ids)
        assert len(ids) >= 50             # the others are free unless ~50 sessions run on this host at once
    finally:
        for h in held:
            h.release()
    proc = launch(sys.executable, "-c", "import os; print(os.environ['ROS_DOMAIN_ID'], "
                  "os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'], 'ROS_LOCALHOST_ONLY' in os.environ, "
                  "os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'])")
    assert proc.wait(10) == 0
    domain, reach, localhost_only, profile = proc.stdout.split()
    assert [domain, localhost_only] == [str(ros_domain), "False"]
    # LOCALHOST as rmw_fastrtps builds it, on UDPv4 only (omx_control/ros/transport.py): rmw leaves the profile be
    text = Path(profile).read_text()
    assert reach == "SYSTEM_DEFAULT" and "<address>127.0.0.1</address>" in text and "SHM" not in text
    assert "<useBuiltinTransports>false</useBuiltinTransports>" in text and "Multicast" not in text


def test_params_file_with_integers_for_doubles_is_accepted(launch, probe, tmp_path):
    params = tmp_path / "sample.yaml"
    params.write_text("sample_node:\n  ros__parameters:\n    gain: 3\n    offsets: [1, 2]\n")
    proc = launch(sys.executable, SAMPLE, "--ros-args", "--params-file", str(params))
    pongs = probe.collect("pong", JointState)
    ping = probe.publisher("ping", JointState)
    echo_ready(probe, proc, ping, pongs)
    ping.publish(runtime.joint_state(["a", "b"], 5, position=[1.0, -1.0]))
    assert probe.wait_until(lambda: len(pongs) >= 1, timeout=10), proc.stderr
    np.testing.assert_allclose(pongs[0].position, [3.0, -3.0])
    assert proc.stop() == 0 and proc.stderr.strip() == ""


# --------------------------------------------------------------------------- round trip
def test_probe_round_trip_echoes_position_times_gain_with_same_stamp(launch, probe):
    proc = start_sample(launch, "gain:=2.5")
    pongs = probe.collect("pong", JointState)
    ping = probe.publisher("ping", JointState)
    echo_ready(probe, proc, ping, pongs)
    for k in range(10):
        ping.publish(runtime.joint_state(["a", "b"], 1_000_000_000 + k, position=[0.1 * k, -1.0]))
    assert probe.wait_until(lambda: len(pongs) >= 10, timeout=10), (len(pongs), proc.stderr)
    for k, msg in enumerate(pongs[:10]):
        assert runtime.stamp_to_ns(msg.header.stamp) == 1_000_000_000 + k
        np.testing.assert_allclose(msg.position, [0.25 * k, -2.5], rtol=1e-12)
    assert proc.stop() == 0
    assert proc.stderr.strip() == ""


def start_sample_in_slow_callback(launch, probe, delay_s):
    """A sample node whose ping callback sleeps `delay_s` s, started and caught inside that callback."""
    proc = start_sample(launch, f"ping_delay:={delay_s}")
    ping = probe.publisher("ping", JointState)
    assert probe.wait_for_subscribers(ping, 1, timeout=20)
    msg = runtime.joint_state(["a", "b"], 1, position=[0.0, 0.0])
    assert probe.retry_until(lambda: ping.publish(msg), lambda: "ping received" in proc.stdout,
                             timeout=10, period=0.5)
    return proc


def test_sigint_during_a_slow_callback_stops_cleanly_after_it(launch, probe):
    proc = start_sample_in_slow_callback(launch, probe, 1.0)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(10) == 0
    assert time.monotonic() - t0 < 5.0
    assert proc.stderr.strip() == ""


def pending_signals(pid: int) -> int:
    """Bit mask of the signals pending for process `pid` (shared and per thread, /proc/PID[/task/TID]/status)."""
    mask = 0
    for status in [Path(f"/proc/{pid}/status"), *Path(f"/proc/{pid}/task").glob("*/status")]:
        try:
            text = status.read_text()
        except OSError:                  # a thread (or the process) that has just ended
            continue
        for key in ("ShdPnd:", "SigPnd:"):
            mask |= int(re.search(key + r"\s*([0-9a-f]+)", text).group(1), 16)
    return mask


def send_one_signal(proc, sig: int, timeout: float = 5.0) -> None:
    """Send `sig` and wait until the kernel has delivered it (no longer pending), then 0.2 s for Python's handler.

    A standard signal sent while the same one is still pending is merged with it (POSIX), and Python runs one
    handler for any number of C-level deliveries before its main thread gets to it: three SIGINTs sent back to back
    here ran the handler once, and with 50 ms between them a loaded CI host once left the process asleep (fewer
    than three handled). Ctrl-Cs a user presses are far enough apart.
    """
    proc.send_signal(sig)
    bit = 1 << (sig - 1)
    deadline = time.monotonic() + timeout
    while proc.running and pending_signals(proc.pid) & bit and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)


def test_third_sigint_ends_a_stuck_callback_with_130_and_no_traceback(launch, probe):
    proc = start_sample_in_slow_callback(launch, probe, 3600)
    for k in range(3):
        assert proc.running, f"ended after {k} of 3 SIGINTs: {proc.returncode}, {proc.stderr}"
        send_one_signal(proc, signal.SIGINT)
    assert proc.wait(5) == 130
    assert_clean(proc.stderr)


def test_bad_pings_give_one_throttled_warning_per_reason(launch, probe):
    proc = start_sample(launch)
    pongs = probe.collect("pong", JointState)
    ping = probe.publisher("ping", JointState)
    echo_ready(probe, proc, ping, pongs)
    for k in range(50):
        ping.publish(runtime.joint_state(["a", "zz"], k, position=[0.0, 0.0]))   # unknown name
    ping.publish(runtime.joint_state(["a", "b"], 99, position=[0.0, 0.0]))     # good: marks the end
    assert probe.wait_until(lambda: len(pongs) >= 1, timeout=10)
    assert probe.wait_until(lambda: "unknown joint name" in proc.stderr, timeout=5)
    # a marker noted after the whole burst: the flush that logs it logs whatever the burst had left
    import math
    ping.publish(runtime.joint_state(["a", "b"], 100, position=[math.nan, 0.0]))
    assert probe.wait_until(lambda: "NaN" in proc.stderr, timeout=5), proc.stderr
    assert proc.stop() == 0
    lines = [ln for ln in proc.stderr.splitlines() if "unknown joint name" in ln]
    # one line per flush: the burst is one line unless a 1 s flush boundary fell inside it
    counts = [int(re.search(r"\((\d+) times? in the last 1 s\)", ln).group(1)) for ln in lines]
    assert 1 <= len(lines) <= 2 and sum(counts) == 50, proc.stderr
    assert "position: unknown joint name ('zz' not in ['a', 'b'])" in lines[0]


# --------------------------------------------------------------------------- pure helpers
def test_stamp_round_trip_including_negative_times():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_797_147_175_947_038_406, -1, -1_500_000_000):
        stamp = runtime.ns_to_stamp(ns)
        assert 0 <= stamp.nanosec < 1_000_000_000
        assert runtime.stamp_to_ns(stamp) == ns


def test_joint_state_fields_from_ndarray_list_and_empty():
    msg = runtime.joint_state(["j1", "j2"], 1_500_000_000, position=np.array([0.5, -0.5]),
                              velocity=[1, 2])
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_000)
    assert list(msg.name) == ["j1", "j2"]
    assert list(msg.position) == [0.5, -0.5] and list(msg.velocity) == [1.0, 2.0]
    assert len(msg.effort) == 0


# --------------------------------------------------------------------------- declare (in-process)
@pytest.fixture
def make_node(probe):
    """Nodes in the probe's Context (not spun), with optional parameter overrides; destroyed after."""
    import rclpy
    from rclpy.parameter import Parameter

    nodes = []

    def make(**overrides):
        params = [Parameter(k, value=v) for k, v in overrides.items()]
        node = rclpy.create_node(f"declare_test_{len(nodes)}", context=probe.context,
                                 parameter_overrides=params)
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.destroy_node()


def test_declare_returns_default_and_builds_descriptor_with_range(make_node):
    from rcl_interfaces.msg import ParameterType
    node = make_node()
    assert runtime.declare(node, "rate", 1000.0, "state rate, Hz", float_range=(1.0, 4000.0)) == 1000.0
    desc = node.describe_parameter("rate")
    assert desc.description == "state rate, Hz" and desc.type == ParameterType.PARAMETER_DOUBLE
    r = desc.floating_point_range[0]
    assert (r.from_value, r.to_value) == (1.0, 4000.0)


def test_declare_empty_double_array_is_typed_and_empty(make_node):
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import Parameter
    node = make_node()
    assert runtime.declare(node, "initial_positions", [], "rad", array_type=float) == []
    assert node.describe_parameter("initial_positions").type == ParameterType.PARAMETER_DOUBLE_ARRAY
    ok = node.set_parameters([Parameter("initial_positions", value=[0.5, -1.0])])[0]
    assert ok.successful and list(node.get_parameter("initial_positions").value) == [0.5, -1.0]


def test_declare_empty_array_without_type_is_a_programming_error(make_node):
    with pytest.raises(TypeError):
        runtime.declare(make_node(), "x", [], "no type")


def test_declare_string_array_and_numpy_default(make_node):
    node = make_node()
    assert runtime.declare(node, "joints", ("j1", "j2"), "joint names") == ["j1", "j2"]
    assert runtime.declare(node, "kp", np.array([27.2611, 27.9522]), "N·m/rad") == [27.2611, 27.9522]


def test_declare_override_wins_and_integers_become_doubles(make_node):
    node = make_node(rate=4000, kp=[27, 28])
    assert runtime.declare(node, "rate", 1000.0, "Hz") == 4000.0
    assert isinstance(node.get_parameter("rate").value, float)
    assert runtime.declare(node, "kp", [1.0, 1.0], "N·m/rad") == [27.0, 28.0]


def test_declare_out_of_range_override_is_a_config_error_naming_value_and_range(make_node):
    node = make_node(rate=-5.0)
    with pytest.raises(runtime.ConfigError, match=r"parameter 'rate' = -5.0: expected a value in \[1, 4000\]"):
        runtime.declare(node, "rate", 1000.0, "Hz", float_range=(1.0, 4000.0))


def test_declare_wrong_type_override_is_a_config_error_naming_both_types(make_node):
    node = make_node(mode="fast")
    with pytest.raises(runtime.ConfigError, match="is a string: expected an integer"):
        runtime.declare(node, "mode", 1, "mode number")


def test_declare_array_element_range_checked_at_start_and_on_later_set(make_node):
    from rclpy.parameter import Parameter
    node = make_node(kp=[1.0, -2.0])
    with pytest.raises(runtime.ConfigError, match=r"'kp'\[1\] = -2"):
        runtime.declare(node, "kp", [1.0, 1.0], "N·m/rad", float_range=(1e-9, 1e4))
    node2 = make_node()
    runtime.declare(node2, "kd", [1.0, 1.0], "N·m·s/rad", float_range=(1e-9, 1e4))
    refused = node2.set_parameters([Parameter("kd", value=[1.0, 0.0])])[0]
    assert not refused.successful and "'kd'[1] = 0" in refused.reason
    accepted = node2.set_parameters([Parameter("kd", value=[2, 3])])[0]     # ints → doubles
    assert accepted.successful and list(node2.get_parameter("kd").value) == [2.0, 3.0]


def test_declare_read_only_refuses_later_set(make_node):
    from rclpy.parameter import Parameter
    node = make_node()
    runtime.declare(node, "robot", "omx_x", "robot config", read_only=True)
    assert not node.set_parameters([Parameter("robot", value="pelican")])[0].successful


def test_declare_dynamic_typing_accepts_a_later_value_of_another_type(make_node):
    from rclpy.parameter import Parameter
    node = make_node()
    assert runtime.declare(node, "robot_or_scale", 1.0, "anything", dynamic_typing=True) == 1.0
    assert node.set_parameters([Parameter("robot_or_scale", value="omx_x")])[0].successful
    assert node.get_parameter("robot_or_scale").value == "omx_x"


def test_throttled_warnings_count_per_reason_and_reset_each_flush(make_node):
    warnings = runtime.ThrottledWarnings(make_node(), period=1000.0)   # timer never fires here
    for _ in range(7):
        warnings.note("NaN or inf value", "effort: NaN or inf value (joint2)")
    warnings.note("unknown joint name")
    assert warnings.totals == {}
    warnings.flush()
    assert warnings.totals == {"NaN or inf value": 7, "unknown joint name": 1}
    warnings.flush()            # nothing new: nothing logged, totals unchanged
    warnings.note("unknown joint name")
    warnings.flush()
    assert warnings.totals == {"NaN or inf value": 7, "unknown joint name": 2}


def test_two_throttled_warnings_with_different_levels_can_both_flush(make_node):
    node = make_node()
    a = runtime.ThrottledWarnings(node, period=1000.0, level="warn")
    b = runtime.ThrottledWarnings(node, period=1000.0, level="error")
    a.note("x")
    b.note("y")
    a.flush()
    b.flush()    # rclpy raises if one call site changes severity: must not happen
    assert a.totals == {"x": 1} and b.totals == {"y": 1}


# --------------------------------------------------------------------------- fixtures themselves
def test_launch_stop_kills_a_process_that_ignores_sigint(launch):
    proc = launch(sys.executable, "-c", "import signal, time\n"
                  "signal.signal(signal.SIGINT, signal.SIG_IGN)\nprint('armed', flush=True)\ntime.sleep(60)")
    assert proc.wait_for_output("armed", timeout=10)
    t0 = time.monotonic()
    assert proc.stop(timeout=0.5) == -signal.SIGKILL
    assert time.monotonic() - t0 < 5.0 and not proc.running


def test_two_probes_in_one_test_reach_each_other(probe):
    from conftest import Probe
    other = Probe("other")
    try:
        got = other.collect("probe_chat", JointState)
        pub = probe.publisher("probe_chat", JointState)
        msg = runtime.joint_state(["a"], 42, position=[1.0])
        assert probe.retry_until(lambda: pub.publish(msg), lambda: len(got) >= 1, timeout=10)
        assert runtime.stamp_to_ns(got[0].header.stamp) == 42
    finally:
        other.close()


def test_goal_qos_subscription_matches_volatile_and_latched_publishers(probe):
    from conftest import Probe
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    volatile = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    other = Probe("goal_sub")
    try:
        for i, pub_qos in enumerate((volatile, runtime.LATCHED_QOS)):
            got = []
            other.node.create_subscription(JointState, f"goal_qos_{i}", got.append, runtime.GOAL_QOS)
            pub = probe.node.create_publisher(JointState, f"goal_qos_{i}", pub_qos)
            msg = runtime.joint_state(["a"], i, position=[0.5])
            assert probe.retry_until(lambda: pub.publish(msg), lambda: len(got) >= 1, timeout=10), i
    finally:
        other.close()


def test_children_of_a_killed_test_process_are_terminated(launch, tmp_path):
    # a stand-in for a pytest process: starts a child through conftest.Proc, then dies by SIGKILL
    code = ("import os, signal, sys, pathlib\n"
            "sys.path.insert(0, 'test')\n"
            "from conftest import Proc\n"
            f"work = pathlib.Path({str(tmp_path)!r})\n"
            "child = Proc([sys.executable, '-c', 'import time; time.sleep(60)'], work, dict(os.environ), 'grandchild')\n"
            "print(child.pid, flush=True)\n"
            "os.kill(os.getpid(), signal.SIGKILL)\n")
    parent = launch(sys.executable, "-c", code)
    assert parent.wait(20) == -signal.SIGKILL
    child_pid = int(parent.stdout.split()[0])

    def gone() -> bool:
        try:
            with open(f"/proc/{child_pid}/status") as status:
                return any(line.startswith("State:") and "Z" in line for line in status)
        except FileNotFoundError:
            return True

    from conftest import Probe
    assert Probe.wait_until(gone, 10), f"child {child_pid} still alive"


def test_message_type_resolves_both_spellings_and_refuses_unknown():
    from diagnostic_msgs.msg import DiagnosticArray
    assert runtime.message_type("sensor_msgs/msg/JointState") is JointState
    assert runtime.message_type("diagnostic_msgs/DiagnosticArray") is DiagnosticArray
    with pytest.raises(runtime.ConfigError, match="not found"):
        runtime.message_type("sensor_msgs/msg/NoSuchThing")
    with pytest.raises(runtime.ConfigError, match="expected 'package/msg/Name'"):
        runtime.message_type("JointState")


def test_a_node_in_another_domain_is_not_seen_by_the_probe(launch, probe, ros_domain):
    """The outsider (another held domain) is discovered by a probe in its own domain: by then, and 0.5 s longer,
    this session's probe still sees only its own node's `ping` reader."""
    import os

    from conftest import Probe
    from omx_control.domains import hold_domain
    other = hold_domain()                              # also in [1, 101], never ours, nobody else's
    try:
        outsider = launch(sys.executable, SAMPLE, env={"ROS_DOMAIN_ID": str(other.id)})
        insider = start_sample(launch)
        assert outsider.wait_for_output("sample_node: ready", timeout=20)
        assert insider.wait_for_output("sample_node: ready", timeout=20)
        assert probe.wait_until(lambda: probe.node.count_subscribers("ping") >= 1, timeout=20)
        saved = os.environ["ROS_DOMAIN_ID"]
        os.environ["ROS_DOMAIN_ID"] = str(other.id)    # read by the second probe's rclpy.init only
        try:
            there = Probe("outsider_probe")
        finally:
            os.environ["ROS_DOMAIN_ID"] = saved
        try:
            assert there.wait_until(lambda: there.node.count_subscribers("ping") >= 1, timeout=20)   # discoverable
            deadline = time.monotonic() + 0.5
            while time.monotonic() < deadline:
                assert probe.node.count_subscribers("ping") == 1
                time.sleep(0.05)
        finally:
            there.close()
    finally:
        other.release()


def test_an_import_error_caused_by_the_startup_interrupt_exits_0_quietly():
    """A SIGINT that lands while a C extension initialises (rclpy's pybind11 module) leaves the import as
    ImportError("initialization failed") caused by the StartupInterrupt (seen in CI at delay 0.2 s): the start-up
    hook treats it as the interrupt — exit 0, no traceback; an ImportError of its own still prints one."""
    interrupted = ("import omx_control.ros as r\n"
                   "try:\n    raise r.StartupInterrupt('SIGINT')\n"
                   "except r.StartupInterrupt as e:\n    raise ImportError('initialization failed') from e\n")
    out = subprocess.run([sys.executable, "-c", interrupted], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert out.returncode == 0 and "Traceback" not in out.stderr, out.stderr
    plain = "import omx_control.ros\nraise ImportError('no such module')\n"
    out = subprocess.run([sys.executable, "-c", plain], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert out.returncode == 1 and "ImportError: no such module" in out.stderr


def test_the_sample_writers_history_covers_a_quarter_second_at_their_rate():
    """runtime.sample_qos (the driver's joint_states and clock writers): KEEP_LAST drops the oldest sample even when a
    reliable reader (omx_recorder) has not acknowledged it, so the history is SAMPLE_HISTORY_S = 0.25 s of samples:
    1000 at the lockstep 4 kHz (100, 25 ms, lost 50 states of a recorded step once under load), 250 at 1 kHz, never
    below SENSOR_QOS's 100; reliable and volatile like SENSOR_QOS."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    from omx_control.ros import runtime
    assert runtime.SAMPLE_HISTORY_S == 0.25
    assert [runtime.sample_qos(rate).depth for rate in (4000, 1000, 100, 4001)] == [1000, 250, 100, 1001]
    # the controller's per-sample writers (goal_current, goal_effort, reference, forward commands): the same history at
    # 4 kHz (built before the driver's rate is known; 100 deep, a recorder stalled 0.25 s lost 41 references)
    assert runtime.COMMAND_QOS.depth == 1000
    for qos in (runtime.sample_qos(4000), runtime.COMMAND_QOS):
        assert (qos.history, qos.reliability, qos.durability) == (HistoryPolicy.KEEP_LAST, ReliabilityPolicy.RELIABLE,
                                                                  DurabilityPolicy.VOLATILE)


_SCHEDULING_CHILD = """
import json, os, sys, threading
sys.path.insert(0, 'test')
from helpers.thread_sched import thread_slices
from omx_control.ros.scheduling import set_scheduling
def slices():
    return sorted(thread_slices(os.getpid()))
threading.Thread(target=threading.Event().wait, daemon=True).start()     # a second thread, started before
before = slices()
unchanged = set_scheduling(0, 0.0)
after_default = slices()
status = set_scheduling(0, float(os.environ['SLICE_S']))
later = []
thread = threading.Thread(target=lambda: later.extend(slices()))          # started after: inherits the slice
thread.start(); thread.join()
with open('/proc/self/timerslack_ns') as f:
    slack = int(f.read())
print(json.dumps(dict(before=before, unchanged=unchanged, after_default=after_default, status=status,
                      after=slices(), later=later, slack=slack, policy=os.sched_getscheduler(0))))
"""


_ALLOCATION_CHILD = """
import json, os, resource, sys
from omx_control.ros.scheduling import keep_large_allocations
message = os.urandom(720_076)               # the flood's 10000-point JointTrajectory: 0.72 MB
def faults_per_round(rounds=30):
    # what a raw take of one such message allocates and fills: the DDS sample, the serialized message, the bytes
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(rounds):
        sample = bytearray(message); serialized = bytearray(sample); taken = bytes(serialized)
        del sample, serialized, taken
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / rounds
faults_per_round(3)
default = faults_per_round()
status = keep_large_allocations()
faults_per_round(3)
print(json.dumps(dict(default=default, status=status, kept=faults_per_round())))
"""


def test_large_allocations_stay_on_the_heap_without_page_faults():
    """scheduling.keep_large_allocations (run_node calls it first, issue 11): three 0.72 MB blocks allocated, filled
    and freed per round — a raw take of the flood's largest trajectory — cost a page fault for every 4 KiB page
    (3 × 176) each round with glibc's defaults (each block mapped fresh and unmapped on free, or the heap's top
    trimmed), none once the blocks stay on the heap (M_MMAP_THRESHOLD 32 MiB, M_TRIM_THRESHOLD 64 MiB). Measured
    here: 517 and 0 faults a round; a take of such a message held the GIL 1.3 ms against 0.17 ms. Child process:
    the setting is process-wide."""
    import json
    out = subprocess.run([sys.executable, "-c", _ALLOCATION_CHILD], capture_output=True, text=True, timeout=60,
                         cwd=str(REPO))
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["status"] == "heap up to 32 MiB"
    assert r["default"] >= 0.5 * 3 * 176, r   # the measurement sees the faults (half the pages at least)
    assert r["kept"] <= 5, r


@pytest.mark.parametrize("slice_s, expected_ns", [(5e-4, 500_000), (1e-5, 100_000)], ids=["0.5ms", "clamped"])
def test_time_slice_is_set_on_every_thread_at_normal_scheduling_with_1us_timer_slack(slice_s, expected_ns):
    """runtime.set_scheduling(0, slice) (the nodes' `time_slice`, omx_control.ros.scheduling): at normal scheduling
    every thread of the process, and one started afterwards, has the slice in the kernel (/proc/self/task/*/sched
    se.slice, ns; Linux >= 6.12 clamps requests below 0.1 ms to it) and the status says so; the calling thread's
    timer slack is 1 µs (Linux's default is 50 µs); the policy stays SCHED_OTHER. time_slice 0 leaves the kernel's
    slice as it was. Older kernels: the status says the slice is not honoured. Run in a child process (it changes
    the process's scheduling)."""
    import json
    import os as _os
    from conftest import custom_slices_supported
    out = subprocess.run([sys.executable, "-c", _SCHEDULING_CHILD], capture_output=True, text=True, timeout=60,
                         env=dict(_os.environ, SLICE_S=str(slice_s)), cwd=str(REPO))
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["unchanged"] == "0 (normal scheduling); default slice" and r["after_default"] == r["before"]
    assert r["slack"] == 1_000 and r["policy"] == _os.SCHED_OTHER
    if custom_slices_supported():
        assert r["status"] == f"0 (normal scheduling); slice {expected_ns * 1e-6:g} ms"
        assert r["before"] != [expected_ns]          # the kernel's default differs, so the change is seen
        assert r["after"] == [expected_ns] and r["later"] == [expected_ns]
    else:
        assert r["status"].startswith("0 (normal scheduling); slice not honoured ("), r["status"]
