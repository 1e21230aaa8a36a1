"""`omx_controller`: node `pdgc_controller`, the control laws of DESIGN §5 on joint_states.

Each `joint_states` sample is answered by one command carrying that sample's stamp, on
`goal_current` (A = u / torque_constant) or `goal_effort` (N·m) by `command_interface` (or, with
`forward_effort` for the real arm under ros2_control, issue 13, a std_msgs/Float64MultiArray of u in N·m
in `joints` order on `command_topic`, default /effort_controller/commands: the topic of an
effort_controllers/JointGroupEffortController named effort_controller; it has no stamp), and by a
`reference` message (θd, θ̇d, commanded torque after saturation) — the newest waiting sample only
(issue 11): when several wait (the controller fell behind), the older ones are obsolete, answering
them would only delay the loop; they are counted as skipped. The law, the references and the
stability check live in `omx_control.laws`, `.references` and `.stability`; this node only
converts messages, keeps the parameters and logs (never before a sample's command is out: log lines
and the timers' work, which shares the tick's thread, run after an answer, see `runtime.DeferredWork`).

Loop timing: the rate of the answered samples (median stamp step over the last 0.2 s, from 0.5 s
after the first answer) and how many periods late the commands act (a state's effort is the torque
in force: the remembered command it equals tells which state that command answered) are measured
in the 10 Hz housekeeping; when the configured gains are unstable at that timing (omx_control.stability,
at the current pose) for two checks in a row, the controller switches to gains that are
(stability.fallback_gains: same damping ratio, lower bandwidth), logs it once, shows it in
`diagnostics`, and switches back after 1 s of timing the configured gains tolerate
(`fallback_gains: false`: warn only).

Goals: `goal` (JointState positions, rad), `goal_pose` (PoseStamped in frame `world`: position in
m, pitch from the orientation, seed 000 IK), `trajectory` (JointTrajectory). Until the first goal
the first measured position is held. Bad goals are refused with one log line; the current goal
stays. joint_states older than `stale_timeout` (or none for that long) stop the commands (logged
once); when fresh states return after more than `stale_timeout` of sample time the controller
holds the position measured then (bumpless: u = G(θ) − Kd θ̇ for pdgc) and waits for a new goal;
a sample clock that went back (a new driver in lockstep) restarts the clock epoch and holds too.
Malformed input on any topic is refused and counted at a cost that does not grow with its size
(wire limits, `runtime.subscribe_bounded`); refusals are logged at most once per second per reason.
Joints a message carries beyond the controller's `joints` (ros2_control's joint_state_broadcaster adds the
gripper's) are ignored by name: noted once (log, diagnostics `ignored_joints`), not an error.
Diagnostics (`diagnostics`, 1 Hz, status "<node>: loop"): answered / skipped / bad / stale samples,
the measured rate, the gains in use and why.
"""
from __future__ import annotations

import gc
import math
import sys
import time

from omx_control.ros import runtime  # first: covers Ctrl-C during the imports below
from omx_control.ros.runtime import declare, stamp_to_ns

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from omx_control import laws, stability
from omx_control.config import config_path
from omx_control.errors import ConfigError
from omx_control.joint_io import JointInputError, JointOrder
from omx_control.model import load_robot
from omx_control.ros.log import NodeLog
from omx_control.ros.wire import FIELDS, Sample
from omx_control.references import ReferenceSchedule
from omx_control.timing import DelayHistogram, median_step, only_match, ring_gaps

try:  # seed 001 eq. 23 bound (lead's module)
    from omx_control.model.gain_bounds import proportional_gain_bounds
except ImportError:  # pragma: no cover - older trees
    proportional_gain_bounds = None

COMMAND_INTERFACES = ("current", "effort", "forward_effort")
#: forward_effort: the command topic of ros2_controllers' effort_controllers/JointGroupEffortController named
#: effort_controller (config/ros2_control/omx_effort_controllers.yaml)
DEFAULT_COMMAND_TOPIC = "/effort_controller/commands"
ELBOWS = ("up", "down")
POSITION_LIMIT = 100.0     # rad: anything larger in joint_states is garbage, not an angle
VELOCITY_LIMIT = 1000.0    # rad/s
RATE_WINDOW = 256          # answered stamps kept to measure the sample rate
RATE_SPAN_NS = 200_000_000  # the rate: median stamp step over the last 0.2 s of samples (>= 16 steps)
RATE_SETTLE_NS = 500_000_000  # no verdict on the rate before 0.5 s of answering (start-up, resume)
RATE_CHANGE = 0.25         # a rate differing by more than this fraction from the judged one is a change
WORSE_CHECKS = 2           # housekeeping checks (0.1 s each) in a row that must see slower timing to act on it
BETTER_CHECKS = 10         # ... and faster timing before the configured gains come back
ECHO_RING = 16             # commands remembered to find which one a state's effort reports
ECHO_EVERY = 4             # match every 4th state (timing.only_match + reordering the effort: ~5 µs each)
ECHO_TOLERANCE = 1e-9      # N·m (+ the same relative): the driver's effort = k_t × (u / k_t)
ECHO_MIN = 16              # matched lags per delay measurement
MAX_DELAY_S = 0.008        # a measured delay is capped at this much time (fallback gains were verified stable at
                           # every pose up to 10 periods at 1 kHz, 8 at 500 Hz, 4.5 at 250 Hz; from ~15 ms of lag no
                           # PD gain set of their form is: the softest verified ones are then the best bet)
MAX_POSE_BYTES = 1024      # a PoseStamped is ~90 bytes + its frame_id
MAX_TRAJECTORY_BYTES = 256 * 1024  # ~1600 points of 4 joints with positions, velocities, accelerations
CONTROLLER_NAME = "pdgc_controller"
MAX_TRAJECTORY_START_OFFSET_S = 60.0  # a trajectory stamped further from the samples' time is refused
GAIN_RANGE = (1e-9, 1e6)   # descriptor range of kp, kd (> 0); validate() checks finiteness too
WALL_CLOCK_AGE_NS = 1_000_000_000   # stamps within this of the node's clock at the first sample are on its clock
START_MAX_AGE_NS = 500_000     # the first state answered is at most this old (wall-clock stamps: realtime drivers)...
START_WAIT_S = 0.5             # ... unless none is for this long after the first one arrived (then the first comes)


def controller_defaults():
    """Default parameters: the ros__parameters of config/controller.yaml (one source of truth)."""
    path = config_path("controller.yaml")
    try:
        with open(path, encoding="utf-8") as stream:
            return yaml.safe_load(stream)[CONTROLLER_NAME]["ros__parameters"]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read the controller defaults ({exc})") from None


def validate(settings, n):
    """Reason (str) why the settings dict is not usable for n joints, or None when it is."""
    if settings["control_law"] not in laws.LAWS:
        return f"control_law {settings['control_law']!r}: expected one of {', '.join(laws.LAWS)}"
    for key in ("kp", "kd"):
        gains = settings[key]
        if len(gains) != n:
            return f"{key} has {len(gains)} values: expected {n} (one per joint)"
        if not all(math.isfinite(g) and g > 0.0 for g in gains):
            return f"{key} = {list(gains)}: expected every gain finite and > 0"
    if settings["command_interface"] not in COMMAND_INTERFACES:
        return (f"command_interface {settings['command_interface']!r}: expected "
                f"{' or '.join(COMMAND_INTERFACES)}")
    if settings["elbow"] not in ELBOWS:
        return f"elbow {settings['elbow']!r}: expected up or down"
    for key in ("torque_limit", "torque_constant", "stale_timeout"):
        if not (math.isfinite(settings[key]) and settings[key] > 0.0):
            return f"{key} = {settings[key]}: expected a finite value > 0"
    if not (math.isfinite(settings["goal_duration"]) and settings["goal_duration"] >= 0.0):
        return f"goal_duration = {settings['goal_duration']}: expected >= 0 s (0 = step)"
    return None


def pitch_from_orientation(x, y, z, w, yaw):
    """End-effector pitch (rad, DESIGN §4: positive tilts the gripper down) of a quaternion, as the
    rotation of the tool x axis about the normal of the arm's plane at azimuth `yaw` (rad)."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 1e-9 or not math.isfinite(norm):
        raise ValueError("orientation quaternion has zero length or is not finite")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    tool_x = (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y))
    horizontal = tool_x[0] * math.cos(yaw) + tool_x[1] * math.sin(yaw)
    return math.atan2(-tool_x[2], horizontal)


class Controller(Node):
    """Node `pdgc_controller` (DESIGN §3–§5)."""

    NODE_NAME = CONTROLLER_NAME

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.log = NodeLog(self.get_logger())   # ~9 µs a line (rclpy's ~0.4 ms): its lines come from the loop's thread
        robot_name = declare(self, "robot", controller_defaults()["robot"],
                             "robot model: config/robots name or YAML path", read_only=True)
        try:
            self.robot = load_robot(robot_name)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"parameter 'robot' = {robot_name!r}: {exc}") from None
        defaults = controller_defaults()
        joints = declare(self, "joints", list(self.robot.joint_names),
                         "joint names, in the robot model's order", read_only=True)
        if list(joints) != list(self.robot.joint_names):
            raise ConfigError(f"parameter 'joints' = {joints}: expected the joints of robot "
                              f"{self.robot.name!r}, {list(self.robot.joint_names)}")
        self.names = list(joints)
        # joint_states / goal may carry joints this controller does not drive (ros2_control's joint_state_broadcaster
        # publishes the OM-X's gripper joints beside the arm's): picked by name, the rest ignored (issue 13)
        self.order = JointOrder(self.names, ignore_extra=True)
        self.ignored_joints: list[str] = []     # extra names seen in joint_states, each noted once
        self._extra_noted = ()                  # the JointOrder.extra tuple last noted (same object while cached)
        n = len(self.names)
        settings = {
            "control_law": declare(self, "control_law", defaults["control_law"],
                                   "control law: " + " | ".join(laws.LAWS)),
            "kp": declare(self, "kp", [float(v) for v in defaults["kp"]],
                          "proportional gains, N·m/rad, one per joint, > 0",
                          float_range=GAIN_RANGE),
            "kd": declare(self, "kd", [float(v) for v in defaults["kd"]],
                          "derivative gains, N·m·s/rad, one per joint, > 0",
                          float_range=GAIN_RANGE),
            "torque_limit": declare(self, "torque_limit", float(defaults["torque_limit"]),
                                    "|u| limit per joint, N·m", float_range=(1e-6, 1000.0)),
            "command_interface": declare(self, "command_interface", defaults["command_interface"],
                                         "current: goal_current in A | effort: goal_effort in N·m | "
                                         "forward_effort: Float64MultiArray in N·m on command_topic (ros2_control)"),
            "torque_constant": declare(self, "torque_constant", float(defaults["torque_constant"]),
                                       "k_t of the servos, N·m/A", float_range=(1e-6, 100.0)),
            "stale_timeout": declare(self, "stale_timeout", float(defaults["stale_timeout"]),
                                     "joint_states older than this stop the commands, s",
                                     float_range=(1e-4, 60.0)),
            "goal_duration": declare(self, "goal_duration", float(defaults["goal_duration"]),
                                     "0: goals are steps; > 0: 4-5-6-7 moves of this duration, s",
                                     float_range=(0.0, 3600.0)),
            "elbow": declare(self, "elbow", defaults["elbow"], "IK branch for goal_pose: up | down"),
            "fallback_gains": declare(self, "fallback_gains", bool(defaults["fallback_gains"]),
                                      "true: when the gains are unstable at the measured sample rate, switch "
                                      "to gains that are stable there until the rate is back | false: warn only"),
        }
        self.realtime_priority = declare(self, "realtime_priority", int(defaults.get("realtime_priority", 0)),
                                         "SCHED_FIFO priority of the controller's threads once it is ready (1-99, "
                                         "needs CAP_SYS_NICE), 0 = normal scheduling", int_range=(0, 99),
                                         read_only=True)
        self.time_slice = declare(self, "time_slice", float(defaults.get("time_slice", runtime.TIME_SLICE_S)),
                                  runtime.TIME_SLICE_DOC, float_range=(0.0, 0.1), read_only=True)
        reason = validate(settings, n)
        if reason:
            raise ConfigError(reason)
        self.gain_bound = (np.asarray(proportional_gain_bounds(self.robot))
                           if proportional_gain_bounds is not None else None)
        self.schedule = ReferenceSchedule(self.robot.lower, self.robot.upper, self.names)
        # the smallest inertia each joint drives over the joint limits: what fallback gains are sized for
        self.inertia_min = stability.workspace_inertia_bounds(self.robot)[0]
        self._fallback = None          # (rate Hz, spectral radius) while fallback gains are in use
        self.fallback_switches = 0
        self.command_topic = declare(self, "command_topic", str(defaults.get("command_topic", DEFAULT_COMMAND_TOPIC)),
                                     "forward_effort: the std_msgs/Float64MultiArray topic of the ros2_control "
                                     "effort group controller (N·m, in `joints` order)", read_only=True)
        self.pub_forward = None        # created when command_interface is forward_effort (_apply)
        self._apply(settings)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.warnings = runtime.ThrottledWarnings(self, period=1.0)
        self.bad_states = 0
        self.stale_samples = 0
        self.startup_skipped = 0       # states passed over at start-up for being older than START_MAX_AGE_NS
        self._first_arrival = None     # time.monotonic() of the first valid sample
        self._first_in_ns = None       # time.monotonic_ns() when the first answered state was read (start-up)
        self.first_answer = None       # (ms from reading the first answered state to its command and reference
                                       # published, that state's age when read, ms)
        self._epoch_ns = None          # stamp of the first sample: t = 0 of the references
        self._t_last = 0.0             # s since epoch, last answered sample
        self._q_last = None
        self._last_arrival = None      # time.monotonic() of the last valid sample
        self._stale = False
        self._stale_since = 0.0
        self._goal_while_stale = False
        self._stamp_check = True       # stamps comparable with our clock (decided at sample 1)
        self._pending_goal = None      # goal received before the first sample
        # the timers' work (housekeeping 10 Hz, ~0.03-0.05 ms; diagnostics 1 Hz, ~0.4-0.5 ms here) shares the tick's
        # thread: while states are answered it runs right after the next answer (runtime.DeferredWork)
        self.deferred = runtime.DeferredWork(self._answering)
        self._events = []              # log lines recorded in the tick, written by the timer
        self._clock = self.get_clock()
        self.ages = DelayHistogram()        # age of the answered states (now − stamp), since diagnostics
        self._stamps = np.zeros(RATE_WINDOW, dtype=np.int64)
        self._stamp_count = 0
        self._gaps_counted_at = 0
        self.sample_gaps = 0
        self._answering_since_ns = None  # stamp of the first answer after start-up or a resume
        self._judged = None            # (rate Hz, delay periods) of the last stability verdict
        self._candidate, self._candidate_checks = None, 0   # changed timing, and how many checks saw it
        self._rate_measured = None
        self._delay_measured = None
        self._stable_verdict = None
        # the command each state's effort reports (the current in force over the period before it): its lag
        self._u_ring = np.full((ECHO_RING, len(self.names)), np.inf)
        self._u_stamps = np.zeros(ECHO_RING, dtype=np.int64)
        self.lags_recent = DelayHistogram()  # state stamp − stamp of the state its command answered

        # the 1-4 kHz topics as CDR bytes (runtime.JointStatePublisher / subscribe_joint_states)
        self.pub_current = runtime.JointStatePublisher(self, "goal_current", self.names, ("effort",),
                                                       runtime.COMMAND_QOS)
        self.pub_effort = runtime.JointStatePublisher(self, "goal_effort", self.names, ("effort",),
                                                      runtime.COMMAND_QOS)
        self.pub_reference = runtime.JointStatePublisher(self, "reference", self.names, FIELDS,
                                                         runtime.COMMAND_QOS)
        self._state_buf = np.zeros((3, len(self.names)))      # on_state_bytes: position, velocity, effort
        self._state_stamp = np.zeros(2, dtype=np.int64)
        self._state_limits = np.array([POSITION_LIMIT, VELOCITY_LIMIT, -1.0])   # effort: not checked (the match)
        self.states = runtime.subscribe_joint_states(self, "joint_states", self.on_joint_states,
                                                     runtime.NEWEST_QOS, self.names, newest_only=True,
                                                     fast=self.on_state_bytes)
        # GOAL_QOS (reliable, volatile) matches volatile publishers (ros2 topic pub, user code)
        # as well as latched ones (omx_goal); read as bytes, size-checked before they are parsed
        runtime.subscribe_joint_states(self, "goal", self.on_goal, runtime.GOAL_QOS, self.names, ("position",))
        for msg_type, topic, callback, max_bytes, max_joints in (
                (PoseStamped, "goal_pose", self.on_goal_pose, MAX_POSE_BYTES, None),
                (JointTrajectory, "trajectory", self.on_trajectory, MAX_TRAJECTORY_BYTES, runtime.MAX_JOINTS)):
            runtime.subscribe_bounded(self, msg_type, topic, callback, runtime.GOAL_QOS, max_bytes,
                                      lambda reason, topic=topic: self._refuse(topic, reason), max_joints)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(0.1, lambda: self.deferred.request(self.housekeeping), clock=steady)
        self.create_timer(1.0, lambda: self.deferred.request(self.publish_diagnostics), clock=steady)
        self._warm_up()
        # after the start-up (imports, kernels, warm-up) at normal scheduling: the executor and DDS threads from here,
        # in force when "ready" is logged
        self.priority_status = runtime.set_scheduling(self.realtime_priority, self.time_slice)
        if "refused" in self.priority_status:
            self.log.warning(f"realtime_priority {self.priority_status}")
        self.log.info(
            f"ready: law {self.law_name}, robot {self.robot.name}, output {self.interface} on {self.output_topic()}, "
            f"kp {self.kp.tolist()}, kd {self.kd.tolist()}")
        # everything alive now (model, rclpy, numpy) is never scanned again by the cyclic GC, so a
        # collection triggered by the tick's allocations stays short (bench: p99 of the callback)
        gc.collect()
        gc.freeze()

    # ------------------------------------------------------------------ parameters
    def _apply(self, settings):
        previous = getattr(self, "_settings", {})
        same_gains = all(previous.get(key) == settings[key] for key in ("control_law", "kp", "kd"))
        self.law_name = settings["control_law"]
        self.law = laws.LAWS[self.law_name]
        self.set_point_law = (laws.SetPointLaw(self.law_name, self.robot, float(settings["torque_limit"]))
                              if self.law_name in laws.SET_POINT_LAWS else None)
        self.kp_configured = np.array(settings["kp"], dtype=float)
        self.kd_configured = np.array(settings["kd"], dtype=float)
        if not (same_gains and self._fallback is not None and settings["fallback_gains"]):
            self.kp, self.kd = self.kp_configured, self.kd_configured
            self._fallback = None      # new gains (or fallback off): judged again at the measured rate
        self.torque_limit = float(settings["torque_limit"])
        self.interface = settings["command_interface"]
        if self.interface == "forward_effort" and self.pub_forward is None:
            self.pub_forward = runtime.Float64ArrayPublisher(self, self.command_topic, len(self.names),
                                                             runtime.COMMAND_QOS)
        self.torque_constant = float(settings["torque_constant"])
        self.stale_timeout = float(settings["stale_timeout"])
        self.stale_timeout_ns = int(self.stale_timeout * 1e9)
        self.schedule.goal_duration = float(settings["goal_duration"])
        self.elbow = settings["elbow"]
        self.use_fallback = bool(settings["fallback_gains"])
        self._settings = dict(settings)
        self._check_pending = True
        self._warn_gain_bound()

    def _on_set_parameters(self, parameters):
        settings = dict(self._settings)
        for p in parameters:
            if p.name in settings:
                settings[p.name] = list(p.value) if p.name in ("kp", "kd") else p.value
        reason = validate(settings, len(self.names))
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        self._apply(settings)
        return SetParametersResult(successful=True)

    def _warn_gain_bound(self):
        """Seed 001 eq. 23 for pd_desired_gravity: accepted, but warned, when Kp_i <= bound_i."""
        if self.law_name != "pd_desired_gravity" or self.gain_bound is None:
            return
        low = [i for i in range(len(self.names)) if self.kp[i] <= self.gain_bound[i]]
        if low:
            detail = ", ".join(f"{self.names[i]} kp {self.kp[i]:g} <= {self.gain_bound[i]:.4f}"
                               for i in low)
            self.log.warning(
                f"pd_desired_gravity gains below the seed 001 eq. 23 bound Kp_i > Σ_j max|∂g_i/∂q_j| "
                f"({detail} N·m/rad): the equilibrium may not be unique or at the goal")

    # ------------------------------------------------------------------ the tick
    def on_joint_states(self, sample):
        """Answer one sample (runtime.Sample of a joint_states message): law -> saturation -> command +
        reference with the sample's stamp. True when the sample was used (answered, or judged stale),
        False for bad input (the subscription then offers the next older waiting sample, if any)."""
        if sample.name is None:
            self.bad_states += 1
            self.warnings.note("bad joint_states skipped (unreadable bytes)", sample.frame_id)
            return False
        try:
            q = self.order.order(sample.name, sample.position, field="position", limit=POSITION_LIMIT)
            dq = self.order.order(sample.name, sample.velocity, field="velocity", limit=VELOCITY_LIMIT)
        except JointInputError as err:
            self.bad_states += 1
            self.warnings.note(f"bad joint_states skipped ({err.reason})", str(err))
            return False
        extra = self.order.extra
        if extra and extra is not self._extra_noted:   # JointOrder hands back its cached tuple: one check a tick
            self._note_extra(extra)
        return self._answer(sample.sec, sample.nanosec, q, dq, sample)

    def on_state_bytes(self, data):
        """The tick's fast path (the joint_states subscription's `fast`): a state in the layout of the driver's
        (these joints in this order, all three fields, frame_id "") with every position and velocity within
        POSITION_LIMIT / VELOCITY_LIMIT is read in one compiled call (`JointStateWire.read_into`: 4.5 % of the
        callback in a profile here, where decoding it and ordering and checking both fields took ~24 %) and
        answered as `on_joint_states` would answer it; anything else (None) goes to `on_joint_states`, which says
        what is wrong with it."""
        wire, buf, stamp = self.states.wire, self._state_buf, self._state_stamp
        if wire is None or not wire.read_into(data, self._state_limits, buf, stamp):
            return None
        return self._answer(int(stamp[0]), int(stamp[1]), buf[0].copy(), buf[1].copy(), buf[2])

    def _answer(self, sec, nanosec, q, dq, effort):
        """Answer one valid state (stamp sec, nanosec; q rad, dq rad/s (n,) in the controller's order; effort: the
        state's effort (n,), or its Sample to order it from, read only for the delay match)."""
        stamp_ns = sec * 1_000_000_000 + nanosec
        age_ns = self._now_ns() - stamp_ns
        if not self._fresh(q, stamp_ns, age_ns):
            return True
        if self._stamp_count % ECHO_EVERY == 0 and self._stamp_count:
            self._match_effort(effort, stamp_ns)
        t = (stamp_ns - self._epoch_ns) * 1e-9
        qd, dqd, ddqd = self.schedule.sample(t)
        u = self._torque(q, dq, qd, dqd, ddqd)
        publisher, data = self._command(sec, nanosec, u)
        publisher.publish(data)
        self.pub_reference.publish(sec, nanosec, qd, dqd, u)
        self._t_last, self._q_last = t, q
        self._record(stamp_ns, age_ns, u)
        if self.deferred.pending:
            self.deferred.run()
        return True

    def _answering(self):
        """Are states being answered (a valid one within runtime.DEFER_MAX_S, not stale)? Then the timers' work
        waits for the next answer."""
        return (self._epoch_ns is not None and not self._stale and self._last_arrival is not None
                and time.monotonic() - self._last_arrival <= runtime.DEFER_MAX_S)

    def output_topic(self):
        """The resolved topic the commands go to under the current command_interface."""
        if self.interface == "forward_effort":
            return self.pub_forward.topic_name
        return (self.pub_current if self.interface == "current" else self.pub_effort).publisher.topic_name

    def _record(self, stamp_ns, age_ns, u):
        """Bookkeeping of an answered sample: its stamp (the rate), its age (diagnostics), the command
        (which one a later state's effort reports: the delay)."""
        count = self._stamp_count
        if not count:                     # the first answer: how long it took here, how old its state was
            self.first_answer = ((time.monotonic_ns() - self._first_in_ns) * 1e-6, age_ns * 1e-6)
        self._stamps[count % RATE_WINDOW] = stamp_ns
        self._u_ring[count % ECHO_RING] = u
        self._u_stamps[count % ECHO_RING] = stamp_ns
        self._stamp_count = count + 1
        if self._stamp_check:
            self.ages.add(age_ns)

    def _match_effort(self, effort, stamp_ns):
        """How late do our commands act? A state's effort is the torque in force over the period before it
        (the driver: k_t × present current): the remembered command it equals tells which state that command
        answered, so lag = this stamp − that stamp (one period when a command acts at once). Only exact
        matches count (the simulated ideal servo); quantised, lagging or measured currents give none, and the
        delay stays unknown (judged as none). effort: (n,) in the controller's order, or a Sample to order it from."""
        if not isinstance(effort, np.ndarray):
            try:
                effort = self.order.order_optional(effort.name, effort.effort, field="effort")
            except JointInputError:
                return
        if effort is None:
            return
        match = only_match(self._u_ring, effort, ECHO_TOLERANCE)
        if match >= 0:                    # none, or several: equal commands (saturated, at rest), the lag is unknown
            self.lags_recent.add(stamp_ns - int(self._u_stamps[match]))

    def _warm_up(self):
        """Run the tick's computations once (every law's kernels, saturation, the wire encoders) so that the
        first state is answered within a period, not after first-call costs of several ms."""
        n = len(self.names)
        q, zero = np.clip(np.zeros(n), self.robot.lower, self.robot.upper), np.zeros(n)
        self.order.order(self.names, q, field="position", limit=POSITION_LIMIT)
        for law in laws.LAWS.values():
            u = laws.saturate(law(self.robot, q, zero, q, zero, zero, self.kp, self.kd), self.torque_limit)
        for name in laws.SET_POINT_LAWS:                     # the compiled path: loaded from numba's cache here
            u = laws.SetPointLaw(name, self.robot, self.torque_limit)(q, zero, q, self.kp, self.kd)
        for publisher, values in ((self.pub_current, (u,)), (self.pub_effort, (u,)),
                                  (self.pub_reference, (q, zero, u))):
            publisher.serialize(0, 0, *values)
        if self.pub_forward is not None:
            self.pub_forward.serialize(u)
        self._u_ring[0] = u
        self._match_effort(Sample(0, 0, "", self.names, q, zero, u), 0)   # (its lag is not kept)
        self._match_effort(u.copy(), 0)
        if self.states.wire is not None:                  # the fast path's reader (loaded from numba's cache here)
            data = self.states.wire.encode(0, 0, q, zero, zero)
            self.states.wire.read_into(data, self._state_limits, self._state_buf, self._state_stamp)
        self.lags_recent.reset()
        # the sample-step kernels of the housekeeping (loaded from numba's cache here)
        ring_gaps(self._stamps, RATE_WINDOW, 1)
        median_step(self._stamps, RATE_WINDOW, 0, RATE_SPAN_NS, 16)
        # the first verdict on the rate (scipy's expm and eig, first calls ~10 ms) is paid here, not in the loop
        stability.check_sample_rate(self.robot, q, self.kp, self.kd, 1000.0, law=self.law_name, delay=1.5)
        self._u_ring[0] = np.inf

    def _rehearse(self, q):
        """A state passed over at start-up (`_obsolete_at_start`): the first answer's work on it — the law holding q,
        the saturation, the command's bytes — with nothing published and nothing kept, so that the answer a period
        or two later finds that code and data in the CPU caches again (`_warm_up` ran them, but the wait for the
        driver since evicted them). Measured (2026-12-25, 16 + 16 start-ups a run, alternating, the driver's
        first_answer_latency), first command within one period with / without it: idle 9 / 9 and 11 / 6 of 16;
        beside one CPU-bound process 14 / 8 and 14 / 9; beside two 11 / 9."""
        zero = np.zeros_like(q)
        self._command(0, 0, self._torque(q, zero, q, zero, zero))

    def _torque(self, q, dq, qd, dqd, ddqd):
        """The active law's torque (N·m, (n,)), saturated at torque_limit: the compiled set-point law when it handles
        the reference (laws.SetPointLaw, the tuner's), else the numpy law."""
        if self.set_point_law is not None and self.set_point_law.handles(dqd):
            return self.set_point_law(q, dq, qd, self.kp, self.kd)
        return laws.saturate(self.law(self.robot, q, dq, qd, dqd, ddqd, self.kp, self.kd), self.torque_limit)

    def _command(self, sec, nanosec, u):
        """The command for torque u (N·m) under command_interface, stamped (sec, nanosec): (rclpy publisher, what it
        publishes) — goal_current in A (u / torque_constant), goal_effort in N·m, or the forward_effort array."""
        if self.interface == "current":
            return self.pub_current.publisher, self.pub_current.serialize(sec, nanosec, u / self.torque_constant)
        if self.interface == "effort":
            return self.pub_effort.publisher, self.pub_effort.serialize(sec, nanosec, u)
        return self.pub_forward.publisher, self.pub_forward.serialize(u)

    def _fresh(self, q, stamp_ns, age_ns):
        """Bookkeeping of one valid sample: False if it is stale (not to be answered). The first
        sample (at start-up the first fresh one: `_obsolete_at_start`) starts the clock and the hold.
        The first fresh one after stale ones holds its own position (bumpless resume: the arm ran
        without our commands for more than stale_timeout of sample time) unless a goal came meanwhile
        or the sample clock hardly advanced (a stalled lockstep driver: nothing moved); a clock that
        went back (a new lockstep driver) starts a new epoch and holds. Log lines go to the timer."""
        self._last_arrival = time.monotonic()
        if self._epoch_ns is None:
            if self._obsolete_at_start(age_ns):
                self._rehearse(q)
                return False                         # not answered (the subscription offers no older one)
            self._start(q, stamp_ns)
            return True
        if self._stamp_check and age_ns > self.stale_timeout_ns:
            self.stale_samples += 1
            if not self._stale:
                self._stale, self._stale_since = True, self._last_arrival
                self._events.append(("warn", f"joint_states stamped more than {self.stale_timeout:g}"
                                             " s ago: commanding stopped"))
            return False
        if self._stale:
            self._resume(q, stamp_ns)
        return True

    def _resume(self, q, stamp_ns):
        """The first fresh sample after stale ones (see `_fresh`)."""
        self._stale = False
        t = (stamp_ns - self._epoch_ns) * 1e-9
        if t < self._t_last:
            self._epoch_ns, t = stamp_ns, 0.0
            self.schedule.hold(q, 0.0)
            what = "the sample clock went back (a new driver?): holding the measured position"
        elif self._goal_while_stale:
            what = "tracking the goal received meanwhile"
        elif t - self._t_last <= self.stale_timeout:
            # the sample clock barely moved (e.g. a lockstep driver that stalled): the arm has
            # not run uncontrolled, so the goal stays
            what = f"sample time advanced only {t - self._t_last:.3f} s: keeping the goal"
        else:
            self.schedule.hold(q, t)
            what = "holding the measured position until a new goal"
        self._goal_while_stale = False
        self._answering_since_ns = stamp_ns   # the rate is judged afresh
        self._events.append(("info", "fresh joint_states again after "
                                     f"{self._last_arrival - self._stale_since:.3f} s: {what}"))

    def _now_ns(self):
        """The node's clock (ns): system time unless ROS time (use_sim_time + /clock) is active; time.time_ns()
        is the same value for ~0.05 µs instead of ~2 µs for Clock.now() (the stale check runs every tick)."""
        clock = self._clock
        return clock.now().nanoseconds if clock.ros_time_is_active else time.time_ns()

    def _obsolete_at_start(self, age_ns):
        """Start-up: is this first valid state too old to be the first one answered? A new reader gets its first
        states from the middleware late: measured here, the first ones 0.4-1.3 ms after their stamp (in some
        start-ups ~190-340 ms, in a burst), then 0.15-0.3 ms a few states later, when the receive path has warmed
        up. Answering one of those first is a command for an obsolete state: it put the first command 0.9-5 ms
        after its state's sample time at the driver (bench_loop_stress start-ups). So with wall-clock stamps
        (|age| < WALL_CLOCK_AGE_NS) the first answer waits for a state at most START_MAX_AGE_NS = 0.5 ms old (half
        a period at 1 kHz: one that came with the usual delivery delay), for at most START_WAIT_S; stamps on
        another clock (a lockstep driver's sample time) are not judged."""
        if abs(age_ns) >= WALL_CLOCK_AGE_NS or age_ns <= START_MAX_AGE_NS:
            return False
        if self._first_arrival is None:
            self._first_arrival = self._last_arrival
        if self._last_arrival - self._first_arrival > START_WAIT_S:
            return False
        self.startup_skipped += 1
        return True

    def _start(self, q, stamp_ns):
        """First sample: clock epoch, hold the measured position (or apply an early goal)."""
        self._first_in_ns = time.monotonic_ns()
        self._epoch_ns = self._answering_since_ns = stamp_ns
        age = self._now_ns() - stamp_ns
        if self.startup_skipped:
            self._events.append(("info", f"first answer to a joint_states {age * 1e-6:.3f} ms old: "
                                         f"{self.startup_skipped} older one(s) passed over at start-up"))
        self._stamp_check = abs(age) < WALL_CLOCK_AGE_NS
        self.schedule.hold(q, 0.0)
        if self._pending_goal is not None:
            (apply, what), self._pending_goal = self._pending_goal, None
            try:
                apply(0.0)
            except ValueError as exc:
                self._events.append(("warn", f"{what} refused: {exc}; holding the first position"))

    # ------------------------------------------------------------------ goals
    def _now(self):
        return self._t_last

    def _set_goal(self, apply, what, topic):
        """Run apply(t) now, or at the first sample if none came yet; log a refusal (one line)."""
        if self._epoch_ns is None:
            self._pending_goal = (apply, what)
            self.log.info(f"{what} received before any joint_states: applied at the first")
            return
        try:
            apply(self._now())
        except ValueError as exc:
            self._refuse(topic, f"{exc} ({what})")
            return
        self._goal_while_stale = self._stale
        self.log.info(f"{what} accepted")

    def _refuse(self, topic, reason):
        """A refused goal / goal_pose / trajectory message: logged at once, at most once a second per topic
        (a flood of bad goals costs a dict update each)."""
        self.warnings.log_now(f"{topic} refused", f"{reason}; keeping the current goal")

    def on_goal(self, sample):
        """A `goal` JointState (runtime.Sample: read as bytes like joint_states, within the wire limits)."""
        try:
            if sample.name is None:
                raise ValueError(f"unreadable bytes ({sample.frame_id})")
            for field in ("velocity", "effort"):      # JointState: every field empty or one value per name
                size = len(getattr(sample, field))
                if size not in (0, len(sample.name)):
                    raise ValueError(f"{field}: {size} values for {len(sample.name)} names")
            q_goal = self.order.order(sample.name, sample.position, field="position",
                                      limit=POSITION_LIMIT)
            self.schedule.check_limits(q_goal, "goal")
        except ValueError as exc:
            self._refuse("goal", exc)
            return
        self._set_goal(lambda t: self.schedule.goal(q_goal, t),
                       "goal " + np.array2string(q_goal, precision=4), "goal")

    def on_goal_pose(self, msg):
        p, o = msg.pose.position, msg.pose.orientation
        try:
            if msg.header.frame_id not in ("", "world"):
                raise ValueError(f"frame {msg.header.frame_id!r}: expected 'world'")
            position = np.array([p.x, p.y, p.z])
            if not np.all(np.isfinite(position)):
                raise ValueError("position is not finite")
            yaw = math.atan2(p.y, p.x) if math.hypot(p.x, p.y) > 1e-9 else 0.0
            pitch = pitch_from_orientation(o.x, o.y, o.z, o.w, yaw)
            q_goal = np.asarray(self.robot.ik(position, pitch, elbow=self.elbow), dtype=float)
        except ValueError as exc:
            self._refuse("goal_pose", exc)
            return
        self._set_goal(lambda t: self.schedule.goal(q_goal, t),
                       f"goal_pose ({p.x:.4f}, {p.y:.4f}, {p.z:.4f}) m pitch {pitch:.4f} rad -> q "
                       + np.array2string(q_goal, precision=4), "goal_pose")

    def on_trajectory(self, msg):
        try:
            points = msg.points
            if not points:
                raise ValueError("trajectory has no points")
            order = JointOrder(self.names, ignore_extra=True)
            positions = [order.order(msg.joint_names, pt.positions, field="positions",
                                     limit=POSITION_LIMIT) for pt in points]

            def optional(field):
                present = [len(getattr(pt, field)) > 0 for pt in points]
                if not any(present):
                    return None
                if not all(present):
                    raise ValueError(f"trajectory {field} given for some points only")
                return [order.order(msg.joint_names, getattr(pt, field), field=field)
                        for pt in points]

            velocities, accelerations = optional("velocities"), optional("accelerations")
            times = [pt.time_from_start.sec + 1e-9 * pt.time_from_start.nanosec for pt in points]
            stamp_ns = stamp_to_ns(msg.header.stamp)
        except ValueError as exc:
            self._refuse("trajectory", exc)
            return

        def apply(t_now):
            start = t_now if stamp_ns == 0 or self._epoch_ns is None else \
                (stamp_ns - self._epoch_ns) * 1e-9
            if abs(start - t_now) > MAX_TRAJECTORY_START_OFFSET_S:
                raise ValueError(f"header.stamp is {start - t_now:+.3f} s from the joint_states "
                                 "time (another clock?); stamp 0 starts the trajectory on arrival")
            self.schedule.trajectory(times, positions, velocities, accelerations, start, t_now)

        self._set_goal(apply, f"trajectory of {len(points)} points", "trajectory")

    # ------------------------------------------------------------------ housekeeping (not the tick)
    def _note_extra(self, extra):
        """Joints in joint_states that this controller does not drive: each name noted once (diagnostics, one log
        line from housekeeping), not an error. Called by the tick only when `extra` is another tuple than the last
        one noted (JointOrder keeps one per name list), so a steady stream of the same names costs nothing here."""
        self._extra_noted = extra
        new = [name for name in extra if name not in self.ignored_joints]
        if new:
            self.ignored_joints.extend(new)
            self._events.append(("info", f"joint_states also carry {new}: not driven here, ignored"))

    def housekeeping(self):
        """Slow steady timer: stale detection, deferred log lines, sample-rate stability check."""
        events, self._events = self._events, []
        for level, text in events:
            if level == "warn":
                self.log.warning(text)
            else:
                self.log.info(text)
        now = time.monotonic()
        if (self._last_arrival is not None and not self._stale
                and now - self._last_arrival > self.stale_timeout):
            self._stale, self._stale_since = True, self._last_arrival
            self.log.warning(f"no joint_states for {now - self._last_arrival:.3f} s "
                             f"(stale_timeout {self.stale_timeout:g} s): commanding stopped")
        self._count_gaps()
        self._judge_rate()

    def _count_gaps(self):
        """Samples between consecutive answered ones that went unanswered (housekeeping): passed over for a
        newer one, lost or replaced in the reader's best-effort keep-last queue (NEWEST_QOS), or never published (a driver's
        missed period). The sample period is the smallest stamp step among the last RATE_WINDOW answers."""
        count = min(self._stamp_count, RATE_WINDOW)
        new = min(self._stamp_count - self._gaps_counted_at, count - 1)
        self._gaps_counted_at = self._stamp_count
        if new > 0:
            self.sample_gaps += ring_gaps(self._stamps, self._stamp_count, new)

    def _judge_rate(self):
        """Stability of the gains at the loop's measured timing (housekeeping, 10 Hz): the answered rate and
        how many periods late the commands act (`measured_delay`). Judged at the first steady measurement,
        after a gain / law change, and when the timing changed (rate by more than RATE_CHANGE, or the delay
        in whole periods) in WORSE_CHECKS checks in a row for slower timing, BETTER_CHECKS for faster: a
        steady window, not a burst. Unstable -> fallback gains (logged once); stable again -> the configured
        gains (logged once)."""
        rate = self._rate_measured = self.measured_rate()
        delay = self._delay_measured = self.measured_delay(rate)
        if rate is None or self._q_last is None:
            return
        timing = (rate, 0 if delay is None else delay)
        if not self._check_pending:
            judged_rate, judged_delay = self._judged
            slower = rate < (1.0 - RATE_CHANGE) * judged_rate or timing[1] > judged_delay
            faster = rate > (1.0 + RATE_CHANGE) * judged_rate or timing[1] < judged_delay
            if not (slower or faster):
                self._candidate, self._candidate_checks = None, 0
                return
            self._candidate_checks = self._candidate_checks + 1 if self._candidate == (slower, faster) else 1
            self._candidate = (slower, faster)
            if self._candidate_checks < (WORSE_CHECKS if slower else BETTER_CHECKS):
                return
        self._candidate, self._candidate_checks = None, 0
        pending, self._check_pending = self._check_pending, False
        self._judged = timing
        self._verdict(rate, timing[1], pending)

    def _verdict(self, rate, delay, pending):
        """Check the configured gains at (rate, delay) at the current pose and act on the result."""
        check = stability.check_sample_rate(self.robot, self._q_last, self.kp_configured, self.kd_configured,
                                            rate, law=self.law_name, delay=delay)
        text = check.message(self.names) + f" (at pose {np.round(self._q_last, 3).tolist()} rad)"
        flipped = check.stable != self._stable_verdict
        self._stable_verdict = check.stable
        if check.stable:
            if self._fallback is not None:
                self.kp, self.kd, self._fallback = self.kp_configured, self.kd_configured, None
                self.log.info(f"{text}: back to the configured gains")
            elif pending or flipped:
                self.log.info(text)
            return
        if not self.use_fallback:
            if pending or flipped:
                self.log.warning(text + ": the arm will oscillate; raise the driver rate or lower kd "
                                        "(fallback_gains is off)")
            return
        kp, kd = stability.fallback_gains(self.kp_configured, self.kd_configured, rate, self.inertia_min,
                                          delay=delay)
        fallback = stability.check_sample_rate(self.robot, self._q_last, kp, kd, rate, law=self.law_name,
                                               delay=delay)
        self.kp, self.kd = kp, kd
        self._fallback = (rate, delay, fallback.spectral_radius)
        self.fallback_switches += 1
        self.log.warning(
            f"{text}: switched to fallback gains kp {np.round(kp, 4).tolist()}, kd {np.round(kd, 4).tolist()} "
            f"(same damping ratio, lower bandwidth; spectral radius {fallback.spectral_radius:.4f} here) until "
            "the loop's timing allows the configured gains")

    def measured_delay(self, rate):
        """Whole periods (at `rate`) the commands act late: the 90th percentile of the lags `_match_effort`
        found since the last measurement (at least ECHO_MIN of them: ~0.1 s at 1 kHz), minus the one period a
        command takes at best; the previous measurement until there are enough; None when no state's effort
        ever matched a command (a driver whose effort is not the commanded torque: judged as no delay)."""
        lags = self.lags_recent
        if rate is None or lags.count < ECHO_MIN:
            return self._delay_measured
        (p90,) = lags.percentiles_s(90)
        lags.reset()
        # at least one period: at ros2_control's 100 Hz a command waits a period for the next update (issue 13)
        return min(max(1, int(MAX_DELAY_S * rate)), max(0, int(round(p90 * rate)) - 1))

    def measured_rate(self):
        """Rate (Hz) of the answered samples: the median stamp step over the last RATE_SPAN_NS of sample time
        (at least 16 steps), None until 0.5 s after the first answer (or a resume)."""
        count = min(self._stamp_count, RATE_WINDOW)
        if count < 17:
            return None
        newest = int(self._stamps[(self._stamp_count - 1) % RATE_WINDOW])
        if newest - self._answering_since_ns < RATE_SETTLE_NS:
            return None
        step = median_step(self._stamps, count, newest, RATE_SPAN_NS, 16)
        return 1e9 / step if step > 0.0 else None

    # ------------------------------------------------------------------ diagnostics (1 Hz)
    def publish_diagnostics(self):
        """`diagnostics`: the loop's status "<node>: loop" — what was answered, skipped, refused, and the gains
        in use with the reason."""
        status = DiagnosticStatus(name=f"{self.get_name()}: loop", hardware_id=self.robot.name)
        rate = self._rate_measured
        if self._stale:
            status.level, status.message = DiagnosticStatus.WARN, "stale joint_states: commanding stopped"
        elif self._fallback is not None:
            status.level = DiagnosticStatus.WARN
            status.message = (f"fallback gains: configured gains unstable at the answered rate "
                              f"{self._fallback[0]:.0f} Hz with commands {self._fallback[1]} periods late")
        elif self._epoch_ns is None:
            status.level, status.message = DiagnosticStatus.OK, "waiting for joint_states"
        else:
            status.level, status.message = DiagnosticStatus.OK, "configured gains"
        values = {
            "answered_states": self.answered_count, "skipped_states": self.states.skipped,
            "unanswered_samples": self.sample_gaps,
            "bad_states": self.bad_states, "ignored_joints": self.ignored_joints,
            "stale_states": self.stale_samples, "stale": self._stale, "startup_skipped_states": self.startup_skipped,
            **dict(zip(("first_answer_ms", "first_answer_state_age_ms"),
                       ("none yet",) * 2 if self.first_answer is None else
                       (f"{value:.3f}" for value in self.first_answer))),
            "answered_rate_hz": "unknown" if rate is None else f"{rate:.1f}",
            "command_delay_periods": "unknown" if self._delay_measured is None else self._delay_measured,
            **{f"state_age_{name}_ms": f"{1e3 * value:.3f}" for name, value in
               zip(("p50", "p90", "p99"), self.ages.percentiles_s(50, 90, 99))},
            "state_age_max_ms": f"{self.ages.max_ns * 1e-6:.3f}",
            "gains": "configured" if self._fallback is None else "fallback", "fallback_switches":
            self.fallback_switches, "kp": np.round(self.kp, 6).tolist(), "kd": np.round(self.kd, 6).tolist(),
            "control_law": self.law_name, "command_interface": self.interface,
            "command_topic": self.output_topic(), "realtime_priority": self.priority_status,
            "dds_transport": runtime.DDS_TRANSPORT, "allocator": runtime.allocator_status(),
        }
        values.update(sorted(self.warnings.totals.items()))      # refusals and bad input, by reason
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self.ages.reset()
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._clock.now().to_msg()
        self.diagnostics_pub.publish(array)

    @property
    def answered_count(self):
        return self._stamp_count


def main(args=None):
    sys.exit(runtime.run_node(Controller, args))


if __name__ == "__main__":
    main()
