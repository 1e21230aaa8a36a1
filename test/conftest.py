"""Shared pytest fixtures: an isolated ROS graph per test session, processes, and a probe node.

- Session isolation (at import, before any rclpy.init; `omx_control.domains.own_ros_graph`): ``ROS_DOMAIN_ID`` =
  a free id in [1, 101] held (flock) for the session, so concurrent sessions on this host never share one,
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_LOCALHOST_ONLY`` removed, then
  `omx_control.ros.transport.configure` (the same LOCALHOST discovery on UDPv4 only: no shared-memory transport,
  whose health check stalls a sender ~333 ms when a participant joins). Child processes inherit it (and the PyPI
  wheels' bootstrap variables, so they skip the ~1 s re-exec).
- ``launch(executable, *args, env=None) -> Proc``: start a console script from the venv's bin/
  (or any path / ``sys.executable``), stdout/stderr to files under tmp_path, own session; every
  process still running at teardown gets SIGINT, then SIGKILL to its process group; children
  get SIGTERM if the pytest process dies (PR_SET_PDEATHSIG), and leftovers are killed at exit.
- ``probe``: an in-process rclpy node in its own Context, spun by a background thread:
  ``publisher``, ``collect``, ``subscribe``, ``wait_until``, ``retry_until``,
  ``wait_for_subscribers``, ``wait_for_publishers``.
"""
from __future__ import annotations

import atexit
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Optional

import pytest

from helpers.thread_sched import thread_slices  # noqa: F401  (the nodes' tests import it from here)

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


_SESSION_DOMAIN = None    # omx_control.domains.HeldDomain: this session's ROS domain, held until the process ends


def _isolate_ros_graph() -> int:
    """Hold this session's ROS domain (idempotent: keeps the one this process holds): a free id in [1, 101]
    (ROS 2's safe range on Linux, 0 excluded), locked for the session so no concurrent session on this host
    picks it (omx_control/domains.py)."""
    global _SESSION_DOMAIN
    from omx_control.domains import own_ros_graph

    _SESSION_DOMAIN = own_ros_graph(held=_SESSION_DOMAIN)   # LOCALHOST discovery on UDPv4, as the nodes do
    return int(os.environ["ROS_DOMAIN_ID"])


_isolate_ros_graph()   # at import: before any test module can call rclpy.init


def apply_env_changes(env: dict, changes) -> dict:
    """`env` with `changes` applied in place (a value None removes the variable); returns `env`."""
    for key, value in changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def pytest_configure(config: pytest.Config) -> None:
    # lark (pulled in by the ROS message tooling) imports the deprecated sre_parse: not ours
    config.addinivalue_line("filterwarnings", "ignore:module 'sre_:DeprecationWarning")


def pytest_sessionstart(session: pytest.Session) -> None:
    """Fill numba's kernel cache before any test starts a node: on an empty cache (a fresh clone) every node
    process would compile the kernels itself for ~30 s of CPU, two at once on two cores."""
    from omx_control.cli.precompile import precompile

    precompile(verbose=False)


@pytest.fixture(scope="session", autouse=True)
def ros_domain() -> int:
    """This session's ROS_DOMAIN_ID (set at conftest import; re-asserted here)."""
    return _isolate_ros_graph()


def set_parameters_request(**values):
    """rcl_interfaces/SetParameters request: bool → bool, str → string, list/tuple → double array, else → double."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    request = SetParameters.Request()
    for name, value in values.items():
        if isinstance(value, bool):
            typed = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        elif isinstance(value, str):
            typed = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        elif isinstance(value, (list, tuple)):
            typed = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                   double_array_value=[float(v) for v in value])
        else:
            typed = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
        request.parameters.append(Parameter(name=name, value=typed))
    return request


# --------------------------------------------------------------------------- processes
def _parent_death_signal() -> Optional[Callable[[], None]]:
    """A preexec_fn asking Linux to SIGTERM the child when this (pytest) process dies.

    So a pytest run killed by a timeout or SIGKILL leaves no driver spinning on the shared machine.
    The libc function is looked up here, before fork; the child only makes the one prctl call.
    """
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    pr_set_pdeathsig, sigterm = 1, int(signal.SIGTERM)

    def preexec() -> None:
        prctl(pr_set_pdeathsig, sigterm)

    return preexec


_PREEXEC = _parent_death_signal()
_LIVE: "set[Proc]" = set()


def fifo_allowed() -> bool:
    """Whether a process of this user may take SCHED_FIFO here (CAP_SYS_NICE / RLIMIT_RTPRIO), asked in a child
    so this pytest process keeps its scheduling (the branch a realtime_priority test must see)."""
    code = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))"
    return subprocess.run([sys.executable, "-S", "-c", code], capture_output=True).returncode == 0


def thread_policies(pid: int) -> set:
    """{(policy, priority)} over every thread of process `pid` (from the kernel, /proc/PID/task)."""
    out = set()
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            out.add((os.sched_getscheduler(int(tid)), os.sched_getparam(int(tid)).sched_priority))
        except ProcessLookupError:
            continue
    return out


def custom_slices_supported() -> bool:
    """Linux >= 6.12 honours a SCHED_OTHER task's own time slice (sched_attr.sched_runtime, EEVDF)."""
    major, minor = (int(x) for x in os.uname().release.split(".")[:2])
    return (major, minor) >= (6, 12)


def _kill_leftovers() -> None:
    """atexit: kill the process group of every Proc still alive (e.g. after a KeyboardInterrupt)."""
    for proc in list(_LIVE):
        proc.kill()


atexit.register(_kill_leftovers)


class Proc:
    """A started process: ``.pid``, ``.returncode``, ``.stdout`` / ``.stderr`` (text so far),
    ``.wait(timeout) -> returncode``, ``.stop(timeout=10) -> returncode`` (SIGINT, wait, SIGKILL),
    ``.send_signal(sig)``, ``.running``; ``.started`` = time.monotonic() at Popen."""

    def __init__(self, argv: list[str], workdir: Path, env: dict[str, str], tag: str) -> None:
        self.argv = argv
        self._out_path = workdir / f"{tag}.stdout"
        self._err_path = workdir / f"{tag}.stderr"
        self._out = open(self._out_path, "wb")
        self._err = open(self._err_path, "wb")
        self.started = time.monotonic()
        self.popen = subprocess.Popen(argv, stdout=self._out, stderr=self._err, stdin=subprocess.DEVNULL,
                                      env=env, cwd=str(REPO), start_new_session=True,
                                      preexec_fn=_PREEXEC)
        self.pid = self.popen.pid
        _LIVE.add(self)

    @property
    def returncode(self) -> Optional[int]:
        return self.popen.poll()

    @property
    def running(self) -> bool:
        return self.popen.poll() is None

    @property
    def stdout(self) -> str:
        return self._out_path.read_text(errors="replace")

    @property
    def stderr(self) -> str:
        return self._err_path.read_text(errors="replace")

    def send_signal(self, sig: int = signal.SIGINT) -> None:
        if self.running:
            self.popen.send_signal(sig)

    def wait(self, timeout: Optional[float] = None) -> Optional[int]:
        """Return code, or None if still running after ``timeout`` s."""
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def wait_for_output(self, text: str, timeout: float = 10.0, *, stream: str = "stdout") -> bool:
        """True once ``text`` appears in stdout (or stderr); False on timeout or process exit."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in (self.stdout if stream == "stdout" else self.stderr):
                return True
            if not self.running:
                return text in (self.stdout if stream == "stdout" else self.stderr)
            time.sleep(0.01)
        return False

    def stop(self, timeout: float = 10.0, sig: int = signal.SIGINT) -> int:
        """SIGINT (or ``sig``), wait ``timeout`` s, then SIGKILL the whole process group."""
        if self.running:
            self.popen.send_signal(sig)
            if self.wait(timeout) is None:
                self.kill()
        self.popen.wait()
        self._kill_group()
        self._out.close()
        self._err.close()
        _LIVE.discard(self)
        return self.popen.returncode

    def kill(self) -> None:
        """SIGKILL the process group now and reap the process."""
        self._kill_group()
        self.popen.wait()
        _LIVE.discard(self)

    def _kill_group(self) -> None:
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


@pytest.fixture
def launch(tmp_path: Path) -> Iterator[Callable[..., Proc]]:
    """``launch("omx_driver", "--ros-args", "-p", "mode:=lockstep")`` → Proc.

    The first argument is a console script on the venv's bin/ (e.g. "omx_driver"), an absolute
    path, or ``sys.executable`` (then the rest is a script and its args, relative to the repo).
    ``env=`` adds/overrides environment variables (None removes one). The repo is put on PYTHONPATH, output is
    unbuffered. Every process is stopped at teardown.
    """
    procs: list[Proc] = []

    def start(executable: str, *args: str, env: Optional[dict[str, str]] = None) -> Proc:
        exe = str(executable)
        if os.sep not in exe and (BIN / exe).exists():
            exe = str(BIN / exe)
        full_env = dict(os.environ)
        full_env["PYTHONUNBUFFERED"] = "1"
        full_env["PYTHONPATH"] = os.pathsep.join(
            [str(REPO)] + [p for p in full_env.get("PYTHONPATH", "").split(os.pathsep) if p])
        apply_env_changes(full_env, env or {})
        tag = f"{len(procs):02d}_{Path(args[0] if exe == sys.executable and args else exe).stem}"
        proc = Proc([exe, *map(str, args)], tmp_path, full_env, tag)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        proc.stop(timeout=10)


# --------------------------------------------------------------------------- probe node
class Probe:
    """An rclpy node in its own Context, spun by a background thread (SingleThreadedExecutor, or the
    EventsExecutor with ``executor="events"``). ``poll_period`` (s): instead of waiting for each message, the
    thread wakes every poll_period and handles what is ready (a light observer of a 1 kHz loop).

    Everything it receives is appended to plain lists by the executor thread; the test thread
    reads them and waits with `wait_until`.
    """

    def __init__(self, name: str = "probe", executor: str = "single", poll_period: Optional[float] = None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"{name}_{os.getpid()}_{id(self) % 100000}", context=self.context)
        if executor == "events":
            from rclpy.experimental import EventsExecutor
            self.executor = EventsExecutor(context=self.context)
        else:
            self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.poll_period = poll_period
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=f"{name}-spin", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            if self.poll_period is None:
                self.executor.spin_once(timeout_sec=0.02)
                continue
            # a light observer: wake every poll_period, handle what is ready (keep-last readers hold the newest),
            # and stop at the first empty wait: 20 blind spin_once calls a wake-up (~0.15 ms each) cost this
            # process ~30 % of a core beside the 1 kHz loop it observes
            self._stop.wait(self.poll_period)
            for _ in range(20):
                if not self._handle_one_ready():
                    break

    def _handle_one_ready(self) -> bool:
        """spin_once(timeout_sec=0), telling whether there was anything to handle."""
        from rclpy.executors import ShutdownException, TimeoutException
        try:
            handler, _, _ = self.executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except (ShutdownException, TimeoutException):
            return False
        handler()
        handler.result()                     # raises what the callback raised, as spin_once does
        return True

    @staticmethod
    def qos(depth: int = 100, *, latched: bool = False) -> Any:
        """Reliable keep-last QoS (transient local when ``latched``)."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                          else DurabilityPolicy.VOLATILE)

    def publisher(self, topic: str, msg_type: type, qos_depth: int = 100, *, latched: bool = False) -> Any:
        return self.node.create_publisher(msg_type, topic, self.qos(qos_depth, latched=latched))

    def collect(self, topic: str, msg_type: type, depth: int = 1000, *, latched: bool = False,
                callback: Optional[Callable[[Any], None]] = None) -> list:
        """Subscribe; return the list the messages are appended to (optionally also ``callback``)."""
        received: list = []

        def on_msg(msg: Any) -> None:
            received.append(msg)
            if callback is not None:
                callback(msg)

        self.node.create_subscription(msg_type, topic, on_msg, self.qos(depth, latched=latched))
        return received

    def subscribe(self, topic: str, msg_type: type, callback: Callable[[Any], None], depth: int = 1000) -> Any:
        """Subscribe with a callback run on the probe's executor thread."""
        return self.node.create_subscription(msg_type, topic, callback, self.qos(depth))

    @staticmethod
    def wait_until(predicate: Callable[[], bool], timeout: float = 10.0, interval: float = 0.005) -> bool:
        """Poll ``predicate`` until True (→ True) or ``timeout`` s (→ False)."""
        deadline = time.monotonic() + timeout
        while True:
            if predicate():
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(interval)

    def retry_until(self, action: Callable[[], None], predicate: Callable[[], bool],
                    timeout: float = 10.0, period: float = 0.2) -> bool:
        """Call ``action`` (e.g. publish a ping) every ``period`` s until ``predicate`` holds.

        Discovery is not symmetric: our side can see a match before the other side's publisher has
        matched our subscription, so a first message can be lost; repeating it is the robust way
        to know a round trip works before measuring one.
        """
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            action()
            if self.wait_until(predicate, min(period, max(0.0, deadline - time.monotonic()))):
                return True
        return predicate()

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = 10.0) -> bool:
        """True once ``publisher`` is matched by >= ``count`` subscriptions."""
        return self.wait_until(lambda: publisher.get_subscription_count() >= count, timeout)

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 10.0) -> bool:
        """True once >= ``count`` publishers exist on ``topic`` (graph discovery)."""
        return self.wait_until(lambda: self.node.count_publishers(topic) >= count, timeout)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def probe() -> Iterator[Probe]:
    """An in-process probe node (own Context, background spin thread), closed at teardown."""
    p = Probe()
    try:
        yield p
    finally:
        p.close()
