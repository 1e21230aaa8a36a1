"""Shared ROS plumbing for every node and CLI node of the package (top floor: rclpy lives here).

What a node module uses:

    from omx_control.ros import runtime          # first import: covers Ctrl-C during start-up
    from omx_control.ros.runtime import run_node, declare, joint_state, SENSOR_QOS

    class Driver(Node):
        NODE_NAME = "omx_driver"                    # used in the one-line error if __init__ fails
        def __init__(self):
            super().__init__(self.NODE_NAME)
            self.rate = declare(self, "rate", 1000.0, "state publication rate, Hz",
                                float_range=(1.0, 20000.0))
        def on_spin(self):                          # optional: called after every spin_once
            ...

    def main(args=None):
        sys.exit(run_node(Driver, args))

Contents:
- `run_node`: init without rclpy's signal handlers, own SIGINT/SIGTERM flag, factory(), spin with
  ``spin_once(timeout_sec=spin_timeout)`` until the flag / `request_exit`, clean shutdown, exit code.
  ConfigError or a bad ``--ros-args`` parameter value → one stderr line
  ``<name>: error: <reason>``, exit 2. Ctrl-C at any point (import, init, factory, spin) → no traceback.
- `request_exit(code)`: a node (e.g. the goal CLI) ends its own run with an exit status.
- `declare`: one call per parameter, with a ParameterDescriptor (description, ranges, read-only).
- `stamp_to_ns`, `ns_to_stamp`, `joint_state`: message helpers (ns = int nanoseconds);
- `JointStatePublisher`, `subscribe_joint_states`: the 1-4 kHz JointState topics as CDR bytes
  (`wire.JointStateWire`), with ordinary messages as the fallback;
  `message_type("sensor_msgs/msg/JointState")` → the message class.
- `ThrottledWarnings`: hot-path-free warnings (record a reason, a 1 Hz steady timer logs it).
- `SENSOR_QOS` (reliable, depth 100), `sample_qos(rate)` (the driver's writers: 0.25 s of samples),
  `COMMAND_QOS` (reliable, 0.25 s at 4 kHz), `LATCHED_QOS` (goal publishers),
  `GOAL_QOS` (goal subscribers: matches volatile and latched publishers).

Signals: importing the `omx_control.ros` package (so this module too) installs start-up handlers for
SIGINT/SIGTERM that raise `StartupInterrupt` (a KeyboardInterrupt, so pytest and plain scripts still
stop as usual); an uncaught StartupInterrupt ends the process with status 0 and no traceback.
While `run_node` spins, the handlers only set a flag (checked between spin_once calls, so a stop
takes at most ``spin_timeout`` + the running callback).
"""
from __future__ import annotations

import array
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np

from omx_control.errors import ConfigError

from omx_control.ros import (  # noqa: E402  (start-up handlers are installed by the package)
    StartupInterrupt, _STARTING, _SPINNING, _STOPPING, _state, install_startup_handlers)

from omx_control.ros import transport  # noqa: E402  (no rclpy: configures DDS before rclpy.init)

# --------------------------------------------------------------------------- rclpy imports
import rclpy  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from rcl_interfaces.msg import (  # noqa: E402
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.exceptions import ParameterException  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from omx_control.ros.log import DIRECT as _DIRECT_LOG, NodeLog  # noqa: E402,F401  (NodeLog re-exported)
from omx_control.ros.scheduling import (  # noqa: E402,F401  (the nodes' scheduling, re-exported)
    TIME_SLICE_DOC, TIME_SLICE_S, keep_large_allocations, request_time_slice, set_realtime_priority, set_scheduling)
from omx_control.ros.wire import (  # noqa: E402
    FIELDS, MAX_JOINTS, MAX_MESSAGE_BYTES, Float64ArrayWire, JointStateWire, OtherRepresentation, Sample, WireError,
    check_limits, header_sequence_count, known_representation)

try:  # the RCLError type of the C extension (bad --ros-args syntax, ...)
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy_impl
    _RCLError: type = _rclpy_impl.RCLError
except (ImportError, AttributeError):  # pragma: no cover
    _RCLError = RuntimeError

__all__ = [
    "COMMAND_QOS", "Float64ArrayPublisher", "Float64ArrayReader", "GOAL_QOS", "JointStatePublisher",
    "DEFER_MAX_S", "DeferredWork", "JointStateSubscription", "LATCHED_QOS", "NEWEST_QOS",
    "SAMPLE_HISTORY_S", "SENSOR_QOS", "Sample", "StartupInterrupt",
    "NodeLog", "ThrottledWarnings", "subscribe_bounded", "subscribe_joint_states",
    "declare", "install_startup_handlers", "joint_state", "message_type", "ns_to_stamp", "request_exit",
    "TIME_SLICE_DOC", "TIME_SLICE_S", "request_time_slice", "run_node", "sample_qos", "set_realtime_priority",
    "set_scheduling", "stamp_to_ns", "stop_requested", "allocator_status", "keep_large_allocations",
]

# --------------------------------------------------------------------------- QoS
#: joint_states and other samples: reliable, keep-last 100. Depth 100 = 100 ms at 1 kHz (25 ms at
#: 4 kHz): a Python stall (GC, a first log call 10-17 ms) on either side must not drop samples, and
#: reliable delivery keeps the lockstep driver from waiting on a command that was silently lost.
SENSOR_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: s of samples the driver's joint_states writer keeps for its reliable readers (omx_recorder, omx_goal): KEEP_LAST
#: drops the oldest sample even when a reader has not acknowledged it, so a reader stalled longer than the history
#: loses samples. 100 samples are only 25 ms at 4 kHz: a lockstep bag lost 50 states of its step once, on this
#: 2-core machine under load.
SAMPLE_HISTORY_S = 0.25


def sample_qos(rate_hz: float) -> QoSProfile:
    """SENSOR_QOS with a history of SAMPLE_HISTORY_S at `rate_hz` (Hz), at least SENSOR_QOS's 100 samples."""
    return QoSProfile(depth=max(SENSOR_QOS.depth, math.ceil(SAMPLE_HISTORY_S * float(rate_hz))),
                      history=SENSOR_QOS.history, reliability=SENSOR_QOS.reliability,
                      durability=SENSOR_QOS.durability)


#: A realtime reader that wants the newest sample, never an old one late (the controller's joint_states, the
#: realtime driver's commands): best effort, keep-last 5. Reliable readers were measured to hurt the realtime
#: loop here: a reliable writer repeats its history (100 ms of joint_states) to a reader that has just matched
#: (first answers to states 50-90 ms old), and a reliable reader delivers in order, so one sample lost under
#: load holds back every later one until the writer's history has moved past it (stalls of 100-200 ms, long
#: enough for the bus watchdog to cut the arm). A lost sample is simply not answered; 5 deep so that a burst
#: of malformed messages does not push a valid state out before it is read. (A lockstep driver keeps
#: COMMAND_QOS for its commands: there a lost command costs a command_timeout.)
NEWEST_QOS = QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST,
                        reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
#: goal_current / goal_effort / reference / forward commands (one message per sample): reliable and volatile like
#: SENSOR_QOS, with the history sample_qos gives at seed 000's 4 kHz (1000, the fastest rate the project runs: the
#: controller is built before it knows the driver's rate). A reliable reader of them (omx_recorder) stalled longer
#: than the history loses commands: 100 deep, a lockstep bag lost 140 references of its step in CI once, and a
#: recorder stopped for 0.25 s inside the step lost 41 (test_bags). Stale commands cost nothing: the lockstep driver
#: answers by stamp, the realtime driver reads NEWEST_QOS (best effort, no repeats).
COMMAND_HISTORY_RATE_HZ = 4000.0
COMMAND_QOS = sample_qos(COMMAND_HISTORY_RATE_HZ)
#: Publisher side of goal / goal_pose / trajectory (omx_goal): the last goal is kept (transient
#: local), so a subscriber that also asks for TRANSIENT_LOCAL and joins later still gets it.
#: Caution: a TRANSIENT_LOCAL *subscription* does not match a VOLATILE publisher (DDS: offered
#: durability must be >= requested) — ``ros2 topic pub`` and most user code publish volatile, and
#: would be silently ignored (rclpy only logs "incompatible QoS ... DURABILITY"). Subscribe to
#: goals with `GOAL_QOS` unless every publisher is known to be latched.
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Subscriber side of goal topics: reliable + volatile matches both volatile and latched
#: publishers (a goal published before the subscriber existed is then not replayed: publishers
#: should wait for a subscriber, as omx_goal does with its publisher's subscription count).
GOAL_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


# --------------------------------------------------------------------------- run_node
def request_exit(code: int = 0) -> None:
    """Ask the running `run_node` loop to stop after the current callback; it returns ``code``.

    Safe from any callback or thread. A later request overrides the code; a signal does not.
    """
    _state.exit_code = int(code)
    _state.stop_requested = True


def allocator_status() -> str:
    """What `run_node` did to this process's allocator (`keep_large_allocations`' status), for diagnostics."""
    return _state.allocator


def stop_requested() -> bool:
    """True once SIGINT/SIGTERM or `request_exit` asked the loop to stop (for long callbacks)."""
    return _state.stop_requested


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _reason(exc: BaseException, initialised: bool) -> str:
    """One-line reason; rcl's init errors lose their C source locations."""
    text = _one_line(exc)
    if not initialised and isinstance(exc, _RCLError):
        text = text.replace("failed to initialize rcl: ", "")
        text = "bad --ros-args: " + text.split(", at /")[0]
    return text


#: What `transport.configure` put in force before rclpy.init (the nodes' diagnostics show it)
DDS_TRANSPORT = "not configured"


def _init_quietly(args: Optional[Sequence[str]]) -> None:
    """rclpy.init without signal handlers, after `transport.configure` (UDPv4, no shared memory); rcl's own
    stderr log lines are kept only on success.

    (rcl logs "[ERROR] ... Failed to parse global arguments" itself before raising; the runner's
    contract is one error line, so fd 2 is captured for the ~1 ms of rcl_init and replayed if OK.)
    """
    import tempfile
    global DDS_TRANSPORT
    DDS_TRANSPORT = transport.configure()
    argv = None if args is None else list(args)
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except OSError:                      # no usable fd 2: just init
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        return
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), 2)
        ok = False
        try:
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                capture.seek(0)
                text = capture.read()
                if text:
                    os.write(2, text)


def _program_name(factory: Callable, name: Optional[str]) -> str:
    if name:
        return name
    node_name = getattr(factory, "NODE_NAME", None)
    if isinstance(node_name, str) and node_name:
        return node_name
    return Path(sys.argv[0]).stem if sys.argv and sys.argv[0] else "node"


def run_node(factory: Callable[[], Node], args: Optional[Sequence[str]] = None, *,
             executor: str = "events", name: Optional[str] = None, spin_timeout: float = 0.05,
             spin_hook: Optional[Callable[[], None]] = None) -> int:
    """Run one node until SIGINT/SIGTERM or `request_exit`; return the process exit status.

    Args:
        factory: zero-argument callable building the node (usually the Node subclass itself); it
            runs after ``rclpy.init`` on the default context. Raise `ConfigError` for bad parameters.
        args: command line for ``rclpy.init`` (None → sys.argv), e.g. ``--ros-args -p rate:=4000``.
        executor: ``"events"`` (rclpy.experimental.EventsExecutor, for 1–4 kHz) or ``"single"``
            (SingleThreadedExecutor).
        name: program name of the error line; default ``factory.NODE_NAME``, else argv[0]'s stem.
        spin_timeout: s, the ``spin_once`` timeout = worst-case latency of a stop request.
        spin_hook: called after every ``spin_once`` (default: the node's ``on_spin`` method if it
            has one) — for work between callbacks, e.g. a realtime driver publishing a sample on time.
    A node with a ``spin_timeout_s()`` method shortens each ``spin_once`` wait to what it returns (s), e.g.
    until its next sample time.
    Returns:
        0 after a clean stop (signal, or ``request_exit()``), the code given to `request_exit`,
        2 on ConfigError / invalid parameter / bad ``--ros-args`` (one line on stderr, no traceback).
    Exceptions raised by node callbacks are bugs: the node is cleaned up and they propagate.
    """
    if executor not in ("events", "single"):
        raise ValueError(f"executor {executor!r}: expected 'events' or 'single'")
    program = _program_name(factory, name)
    _state.phase, _state.stop_requested, _state.exit_code, _state.signals = _STARTING, False, 0, 0
    install_startup_handlers()
    _state.allocator = keep_large_allocations()   # before DDS and the node allocate: large messages on the heap
    node: Optional[Node] = None
    exe = None
    initialised = False
    try:
        try:
            _init_quietly(args)
            initialised = True
            node = factory()
            if executor == "events":
                from rclpy.experimental import EventsExecutor
                exe = EventsExecutor()
            else:
                exe = SingleThreadedExecutor()
            exe.add_node(node)
            hook = spin_hook if spin_hook is not None else getattr(node, "on_spin", None)
            if not _DIRECT_LOG:
                _warm_logging()          # rclpy's logger it is: pay its first-call cost before the loop
            _state.phase = _SPINNING
        except StartupInterrupt as exc:
            _state.phase = _STOPPING
            _destroy_partial_nodes(exc)
            return 0
        except (ConfigError, ParameterException, _RCLError) as exc:
            _state.phase = _STOPPING
            print(f"{program}: error: {_reason(exc, initialised)}", file=sys.stderr, flush=True)
            _destroy_partial_nodes(exc)
            return 2
        timeout = getattr(node, "spin_timeout_s", None)
        while not _state.stop_requested:
            exe.spin_once(timeout_sec=spin_timeout if timeout is None else min(spin_timeout, timeout()))
            if hook is not None:
                hook()
        return _state.exit_code
    finally:
        _state.phase = _STOPPING
        _cleanup(node, exe, initialised)
        # stays "stopping": a signal while the interpreter exits only sets the flag, so the
        # returned status is the process status (a new run_node call starts over)


def _warm_logging() -> None:
    """Pay rclpy's first-log cost now, not in the first warning of the 1 kHz loop (only when `NodeLog` has to
    use rclpy's logger: see omx_control.ros.log).

    rclpy's logger locates its caller with inspect.getframeinfo, whose first call scans every
    loaded module (~10-15 ms here); later calls ~0.2-0.3 ms. Scanning once after the node's imports
    leaves ~1 ms for the first real log call.
    """
    import inspect
    try:
        inspect.getframeinfo(sys._getframe(0), context=1)
    except Exception:  # noqa: BLE001 - only an optimisation
        pass


def _partial_nodes(exc: BaseException) -> list:
    """The nodes a failed factory left half-built: the `self` of every frame of the exception's traceback that
    is a Node (the factory's __init__, and rclpy's Node.__init__ when that raised), each once."""
    found, tb = [], exc.__traceback__
    while tb is not None:
        obj = tb.tb_frame.f_locals.get("self")
        if isinstance(obj, Node) and not any(obj is seen for seen in found):
            found.append(obj)
        tb = tb.tb_next
    return found


def _destroy_partial_nodes(exc: BaseException) -> None:
    """Destroy what a factory that raised had built (its publishers, services, the node) before the context
    shuts down, as `_cleanup` does for a node that started. Left to the garbage collector at interpreter exit,
    those entities are destroyed in no particular order after the context, the teardown rclpy's destroy_node
    avoids ("to work around a possible hang", ros2/build_cop#248). Seen here once: a controller with an unknown
    `robot` printed its error and did not exit within 60 s (a full test run, 2026-12-17; not reproduced in 117
    tries since, idle or beside a CPU hog). This teardown was what that exit did differently from a normal one."""
    for partial in _partial_nodes(exc):
        try:
            partial.destroy_node()
        except Exception:  # noqa: BLE001 - rclpy's own __init__ may have failed before the node existed
            pass


def _cleanup(node: Optional[Node], exe: Any, initialised: bool) -> None:
    """Destroy node, executor and context; never raises StartupInterrupt (phase is stopping)."""
    if exe is not None:
        try:
            if node is not None:
                exe.remove_node(node)
        except Exception:  # noqa: BLE001 - best effort during shutdown
            pass
        exe.shutdown()
    if node is not None:
        node.destroy_node()
    if initialised:
        rclpy.try_shutdown()


# --------------------------------------------------------------------------- parameters
ParamValue = Union[bool, int, float, str, Sequence[bool], Sequence[int], Sequence[float], Sequence[str]]

_ARRAY_TYPES = {bool: Parameter.Type.BOOL_ARRAY, int: Parameter.Type.INTEGER_ARRAY,
                float: Parameter.Type.DOUBLE_ARRAY, str: Parameter.Type.STRING_ARRAY}


def _normalise_default(default: Any, array_type: Optional[type]) -> tuple[Any, Parameter.Type]:
    """(value for rclpy, its Parameter.Type); numpy arrays / tuples become lists."""
    if hasattr(default, "tolist"):          # numpy array or scalar
        default = default.tolist()
    if isinstance(default, (list, tuple)):
        items = list(default)
        if array_type is None:
            if not items:
                raise TypeError("empty array default: pass array_type=float|int|str|bool")
            kinds = {type(v) for v in items}
            if kinds <= {int, float} and float in kinds:
                array_type = float
            elif len(kinds) == 1:
                array_type = kinds.pop()
            else:
                raise TypeError(f"array default {default!r} mixes types {kinds}")
        if array_type not in _ARRAY_TYPES:
            raise TypeError(f"array_type {array_type!r}: expected float, int, str or bool")
        return [array_type(v) for v in items], _ARRAY_TYPES[array_type]
    if isinstance(default, bool):
        return default, Parameter.Type.BOOL
    if isinstance(default, int):
        return default, Parameter.Type.INTEGER
    if isinstance(default, float):
        return default, Parameter.Type.DOUBLE
    if isinstance(default, str):
        return default, Parameter.Type.STRING
    raise TypeError(f"parameter default {default!r}: unsupported type {type(default).__name__}")


def _coerce(param: Parameter, want: Parameter.Type) -> Parameter:
    """An integer (array) given for a double (array) parameter, as doubles (`-p rate:=1000`)."""
    have = param.type_
    if want == Parameter.Type.DOUBLE and have == Parameter.Type.INTEGER:
        return Parameter(param.name, want, float(param.value))
    if want == Parameter.Type.DOUBLE_ARRAY and have == Parameter.Type.INTEGER_ARRAY:
        return Parameter(param.name, want, [float(v) for v in param.value])
    return param


_TYPE_WORDS = {
    Parameter.Type.BOOL: "a bool", Parameter.Type.INTEGER: "an integer",
    Parameter.Type.DOUBLE: "a double", Parameter.Type.STRING: "a string",
    Parameter.Type.BOOL_ARRAY: "a list of bools", Parameter.Type.INTEGER_ARRAY: "a list of integers",
    Parameter.Type.DOUBLE_ARRAY: "a list of doubles", Parameter.Type.STRING_ARRAY: "a list of strings",
    Parameter.Type.BYTE_ARRAY: "a byte array", Parameter.Type.NOT_SET: "no value",
}


def _range_text(float_range: Optional[tuple], int_range: Optional[tuple]) -> str:
    low, high = float_range if float_range is not None else int_range  # type: ignore[misc]
    return f"a value in [{low:g}, {high:g}]"


def _check_array_range(name: str, values: Sequence, bounds: tuple) -> Optional[str]:
    """None, or the reason the first element outside the inclusive ``bounds`` is refused."""
    low, high = bounds
    for i, v in enumerate(values):
        if not low <= v <= high:
            return f"parameter '{name}'[{i}] = {v:g}: expected a value in [{low:g}, {high:g}]"
    return None


def _install_parameter_hooks(node: Node) -> None:
    """Once per node: int → double coercion (pre-set) and element ranges of arrays (on-set)."""
    if getattr(node, "_omx_param_hooks", None) is not None:
        return
    array_ranges: dict[str, tuple] = {}
    node._omx_param_hooks = array_ranges  # type: ignore[attr-defined]

    def pre_set(parameters: list) -> list:
        out = []
        for p in parameters:
            if node.has_parameter(p.name):
                want = Parameter.Type(node.describe_parameter(p.name).type)
                if want in (Parameter.Type.DOUBLE, Parameter.Type.DOUBLE_ARRAY):
                    p = _coerce(p, want)
            out.append(p)
        return out

    def on_set(parameters: list) -> SetParametersResult:
        for p in parameters:
            bounds = array_ranges.get(p.name)
            if bounds is not None and isinstance(p.value, (list, tuple, array.array)):
                reason = _check_array_range(p.name, p.value, bounds)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_pre_set_parameters_callback(pre_set)
    node.add_on_set_parameters_callback(on_set)


def _declare_error(name: str, exc: ParameterException, given: Optional[Parameter],
                   ptype: Parameter.Type, float_range: Optional[tuple],
                   int_range: Optional[tuple]) -> ConfigError:
    """A ConfigError saying what was given and what was expected."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    if given is not None and isinstance(exc, InvalidParameterTypeException):
        return ConfigError(f"parameter '{name}' = {given.value!r} is {_TYPE_WORDS.get(given.type_, given.type_)}: "
                           f"expected {_TYPE_WORDS.get(ptype, ptype)}")
    if (given is not None and isinstance(exc, InvalidParameterValueException)
            and (float_range is not None or int_range is not None)):
        return ConfigError(f"parameter '{name}' = {given.value!r}: expected "
                           f"{_range_text(float_range, int_range)}")
    text = _one_line(exc)
    if text.endswith(f": {name}"):      # rclpy appends the parameter name
        text = text[: -len(name) - 2]
    return ConfigError(f"parameter '{name}': {text}")


def declare(node: Node, name: str, default: ParamValue, description: str, *,
            float_range: Optional[tuple[float, float]] = None,
            int_range: Optional[tuple[int, int]] = None, read_only: bool = False,
            dynamic_typing: bool = False, array_type: Optional[type] = None,
            additional_constraints: str = "") -> Any:
    """Declare one parameter with a ParameterDescriptor and return its value (override or default).

    Args:
        node: the node.
        name: parameter name.
        default: bool, int, float, str, or a list/tuple/numpy array of one of them. An empty
            array needs ``array_type`` (e.g. ``declare(node, "initial_positions", [], "...",
            array_type=float)`` → a DOUBLE_ARRAY parameter whose value is ``[]`` unless set).
        description: what it is, with its unit (shown by ``ros2 param describe``).
        float_range / int_range: inclusive (low, high) bounds. Scalars: in the descriptor, checked
            by rclpy. Arrays: applied to every element, at start-up and on later sets (rclpy
            itself only checks scalars).
        read_only: cannot change after start-up.
        dynamic_typing: allow any type (then no int→double coercion).
        array_type: element type for array defaults (needed when the default is empty).
        additional_constraints: free text shown by ``ros2 param describe``.
    Integers given for a double (array) parameter (``-p rate:=1000``, ``-p kp:=[27, 28]``, ints in
    a params file) are accepted as doubles, at start-up and in later set_parameters calls.
    Returns:
        the value: bool/int/float/str, or a list for arrays.
    Raises:
        ConfigError: the given value has the wrong type or is out of range, e.g.
            "parameter 'gain' = 30.0: expected a value in [0, 10]".
        TypeError: the default itself is unusable (programming error).
    """
    value, ptype = _normalise_default(default, array_type)
    descriptor = ParameterDescriptor(name=name, description=description, read_only=read_only,
                                     dynamic_typing=dynamic_typing,
                                     additional_constraints=additional_constraints)
    if not dynamic_typing:
        descriptor.type = ptype.value
    is_array = ptype in _ARRAY_TYPES.values()
    if float_range is not None and not is_array:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0)]
    if int_range is not None and not is_array:
        descriptor.integer_range = [IntegerRange(
            from_value=int(int_range[0]), to_value=int(int_range[1]), step=0)]
    overrides = getattr(node, "_parameter_overrides", None)
    overrides = overrides if isinstance(overrides, dict) else {}
    if not dynamic_typing and ptype in (Parameter.Type.DOUBLE, Parameter.Type.DOUBLE_ARRAY) \
            and name in overrides:
        overrides[name] = _coerce(overrides[name], ptype)
    _install_parameter_hooks(node)
    try:
        if is_array and not value:
            # rclpy cannot infer a type from []: declare typed-but-unset, then set [] if no override
            param = node.declare_parameter(name, ptype, descriptor)
            if param.type_ == Parameter.Type.NOT_SET:
                node.set_parameters([Parameter(name, ptype, [])])
                param = node.get_parameter(name)
        else:
            param = node.declare_parameter(name, value, descriptor)
    except ParameterException as exc:
        raise _declare_error(name, exc, overrides.get(name), ptype, float_range, int_range) from None
    result = param.value
    if is_array:
        bounds = float_range if float_range is not None else int_range
        if bounds is not None:
            reason = _check_array_range(name, result, bounds)
            if reason:
                raise ConfigError(reason)
            node._omx_param_hooks[name] = tuple(bounds)  # type: ignore[attr-defined]
        return list(result)
    return result


# --------------------------------------------------------------------------- stamps and messages
def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time (e.g. ``msg.header.stamp``) → int nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int) -> Time:
    """int nanoseconds → builtin_interfaces/Time (negative times keep 0 <= nanosec < 1e9)."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    stamp = Time()
    stamp.sec = sec
    stamp.nanosec = nanosec
    return stamp


_F64 = np.dtype(np.float64)


def _doubles(values: Any) -> array.array:
    """A float64 array.array (what JointState stores) from an ndarray, array.array or sequence."""
    kind = type(values)
    if kind is array.array and values.typecode == "d":
        return values
    if kind is np.ndarray:
        if values.dtype != _F64 or not values.flags.c_contiguous:
            values = np.ascontiguousarray(values, dtype=np.float64)
        return array.array("d", values.tobytes())
    return array.array("d", values)


def joint_state(names: Sequence[str], stamp: Union[Time, int], position: Any = (),
                velocity: Any = (), effort: Any = (), frame_id: str = "") -> JointState:
    """A sensor_msgs/JointState (rad, rad/s, N·m — or A on goal_current).

    Args:
        names: joint names (list is stored as is; keep one list per node and reuse it).
        stamp: builtin_interfaces/Time or int ns.
        position, velocity, effort: (n,) ndarray / array.array / sequence, or empty.
    Cost: ~6-8 µs for 4 joints and 3 fields here (JointState() alone is ~3.5 µs); the fields are
    stored as float64 array.array (no per-element checks or appends). Passing ``stamp`` as the
    Time of the message being answered saves the ns → Time conversion (~0.6 µs).
    """
    msg = JointState()
    msg.header.stamp = stamp if isinstance(stamp, Time) else ns_to_stamp(stamp)
    if frame_id:
        msg.header.frame_id = frame_id
    msg.name = names if isinstance(names, list) else list(names)
    if len(position):
        msg.position = _doubles(position)
    if len(velocity):
        msg.velocity = _doubles(velocity)
    if len(effort):
        msg.effort = _doubles(effort)
    return msg


def message_type(type_name: str) -> type:
    """The Python class of a ROS message type: "sensor_msgs/msg/JointState" or "sensor_msgs/JointState".

    For nodes that pick their types from data (e.g. a recorder's topic list).
    Raises ConfigError naming the type and the expected form if it cannot be imported.
    """
    import importlib
    parts = type_name.strip("/").split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ConfigError(f"message type {type_name!r}: expected 'package/msg/Name'")
    package, kind, name = parts
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError):
        raise ConfigError(f"message type {type_name!r}: not found (is the package installed?)") from None


# --------------------------------------------------------------------------- JointState fast paths
_WIRE_CHECKS: dict = {}


def _checked(wire, key):
    """`wire` (a codec of omx_control.ros.wire) if it passed its check against rclpy.serialization (`verify`,
    cached per process under `key`), else None (the callers then use ordinary messages)."""
    if key not in _WIRE_CHECKS:
        _WIRE_CHECKS[key] = wire.verify()
    return wire if _WIRE_CHECKS[key] is None else None


def _wire(names: Sequence[str], fields: Sequence[str]):
    """A checked JointStateWire for this layout, or None."""
    wire = JointStateWire(names, fields)
    return _checked(wire, (tuple(wire.names), wire.fields))


def _read_raw(wire, data, msg_type):
    """Raw bytes of one message -> (decoded, message, reason), exactly one of them not None: `wire.decode(data)`
    by the codec; else the message by rclpy's reader (bytes in another data representation, or no codec: wire
    None); else why nothing can read them (codec limits, beyond wire.MAX_MESSAGE_BYTES, not a serialized
    message). Work is bounded by MAX_MESSAGE_BYTES."""
    if wire is not None:
        try:
            return wire.decode(data), None, None
        except OtherRepresentation:
            pass                          # another data representation: rclpy's reader below
        except WireError as err:
            return None, None, str(err)
    if len(data) > MAX_MESSAGE_BYTES:
        return None, None, f"oversized message: {len(data)} bytes, at most {MAX_MESSAGE_BYTES} read"
    if not known_representation(data):
        return None, None, "not a serialized message"
    try:
        return None, deserialize_message(data, msg_type), None
    except Exception as exc:  # noqa: BLE001 - unreadable bytes are bad input, not a crash
        return None, None, f"not a serialized {msg_type.__name__} ({_one_line(exc)})"


class JointStatePublisher:
    """Publisher of JointStates with fixed joint names and filled fields (e.g. effort for goal_current;
    position, velocity, effort for joint_states and reference), written as CDR bytes by `JointStateWire`
    (~2 µs instead of ~8-11 µs to build and convert a message), or as messages if the codec failed its check.

        pub = JointStatePublisher(node, "goal_current", names, ("effort",), COMMAND_QOS)
        pub.publish(stamp.sec, stamp.nanosec, current)          # (n,) arrays in FIELDS order
    """

    def __init__(self, node: Node, topic: str, names: Sequence[str], fields: Sequence[str],
                 qos: QoSProfile) -> None:
        self.publisher = node.create_publisher(JointState, topic, qos)
        self.wire = _wire(names, fields)
        self.names = list(names)
        self.fields = tuple(f for f in FIELDS if f in fields)

    def publish(self, sec: int, nanosec: int, *values) -> None:
        self.publisher.publish(self.serialize(sec, nanosec, *values))

    def serialize(self, sec: int, nanosec: int, *values):
        """What `publish` sends: bytes, or a JointState without the codec (for a message built ahead)."""
        if self.wire is not None:
            return self.wire.encode(sec, nanosec, *values)
        msg = joint_state(self.names, Time(sec=sec, nanosec=nanosec))
        for field, value in zip(self.fields, values, strict=True):
            setattr(msg, field, _doubles(value))
        return msg


class JointStateSubscription:
    """A JointState subscription read as bytes (see `subscribe_joint_states`): `subscription` (rclpy's),
    `skipped` = messages passed over because a newer one was waiting (newest_only), `taken` = messages taken."""

    def __init__(self, node: Node, topic: str, callback: Callable[[Sample], Any], qos: QoSProfile,
                 names: Sequence[str], fields: Sequence[str], newest_only: bool,
                 fast: Optional[Callable[[bytes], Optional[bool]]] = None) -> None:
        self.wire = _wire(names, fields)
        self.callback = callback
        self.fast = fast
        self.newest_only = bool(newest_only)
        self.skipped = 0
        self.taken = 0
        self.subscription = node.create_subscription(JointState, topic, self._on_bytes, qos, raw=True)

    def read(self, data) -> Sample:
        """Bytes of one message -> Sample; bytes nothing can read (or beyond the wire limits) -> a Sample with
        `name` None and the reason in `frame_id`. Work is bounded by wire.MAX_MESSAGE_BYTES."""
        sample, msg, reason = _read_raw(self.wire, data, JointState)
        if msg is None:
            return sample if reason is None else _unreadable(reason)
        stamp = msg.header.stamp
        sample = Sample(stamp.sec, stamp.nanosec, msg.header.frame_id, list(msg.name),
                        np.asarray(msg.position, dtype=float), np.asarray(msg.velocity, dtype=float),
                        np.asarray(msg.effort, dtype=float))
        reason = check_limits(sample)
        return sample if reason is None else _unreadable(reason)

    def _on_bytes(self, data) -> None:
        # The executor takes one message per "new message" event. Twice in ~20 bench runs on a loaded machine
        # every answer came a constant 284 / 588 ms late: a queue that never drained. So a waiting message never
        # depends on a later event: take whatever else is waiting after each one (~1 µs when the queue is empty).
        batch = [data]
        while (taken := self._take()) is not None:
            batch.append(taken)
        self.taken += len(batch)
        if not self.newest_only:
            for item in batch:
                self._deliver(item)
            return
        # newest first: a state older than one that could be used is obsolete (answering it is only a delay);
        # an older one is read only when every newer one was bad input
        for index in range(len(batch) - 1, -1, -1):
            if self._deliver(batch[index]):
                self.skipped += index
                return

    def poll(self) -> None:
        """Take and deliver what is waiting now, as the executor's callback would, from outside the executor (the
        realtime driver's busy-wait before a sample: a command that arrives then answers the sample it was sent
        for, not the next one). The executor's event for a message taken here finds nothing and calls nothing.
        ~1.3 µs a call when nothing waits."""
        data = self._take()
        if data is not None:
            self._on_bytes(data)

    def _take(self):
        """The bytes of the oldest waiting message, or None."""
        handle = self.subscription.handle
        with handle:
            taken = handle.take_message(JointState, True)
        return None if taken is None else taken[0]

    def _deliver(self, data):
        """The bytes to `fast` (if any), else, or when it returns None, read into a Sample for `callback`."""
        if self.fast is not None:
            used = self.fast(data)
            if used is not None:
                return used
        return self.callback(self.read(data))


def subscribe_joint_states(node: Node, topic: str, callback: Callable[[Sample], Any], qos: QoSProfile,
                           names: Sequence[str], fields: Sequence[str] = FIELDS, *,
                           newest_only: bool = False,
                           fast: Optional[Callable[[bytes], Optional[bool]]] = None) -> JointStateSubscription:
    """Subscription whose callback gets a `wire.Sample` (stamp, names, float64 arrays) of each JointState.

    The bytes are read by `JointStateWire` (fixed offsets for messages with these names and fields, any other
    JointState parsed in full, bytes in another representation by rclpy; ~3-6 µs instead of rclpy's ~9 µs
    conversion), or, if the codec failed its check, by rclpy. Bytes nothing can read, and messages beyond the
    wire limits (`wire.MAX_JOINTS` joints, `wire.MAX_NAME_BYTES` per name, refused before they are parsed
    further), reach the callback as a Sample with `name` None and the reason in `frame_id` (count and skip it).

    newest_only: of the messages waiting when the callback runs, only the newest is delivered; the callback
    returns True when it used the sample (answered it, or judged it stale), False for bad input, and then the
    next older one is delivered. The messages passed over are counted in `.skipped` (a realtime controller:
    a command for an obsolete state is a delay).

    fast: called first with each message's bytes; its True / False counts as the callback's, None hands the
    message to the general path (`read`, then `callback`). E.g. the controller's tick reads its driver's states
    with `JointStateWire.read_into` (`.wire`) and leaves anything else to `callback`.
    """
    return JointStateSubscription(node, topic, callback, qos, names, fields, newest_only, fast)


def subscribe_bounded(node: Node, msg_type: type, topic: str, callback: Callable[[Any], None], qos: QoSProfile,
                      max_bytes: int, refused: Callable[[str], None], max_joints: Optional[int] = None):
    """Subscription for messages a user sends now and then (goals), flood-proof (issue 11): the bytes are taken
    raw, a message longer than `max_bytes` (or, with `max_joints`, whose first sequence after the header —
    JointTrajectory.joint_names — is longer) is refused unread (``refused(reason)``, nothing parsed), others
    are deserialized by rclpy and passed to `callback`; bytes rclpy cannot read are refused too. So a flood of
    malformed or oversized messages costs a length check each, not a conversion that grows with their size."""
    name = getattr(msg_type, "__name__", str(msg_type))

    def on_bytes(data):
        if len(data) > max_bytes:
            refused(f"oversized {name}: {len(data)} bytes, at most {max_bytes} read")
            return
        if max_joints is not None and (header_sequence_count(data) or 0) > max_joints:
            refused(f"{name} with {header_sequence_count(data)} joints, at most {max_joints} read")
            return
        if not known_representation(data):
            refused(f"unreadable {name} bytes (no serialized message)")
            return
        try:
            msg = deserialize_message(data, msg_type)
        except Exception as exc:  # noqa: BLE001 - bad input, not a crash
            refused(f"unreadable {name} bytes ({_one_line(exc)})")
            return
        callback(msg)
    return node.create_subscription(msg_type, topic, on_bytes, qos, raw=True)


def _unreadable(reason: str) -> Sample:
    return Sample(0, 0, reason, None, _NO_VALUES, _NO_VALUES, _NO_VALUES)


_NO_VALUES = np.empty(0)


# --------------------------------------------------------------------------- Float64MultiArray fast paths
def _array_wire(n: int) -> Optional[Float64ArrayWire]:
    """A checked Float64ArrayWire for n values, or None."""
    return _checked(Float64ArrayWire(n), ("std_msgs/Float64MultiArray", int(n)))


class Float64ArrayPublisher:
    """Publisher of std_msgs/Float64MultiArray vectors of n values with an empty layout (what ros2_controllers'
    forward_command_controller reads: issue 13), written as CDR bytes by `wire.Float64ArrayWire`, or as messages
    if the codec failed its check.

        pub = Float64ArrayPublisher(node, "/effort_controller/commands", 4, COMMAND_QOS)
        pub.publish(u)                                          # (n,) float array, N·m for an effort group
    """

    def __init__(self, node: Node, topic: str, n: int, qos: QoSProfile) -> None:
        self.publisher = node.create_publisher(Float64MultiArray, topic, qos)
        self.wire = _array_wire(n)

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def publish(self, values) -> None:
        self.publisher.publish(self.serialize(values))

    def serialize(self, values):
        """What `publish` sends: bytes, or a Float64MultiArray without the codec."""
        if self.wire is not None:
            return self.wire.encode(values)
        return Float64MultiArray(data=np.asarray(values, dtype=float).tolist())


class Float64ArrayReader:
    """Reader of raw std_msgs/Float64MultiArray bytes (a subscription made with ``raw=True``): ``read(data)`` ->
    ``(values, None)`` with the message's data as a float64 array (any count up to `wire.MAX_JOINTS`: checking it
    is the caller's), or ``(None, reason)`` for bytes nothing can read or beyond the wire limits (refused before
    they are parsed further). Bytes in another data representation, and every message if the codec failed its
    check, go through rclpy's reader."""

    def __init__(self, n: int) -> None:
        self.wire = _array_wire(n)

    def read(self, data):
        values, msg, reason = _read_raw(self.wire, data, Float64MultiArray)
        if msg is None:
            return values, reason
        values = np.asarray(msg.data, dtype=float)
        if values.size > MAX_JOINTS:
            return None, f"{values.size} values: at most {MAX_JOINTS} read"
        return values, None


# --------------------------------------------------------------------------- timer work beside a loop
#: Timer work waits for the loop's next event while the loop had one within this (`DeferredWork`).
DEFER_MAX_S = 0.02


class DeferredWork:
    """Timer callbacks (diagnostics, housekeeping) of a node whose loop runs in the same thread: run at the
    timer's moment, one delays a loop message that arrives meanwhile (a state to answer, a command to apply).
    ``request(work)`` (from the timer) runs `work` at once unless `active()` — the loop had an event within
    DEFER_MAX_S — and keeps it otherwise (once, however often asked) for ``run()``, which the loop calls right
    after its event (a command sent, a command applied), where the next one is most of a period away."""

    def __init__(self, active: Callable[[], bool]) -> None:
        self._active = active
        self.pending: list = []

    def request(self, work: Callable[[], Any]) -> None:
        if work not in self.pending:
            self.pending.append(work)
        if not self._active():
            self.run()

    def run(self) -> None:
        work, self.pending = self.pending, []
        for call in work:
            call()


class ThrottledWarnings:
    """Warnings that cost a dict update in the hot path and are logged by a slow timer.

    Hot path (a 1–4 kHz callback): ``warnings.note("bad goal_current", str(err))`` — records the
    reason, a count and the latest detail, nothing else. A steady-clock timer (``period`` s, wall
    time, so it also runs under ``use_sim_time``) logs each reason noted since the last flush once:
    ``"<reason>: <detail> (N times in the last P s)"``. So every reason is logged at most once per
    ``period`` seconds, never from inside the tick. ``totals`` keeps per-reason counts since start
    (for diagnostics).

    Args:
        node: node whose logger and timer are used.
        period: s between flushes (default 1.0).
        level: "warn", "error" or "info".
    """

    def __init__(self, node: Node, period: float = 1.0, *, level: str = "warn") -> None:
        self.period = float(period)
        self.totals: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._details: dict[str, str] = {}
        if level not in ("warn", "error", "info"):
            raise ValueError(f"level {level!r}: expected 'warn', 'error' or 'info'")
        self.level = level
        self._logger = NodeLog(node.get_logger())
        self._logged_at: dict[str, float] = {}
        self._timer = node.create_timer(self.period, self.flush,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def note(self, reason: str, detail: str = "") -> None:
        """Record one occurrence of ``reason`` (hot path: two dict writes, no logging)."""
        self._counts[reason] = self._counts.get(reason, 0) + 1
        if detail:
            self._details[reason] = detail

    def log_now(self, reason: str, detail: str = "") -> None:
        """For events a user waits to read (a refused goal): logged at once as ``"<reason>: <detail>"`` unless
        the same reason was logged less than ``period`` s ago; then it is only noted (a flood of them costs a
        dict update each and one line per period)."""
        import time as _time
        now = _time.monotonic()
        if now - self._logged_at.get(reason, -math.inf) < self.period:
            self.note(reason, detail)
            return
        self._logged_at[reason] = now
        self.totals[reason] = self.totals.get(reason, 0) + 1
        self._emit(f"{reason}: {detail}" if detail else reason)

    def flush(self) -> None:
        """Log every reason noted since the last flush, in one log call (a flood of many kinds of bad input
        costs one line a period, not one per kind; through `NodeLog`, ~9 µs a line, rclpy's logger ~0.4 ms).
        Called by the timer; callable directly."""
        if not self._counts:
            return
        counts, self._counts = self._counts, {}
        details, self._details = self._details, {}
        lines = []
        for reason, count in counts.items():
            self.totals[reason] = self.totals.get(reason, 0) + count
            detail = details.get(reason)
            text = f"{reason}: {detail}" if detail else reason
            lines.append(f"{text} ({count} time{'s' if count != 1 else ''} in the last {self.period:g} s)")
        self._emit("\n".join(lines))

    def _emit(self, line: str) -> None:
        if self.level == "warn":
            self._logger.warning(line)
        elif self.level == "error":
            self._logger.error(line)
        else:
            self._logger.info(line)
