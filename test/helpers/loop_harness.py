"""The realtime loop as a user starts it, observed from outside (issue 11): for tests and benchmarks.

    from helpers.loop_harness import RealtimeLoop, cpu_hog
    with cpu_hog():                                   # optional: one CPU-bound process beside the loop
        loop = RealtimeLoop(workdir)                  # omx_driver (config/driver.yaml: realtime 1 kHz, watchdog
        try:                                          # 100 ms), then 0.5 s later omx_controller (controller.yaml)
            loop.goal(HOLD); assert loop.reached(HOLD)
            loop.reset_statistics(); t0 = loop.now_ns()
            summary = loop.flood(1.0)                 # test/helpers/flood.py on every input topic
            bus = loop.bus(); deviation = loop.hold_deviation(HOLD, t0, loop.now_ns())
        finally:
            codes = loop.stop()                       # SIGINT both: [controller, driver] exit codes

Processes are conftest `Proc`s (own process group, killed at teardown); the probe is a conftest `Probe` on an
EventsExecutor (diagnostics, goals, services). The driver's states are read by a thread of their own, as bytes
(the flood puts garbage on that topic too), with their message info: a state's arrival is the time this
process's DDS reader received it (rmw's received_timestamp, wall clock), not the time Python got to it, so a
pause of this process's Python (a garbage collection, the test's own work) is not counted as the loop's lateness.
Kept per state: (arrival ns, stamp ns, q, effort), and the driver's write time (source_timestamp) and the time
Python read it. Everything runs on this process's ROS domain.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from conftest import BIN, REPO, Probe, Proc
from helpers.hog import cpu_hog  # noqa: F401  (re-exported: `from helpers.loop_harness import cpu_hog`)
from helpers.service import call_service

from omx_control.ros.wire import JointStateWire

NAMES = ["joint1", "joint2", "joint3", "joint4"]
# rad: seed 000's π/4 goal pose (gravity loads joints 2-4) and a move of 0.3-0.5 rad per joint from it; the
# default gains settle such moves within 1e-3 rad in ~0.6-0.7 s with commands 1-3 periods late (simulated)
HOLD = np.array([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4])
GOAL = np.array([0.3, -0.5, -0.5, -0.6])
DRIVER_YAML = REPO / "config" / "driver.yaml"
CONTROLLER_YAML = REPO / "config" / "controller.yaml"
ECHO = REPO / "bench" / "bench_controller.py"   # its --echo node: answers each state with zero current, nothing else
FLOOD = REPO / "test" / "helpers" / "flood.py"
KT = 1.78
STATE_POLL_S = 0.002        # observe="every": the state reader's wait when its reader is empty (s)
SAMPLED_POLL_S = 0.01       # observe="sampled" (keep-last 1): the newest state every 10 ms


class StateLog:
    """The observed states in preallocated numpy columns: appending makes no Python objects, so the observer's
    process has nothing for its garbage collector to walk (a list of ~10^5 tuples of arrays gave it pauses of
    ~0.3 s, which showed up as states arriving 300 ms late). Columns of `times` (ns, wall clock): arrival (the DDS
    reader's reception), stamp, the driver's write (source_timestamp), Python's read. `[-1]` -> (arrival ns,
    stamp ns) of the newest."""

    ARRIVAL, STAMP, SOURCE, READ = range(4)

    def __init__(self, capacity=1 << 18):
        self.times = np.zeros((capacity, 4), dtype=np.int64)
        self.values = np.zeros((capacity, 8))
        self.count = 0

    def append(self, arrival_ns, stamp_ns, q, effort, source_ns=0, read_ns=0):
        k = self.count
        if k == len(self.times):             # keep the newer half (hours of a 1 kHz loop)
            half = k // 2
            self.times[:half], self.values[:half] = self.times[half:], self.values[half:]
            k = self.count = half
        self.times[k] = arrival_ns, stamp_ns, source_ns, read_ns
        self.values[k, :4], self.values[k, 4:] = q, effort
        self.count = k + 1

    def __len__(self):
        return self.count

    def __bool__(self):
        return self.count > 0

    def __getitem__(self, index):
        if index != -1 or not self.count:
            raise IndexError("StateLog supports [-1] (the newest state) only")
        return tuple(int(v) for v in self.times[self.count - 1, :2])

    def window(self, t_from_ns, t_to_ns=None):
        n = self.count
        times, values = self.times[:n], self.values[:n]
        keep = times[:, 1] >= t_from_ns
        if t_to_ns is not None:
            keep &= times[:, 1] <= t_to_ns
        return times[keep, 0].copy(), times[keep, 1].copy(), values[keep, :4].copy(), values[keep, 4:].copy()

    def timing(self, t_from_ns, t_to_ns=None):
        """(stamp, source, arrival, read) ns of the states stamped in [t_from, t_to]."""
        n = self.count
        times = self.times[:n]
        keep = times[:, 1] >= t_from_ns
        if t_to_ns is not None:
            keep &= times[:, 1] <= t_to_ns
        t = times[keep]
        return t[:, 1].copy(), t[:, 2].copy(), t[:, 0].copy(), t[:, 3].copy()


class StateReader:
    """joint_states read as bytes with their message info by a thread of its own: every `poll_s` it takes what
    its reader holds (rclpy's EventsExecutor cannot hand a callback the message info; the received_timestamp is
    set on reception, so polling delays only Python's read, not the arrival time measured)."""

    def __init__(self, context, qos, callback, poll_s):
        import rclpy
        from sensor_msgs.msg import JointState

        self.node = rclpy.create_node(f"loop_states_{os.getpid()}_{id(self) % 100000}", context=context)
        self.sub = self.node.create_subscription(JointState, "joint_states", lambda _msg: None, qos, raw=True)
        self.callback, self.poll_s = callback, poll_s
        self.context = context
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="loop-states", daemon=True)
        self._thread.start()

    def _run(self):
        from rclpy.exceptions import InvalidHandle
        handle, msg_type = self.sub.handle, self.sub.msg_type
        while not self._stop.is_set() and self.context.ok():
            try:
                with handle:
                    taken = handle.take_message(msg_type, True)
            except InvalidHandle:
                return
            if taken is None:
                self._stop.wait(self.poll_s)
            else:
                self.callback(*taken)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self.node.destroy_node()


class RealtimeLoop:
    """Driver + controller as a user starts them, and a probe watching from outside."""

    def __init__(self, workdir: Path, driver_args=(), controller_args=(), controller_delay=0.5,
                 start_controller=True, observe="every"):
        """observe: "every" state as it arrives (state ages), or "sampled": the newest state every 10 ms
        (keep-last 1; hold deviations), which loads the 2-core machine less (a 1 kHz observer measured here
        roughly doubled the loop's unanswered samples). Both read joint_states best effort."""
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.procs: list[Proc] = []
        self.driver = self.controller = self._state_reader = None
        if observe not in ("every", "sampled"):
            raise ValueError(f"observe {observe!r}: expected 'every' or 'sampled'")
        self.observe = observe
        self.probe = Probe("loop_probe", executor="events") if observe == "every" else \
            Probe("loop_probe", poll_period=0.01)
        try:
            self._setup()
            self.driver = self.start_driver(driver_args)
            if start_controller:
                time.sleep(controller_delay)
                self.controller = self.start_controller(controller_args)
        except BaseException:
            self.stop()
            raise

    # ------------------------------------------------------------------ set-up
    def _setup(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        node = self.probe.node
        self.states = StateLog()            # the driver's states: arrival ns (wall clock), stamp ns, q, effort
        self.bad_on_joint_states = 0
        wire = JointStateWire(NAMES)

        def on_state(data, info):
            read = time.time_ns()
            try:
                s = wire.decode(data)
            except ValueError:
                self.bad_on_joint_states += 1
                return
            if s.name != NAMES or s.frame_id or s.position.size != 4 or not np.isfinite(s.position).all() \
                    or s.effort.size != 4:
                self.bad_on_joint_states += 1   # the flood's, not the driver's
                return
            arrival = int(info.get("received_timestamp") or 0) or read
            self.states.append(arrival, s.stamp_ns, s.position, s.effort,
                               int(info.get("source_timestamp") or 0), read)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        # best effort, as a realtime observer should be: a reliable reader delivers in order, and one sample
        # lost under load held every later one back by ~300 ms (measured), which is the observer's artefact
        state_qos = QoSProfile(depth=1000 if self.observe == "every" else 1,
                               reliability=ReliabilityPolicy.BEST_EFFORT)
        self._state_reader = StateReader(self.probe.context, state_qos, on_state,
                                         STATE_POLL_S if self.observe == "every" else SAMPLED_POLL_S)
        self.diagnostics = self.probe.collect("diagnostics", DiagnosticArray, 1000)
        self.goal_pub = node.create_publisher(JointState, "goal", qos)

    def _launch(self, tag, argv):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = Proc([str(a) for a in argv], self.workdir, env, f"{len(self.procs):02d}_{tag}")
        self.procs.append(proc)
        return proc

    def start_driver(self, args=()):
        """omx_driver with config/driver.yaml (+ args, e.g. "-p", "rate:=500.0")."""
        proc = self._launch("driver", [BIN / "omx_driver", "--ros-args", "--params-file", DRIVER_YAML, *args])
        self.driver = proc
        return proc

    def start_controller(self, args=()):
        proc = self._launch("controller", [BIN / "omx_controller", "--ros-args", "--params-file",
                                           CONTROLLER_YAML, *args])
        self.controller = proc
        return proc

    def start_echo(self):
        """In place of the controller: bench_controller's echo node (a baseline: same runtime, QoS and scheduling as
        the controller, answers each joint_states sample on goal_current with its stamp and zero current)."""
        proc = self._launch("echo", [sys.executable, ECHO, "--echo"])
        self.controller = proc
        return proc

    def wait_answering(self, timeout=90.0):
        """Until the controller logged "ready" and the driver counts answered samples."""
        assert self.controller.wait_for_output("ready", timeout, stream="stderr"), self.logs()
        assert self.probe.wait_until(lambda: int(self.bus().get("answered_samples", 0)) > 0, timeout), self.logs()

    # ------------------------------------------------------------------ reading
    def now_ns(self):
        return time.time_ns()

    def _status(self, suffix):
        for array in reversed(list(self.diagnostics)):
            for status in array.status:
                if status.name.endswith(suffix):
                    values = {kv.key: kv.value for kv in status.values}
                    values["_message"] = status.message
                    return values
        return {}

    def bus(self):
        """The driver's latest bus status {key: str}."""
        return self._status("omx_driver: bus")

    def joint(self, name):
        return self._status(f"omx_driver: {name}")

    def loop_status(self):
        """The controller's latest status "pdgc_controller: loop"."""
        return self._status(": loop")

    def loop_statuses(self, t_from_ns, t_to_ns):
        """The controller's loop statuses {key: str} published (header stamp) in [t_from, t_to], oldest first."""
        found = []
        for array in list(self.diagnostics):
            stamp = array.header.stamp.sec * 1_000_000_000 + array.header.stamp.nanosec
            if t_from_ns <= stamp <= t_to_ns:
                found += [{kv.key: kv.value for kv in status.values} for status in array.status
                          if status.name.endswith(": loop")]
        return found

    def fresh_bus(self, after_ns, timeout=5.0):
        """The first bus status published after wall time `after_ns` (diagnostics at 2 Hz)."""
        def find():
            for array in reversed(list(self.diagnostics)):
                stamp = array.header.stamp.sec * 1_000_000_000 + array.header.stamp.nanosec
                if stamp <= after_ns:
                    return None
                for status in array.status:
                    if status.name == "omx_driver: bus":
                        return {kv.key: kv.value for kv in status.values}
            return None
        assert self.probe.wait_until(lambda: find() is not None, timeout), "no fresh driver diagnostics"
        return find()

    def window(self, t_from_ns, t_to_ns=None):
        """Driver states stamped in [t_from, t_to]: (arrival ns, stamp ns, q, effort) arrays."""
        return self.states.window(t_from_ns, t_to_ns)

    def hold_deviation(self, q_hold, t_from_ns, t_to_ns):
        _, _, q, _ = self.window(t_from_ns, t_to_ns)
        assert len(q) > 0, "no driver states in the window"
        return float(np.abs(q - q_hold).max())

    def state_ages_ms(self, t_from_ns, t_to_ns=None):
        """Age of each driver state at this subscriber: arrival (its DDS reader's reception) − stamp (ms)."""
        arrival, stamp, _, _ = self.window(t_from_ns, t_to_ns)
        return (arrival - stamp) * 1e-6

    def state_age_split_ms(self, t_from_ns, t_to_ns=None, percentile=99.0):
        """Where the states' age comes from, as `percentile`s (ms) of the states stamped in [t_from, t_to]:
        "write": the driver's write after the stamp (source_timestamp − stamp: a late or stalled driver),
        "transport": reception after the write (arrival − source), "age": the two together (arrival − stamp), and
        "read": this process's Python after the reception (not part of the age: the observer's own lag)."""
        stamp, source, arrival, read = self.states.timing(t_from_ns, t_to_ns)
        if not len(stamp):
            return {}
        pct = lambda x: float(np.percentile(x * 1e-6, percentile))   # noqa: E731
        return {"age": pct(arrival - stamp), "write": pct(source - stamp), "transport": pct(arrival - source),
                "read": pct(read - arrival)}

    # ------------------------------------------------------------------ acting
    def goal(self, q):
        from omx_control.ros.runtime import joint_state
        assert self.probe.wait_for_subscribers(self.goal_pub, timeout=30.0), self.logs()
        t = self.now_ns()
        self.goal_pub.publish(joint_state(NAMES, 0, position=np.asarray(q, dtype=float)))
        return t

    def reached(self, q, tolerance=1e-3, within_s=2.0, hold_s=0.2):
        """True when, `within_s` s after the goal (sent now), every state of the following `hold_s` s is
        within `tolerance` rad of q on every joint."""
        t_goal = self.goal(q)
        t_check = t_goal + int(within_s * 1e9)
        self.probe.wait_until(lambda: self.states and self.states[-1][1] >= t_check + int(hold_s * 1e9),
                              within_s + hold_s + 10.0)
        _, _, positions, _ = self.window(t_check, t_check + int(hold_s * 1e9))
        return len(positions) > 0 and float(np.abs(positions - q).max()) < tolerance

    def settling_time(self, q, tolerance=1e-3, timeout_s=40.0, hold_s=0.2):
        """Send the goal q now; the time (s of sample time after it) from which every state stays within
        `tolerance` rad of q on every joint for at least `hold_s`, or None if that did not happen in `timeout_s`."""
        t_goal = self.goal(q)
        result = {}

        def settled():
            _, stamp, positions, _ = self.window(t_goal)
            if len(stamp) == 0:
                return False
            outside = np.flatnonzero(np.abs(positions - q).max(axis=1) >= tolerance)
            entered = stamp[outside[-1] + 1] if len(outside) and outside[-1] + 1 < len(stamp) else \
                (stamp[0] if not len(outside) else None)
            if entered is None or stamp[-1] - entered < hold_s * 1e9:
                return False
            result["t"] = (entered - t_goal) * 1e-9
            return True
        self.probe.wait_until(settled, timeout_s, interval=0.05)
        return result.get("t")

    def error_after(self, q, t_goal_ns, seconds):
        """Largest |q_i − goal_i| (rad) over the states stamped in [t_goal + seconds, +0.2 s]."""
        _, _, positions, _ = self.window(t_goal_ns + int(seconds * 1e9), t_goal_ns + int((seconds + 0.2) * 1e9))
        return float(np.abs(positions - q).max()) if len(positions) else float("inf")

    def reset_statistics(self):
        from std_srvs.srv import Trigger
        client = self.probe.node.create_client(Trigger, "/omx_driver/reset_statistics")
        assert client.wait_for_service(timeout_sec=10.0), "no ~/reset_statistics"
        assert call_service(client, Trigger.Request(), self.probe.wait_until).success
        self.probe.node.destroy_client(client)

    def flood(self, duration=1.0, rate=100.0, topics=None, on_start=None, on_end=None):
        """Run test/helpers/flood.py: its process starts and matches first (its start-up costs a core for
        ~1 s here: not part of the flood), then `on_start()` (e.g. reset the statistics), the flood itself,
        `on_end()` once its last message is out (e.g. read the statistics) while the flood's node is still
        matched (its leaving is a graph change that costs the loop too: not part of the flood), and its exit.
        Returns its summary (messages sent per topic and kind)."""
        argv = [sys.executable, str(FLOOD), "--duration", str(duration), "--rate", str(rate), "--go-on-stdin"]
        if topics:
            argv += ["--topics", *topics]
        out = open(self.workdir / f"flood_{time.time_ns()}.log", "w+")
        proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=out, text=True,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"), start_new_session=True)
        try:
            line = proc.stdout.readline()
            assert line.startswith("flood: ready"), (line, out.seek(0) or out.read()[-2000:])
            time.sleep(0.5)                      # the flood process idle, the loop settled
            if on_start is not None:
                on_start()
            proc.stdin.write("go\n")
            proc.stdin.flush()
            summary = None
            watchdog = threading.Timer(60.0 + duration, proc.kill)   # a flood that hangs ends its readline (EOF)
            watchdog.start()
            try:
                while summary is None:
                    line = proc.stdout.readline()
                    assert line, ("the flood ended without its summary", out.seek(0) or out.read()[-2000:])
                    if line.startswith("flood: {"):
                        summary = json.loads(line[len("flood: "):])
            finally:
                watchdog.cancel()
            if on_end is not None:
                on_end()
            proc.stdin.write("done\n")
            proc.stdin.flush()
            proc.communicate(timeout=60.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            out.close()
        assert proc.returncode == 0, (proc.returncode, out.name)
        return summary

    def logs(self):
        return "\n".join(f"--- {p.argv[0]}\n{p.stderr[-3000:]}" for p in self.procs)

    def stop(self):
        """SIGINT controller then driver (and anything else started); returns [controller, driver] codes."""
        codes = {}
        for proc in reversed(self.procs):
            codes[id(proc)] = proc.stop(timeout=10)
        if getattr(self, "_state_reader", None) is not None:
            self._state_reader.close()
        self.probe.close()
        return [codes.get(id(p)) for p in (self.controller, self.driver)]


def kill(proc, sig=signal.SIGKILL):
    """Send `sig` to the process (not its group); returns the wall time (ns) just before."""
    t = time.time_ns()
    proc.popen.send_signal(sig)
    return t
