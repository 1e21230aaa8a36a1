"""`omx_controller`: node `pdgc_controller`, the control laws of DESIGN §5 on joint_states.

Every `joint_states` sample is answered by one command carrying that sample's stamp, on
`goal_current` (A = u / torque_constant) or `goal_effort` (N·m) by `command_interface`, and by a
`reference` message (θd, θ̇d, commanded torque after saturation). The law, the references and
the stability check live in `omx_control.laws`, `.references` and `.stability`; this node only
converts messages, keeps the parameters and logs (never from inside the per-sample callback).

Goals: `goal` (JointState positions, rad), `goal_pose` (PoseStamped in frame `world`: position in
m, pitch from the orientation, seed 000 IK), `trajectory` (JointTrajectory). Until the first goal
the first measured position is held. Bad goals are refused with one log line; the current goal
stays. joint_states older than `stale_timeout` (or none for that long) stop the commands (logged
once); when fresh states return after more than `stale_timeout` of sample time the controller
holds the position measured then (bumpless: u = G(θ) − Kd θ̇ for pdgc) and waits for a new goal.
"""
from __future__ import annotations

import gc
import math
import sys
import time

from omx_control.nodes import runtime  # first: covers Ctrl-C during the imports below
from omx_control.nodes.runtime import declare, stamp_to_ns

import numpy as np
import yaml
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from omx_control import laws, stability
from omx_control.config import config_path
from omx_control.errors import ConfigError
from omx_control.joint_io import JointInputError, JointOrder
from omx_control.model import load_robot
from omx_control.nodes.wire import FIELDS
from omx_control.references import ReferenceSchedule

try:  # seed 001 eq. 23 bound (lead's module)
    from omx_control.model.gain_bounds import proportional_gain_bounds
except ImportError:  # pragma: no cover - older trees
    proportional_gain_bounds = None

COMMAND_INTERFACES = ("current", "effort")
ELBOWS = ("up", "down")
POSITION_LIMIT = 100.0     # rad: anything larger in joint_states is garbage, not an angle
VELOCITY_LIMIT = 1000.0    # rad/s
RATE_WINDOW = 64           # stamps kept to measure the sample rate
CONTROLLER_NAME = "pdgc_controller"
MAX_TRAJECTORY_START_OFFSET_S = 60.0  # a trajectory stamped further from the samples' time is refused
GAIN_RANGE = (1e-9, 1e6)   # descriptor range of kp, kd (> 0); validate() checks finiteness too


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
        self.order = JointOrder(self.names)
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
                                         "current: goal_current in A | effort: goal_effort in N·m"),
            "torque_constant": declare(self, "torque_constant", float(defaults["torque_constant"]),
                                       "k_t of the servos, N·m/A", float_range=(1e-6, 100.0)),
            "stale_timeout": declare(self, "stale_timeout", float(defaults["stale_timeout"]),
                                     "joint_states older than this stop the commands, s",
                                     float_range=(1e-4, 60.0)),
            "goal_duration": declare(self, "goal_duration", float(defaults["goal_duration"]),
                                     "0: goals are steps; > 0: 4-5-6-7 moves of this duration, s",
                                     float_range=(0.0, 3600.0)),
            "elbow": declare(self, "elbow", defaults["elbow"], "IK branch for goal_pose: up | down"),
        }
        reason = validate(settings, n)
        if reason:
            raise ConfigError(reason)
        self.gain_bound = (np.asarray(proportional_gain_bounds(self.robot))
                           if proportional_gain_bounds is not None else None)
        self.schedule = ReferenceSchedule(self.robot.lower, self.robot.upper, self.names)
        self._apply(settings)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.warnings = runtime.ThrottledWarnings(self, period=1.0)
        self.bad_states = 0
        self.stale_samples = 0
        self._epoch_ns = None          # stamp of the first sample: t = 0 of the references
        self._t_last = 0.0             # s since epoch, last answered sample
        self._q_last = None
        self._last_arrival = None      # time.monotonic() of the last valid sample
        self._stale = False
        self._stale_since = 0.0
        self._goal_while_stale = False
        self._stamp_check = True       # stamps comparable with our clock (decided at sample 1)
        self._pending_goal = None      # goal received before the first sample
        self._events = []              # log lines recorded in the tick, written by the timer
        self._clock = self.get_clock()
        self._stamps = np.zeros(RATE_WINDOW, dtype=np.int64)
        self._stamp_count = 0
        self._rate_checked = None      # rate (Hz) of the last stability check
        self._check_pending = True
        self._stable_verdict = None

        # the 1-4 kHz topics as CDR bytes (runtime.JointStatePublisher / subscribe_joint_states)
        self.pub_current = runtime.JointStatePublisher(self, "goal_current", self.names, ("effort",),
                                                       runtime.COMMAND_QOS)
        self.pub_effort = runtime.JointStatePublisher(self, "goal_effort", self.names, ("effort",),
                                                      runtime.COMMAND_QOS)
        self.pub_reference = runtime.JointStatePublisher(self, "reference", self.names, FIELDS,
                                                         runtime.COMMAND_QOS)
        runtime.subscribe_joint_states(self, "joint_states", self.on_joint_states, runtime.SENSOR_QOS,
                                       self.names)
        # GOAL_QOS (reliable, volatile) matches volatile publishers (ros2 topic pub, user code)
        # as well as latched ones (omx_goal)
        self.create_subscription(JointState, "goal", self.on_goal, runtime.GOAL_QOS)
        self.create_subscription(PoseStamped, "goal_pose", self.on_goal_pose, runtime.GOAL_QOS)
        self.create_subscription(JointTrajectory, "trajectory", self.on_trajectory,
                                 runtime.GOAL_QOS)
        self._timer = self.create_timer(0.1, self.housekeeping,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"ready: law {self.law_name}, robot {self.robot.name}, output {self.interface}, "
            f"kp {self.kp.tolist()}, kd {self.kd.tolist()}")
        # everything alive now (model, rclpy, numpy) is never scanned again by the cyclic GC, so a
        # collection triggered by the tick's allocations stays short (bench: p99 of the callback)
        gc.collect()
        gc.freeze()

    # ------------------------------------------------------------------ parameters
    def _apply(self, settings):
        self.law_name = settings["control_law"]
        self.law = laws.LAWS[self.law_name]
        self.kp = np.array(settings["kp"], dtype=float)
        self.kd = np.array(settings["kd"], dtype=float)
        self.torque_limit = float(settings["torque_limit"])
        self.interface = settings["command_interface"]
        self.torque_constant = float(settings["torque_constant"])
        self.stale_timeout = float(settings["stale_timeout"])
        self.stale_timeout_ns = int(self.stale_timeout * 1e9)
        self.schedule.goal_duration = float(settings["goal_duration"])
        self.elbow = settings["elbow"]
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
            self.get_logger().warning(
                f"pd_desired_gravity gains below the seed 001 eq. 23 bound Kp_i > Σ_j max|∂g_i/∂q_j| "
                f"({detail} N·m/rad): the equilibrium may not be unique or at the goal")

    # ------------------------------------------------------------------ the tick
    def on_joint_states(self, sample):
        """Answer one sample (runtime.Sample of a joint_states message): law -> saturation -> command +
        reference with the sample's stamp."""
        if sample.name is None:
            self.bad_states += 1
            self.warnings.note("bad joint_states skipped (unreadable bytes)", sample.frame_id)
            return
        try:
            q = self.order.order(sample.name, sample.position, field="position", limit=POSITION_LIMIT)
            dq = self.order.order(sample.name, sample.velocity, field="velocity", limit=VELOCITY_LIMIT)
        except JointInputError as err:
            self.bad_states += 1
            self.warnings.note(f"bad joint_states skipped ({err.reason})", str(err))
            return
        sec, nanosec = sample.sec, sample.nanosec
        stamp_ns = sec * 1_000_000_000 + nanosec
        if not self._fresh(q, stamp_ns):
            return
        t = (stamp_ns - self._epoch_ns) * 1e-9
        qd, dqd, ddqd = self.schedule.sample(t)
        u = laws.saturate(self.law(self.robot, q, dq, qd, dqd, ddqd, self.kp, self.kd),
                          self.torque_limit)
        if self.interface == "current":
            self.pub_current.publish(sec, nanosec, u / self.torque_constant)
        else:
            self.pub_effort.publish(sec, nanosec, u)
        self.pub_reference.publish(sec, nanosec, qd, dqd, u)
        self._t_last, self._q_last = t, q
        self._stamps[self._stamp_count % RATE_WINDOW] = stamp_ns
        self._stamp_count += 1

    def _fresh(self, q, stamp_ns):
        """Bookkeeping of one valid sample: False if it is stale (not to be answered). The first
        sample starts the clock and the hold. The first fresh one after stale ones holds its own
        position (bumpless resume: the arm ran without our commands for more than stale_timeout of
        sample time) unless a goal came meanwhile or the sample clock hardly advanced (a stalled
        lockstep driver: nothing moved). Log lines go to the timer."""
        self._last_arrival = time.monotonic()
        if self._epoch_ns is None:
            self._start(q, stamp_ns)
            return True
        if self._stamp_check and self._now_ns() - stamp_ns > self.stale_timeout_ns:
            self.stale_samples += 1
            if not self._stale:
                self._stale, self._stale_since = True, self._last_arrival
                self._events.append(("warn", f"joint_states stamped more than {self.stale_timeout:g}"
                                             " s ago: commanding stopped"))
            return False
        if self._stale:
            self._stale = False
            t = (stamp_ns - self._epoch_ns) * 1e-9
            if self._goal_while_stale:
                what = "tracking the goal received meanwhile"
            elif t - self._t_last <= self.stale_timeout:
                # the sample clock barely moved (e.g. a lockstep driver that stalled): the arm has
                # not run uncontrolled, so the goal stays
                what = f"sample time advanced only {t - self._t_last:.3f} s: keeping the goal"
            else:
                self.schedule.hold(q, t)
                what = "holding the measured position until a new goal"
            self._goal_while_stale = False
            self._events.append(("info", "fresh joint_states again after "
                                         f"{self._last_arrival - self._stale_since:.3f} s: {what}"))
        return True

    def _now_ns(self):
        """The node's clock (ns): system time unless ROS time (use_sim_time + /clock) is active; time.time_ns()
        is the same value for ~0.05 µs instead of ~2 µs for Clock.now() (the stale check runs every tick)."""
        clock = self._clock
        return clock.now().nanoseconds if clock.ros_time_is_active else time.time_ns()

    def _start(self, q, stamp_ns):
        """First sample: clock epoch, hold the measured position (or apply an early goal)."""
        self._epoch_ns = stamp_ns
        age = self._now_ns() - stamp_ns
        self._stamp_check = abs(age) < 1_000_000_000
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

    def _set_goal(self, apply, what):
        """Run apply(t) now, or at the first sample if none came yet; log a refusal (one line)."""
        if self._epoch_ns is None:
            self._pending_goal = (apply, what)
            self.get_logger().info(f"{what} received before any joint_states: applied at the first")
            return
        try:
            apply(self._now())
        except ValueError as exc:
            self.get_logger().warning(f"{what} refused: {exc}; keeping the current goal")
            return
        self._goal_while_stale = self._stale
        self.get_logger().info(f"{what} accepted")

    def on_goal(self, msg):
        try:
            q_goal = self.order.order(msg.name, msg.position, field="position",
                                      limit=POSITION_LIMIT)
            self.schedule.check_limits(q_goal, "goal")
        except ValueError as exc:
            self.get_logger().warning(f"goal refused: {exc}; keeping the current goal")
            return
        self._set_goal(lambda t: self.schedule.goal(q_goal, t),
                       "goal " + np.array2string(q_goal, precision=4))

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
            self.get_logger().warning(f"goal_pose refused: {exc}; keeping the current goal")
            return
        self._set_goal(lambda t: self.schedule.goal(q_goal, t),
                       f"goal_pose ({p.x:.4f}, {p.y:.4f}, {p.z:.4f}) m pitch {pitch:.4f} rad -> q "
                       + np.array2string(q_goal, precision=4))

    def on_trajectory(self, msg):
        try:
            points = msg.points
            if not points:
                raise ValueError("trajectory has no points")
            order = JointOrder(self.names)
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
            self.get_logger().warning(f"trajectory refused: {exc}; keeping the current goal")
            return

        def apply(t_now):
            start = t_now if stamp_ns == 0 or self._epoch_ns is None else \
                (stamp_ns - self._epoch_ns) * 1e-9
            if abs(start - t_now) > MAX_TRAJECTORY_START_OFFSET_S:
                raise ValueError(f"header.stamp is {start - t_now:+.3f} s from the joint_states "
                                 "time (another clock?); stamp 0 starts the trajectory on arrival")
            self.schedule.trajectory(times, positions, velocities, accelerations, start, t_now)

        self._set_goal(apply, f"trajectory of {len(points)} points")

    # ------------------------------------------------------------------ housekeeping (not the tick)
    def housekeeping(self):
        """Slow steady timer: stale detection, deferred log lines, sample-rate stability check."""
        events, self._events = self._events, []
        for level, text in events:  # one call site per severity (rclpy requires it)
            if level == "warn":
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)
        now = time.monotonic()
        if (self._last_arrival is not None and not self._stale
                and now - self._last_arrival > self.stale_timeout):
            self._stale, self._stale_since = True, self._last_arrival
            self.get_logger().warning(f"no joint_states for {now - self._last_arrival:.3f} s "
                                      f"(stale_timeout {self.stale_timeout:g} s): commanding stopped")
        rate = self.measured_rate()
        if rate is None or self._q_last is None:
            return
        rate_changed = self._rate_checked is None or abs(rate - self._rate_checked) > 0.25 * rate
        if not (self._check_pending or rate_changed):
            return
        check = stability.check_sample_rate(self.robot, self._q_last, self.kp, self.kd, rate,
                                            law=self.law_name)
        # log at start and after a gain/law change; after a rate change only if the verdict flips
        if self._check_pending or check.stable != self._stable_verdict:
            text = check.message(self.names) + f" (at pose {np.round(self._q_last, 3).tolist()} rad)"
            if check.stable:
                self.get_logger().info(text)
            else:
                self.get_logger().warning(text + ": the arm will oscillate; raise the driver rate "
                                                 "or lower kd")
        self._check_pending = False
        self._rate_checked = rate
        self._stable_verdict = check.stable

    def measured_rate(self):
        """Sample rate (Hz) from the median stamp step of the last samples, None until known."""
        count = min(self._stamp_count, RATE_WINDOW)
        if count < 16:
            return None
        stamps = np.sort(self._stamps[:count])
        steps = np.diff(stamps)
        steps = steps[steps > 0]
        if steps.size < 8:
            return None
        return 1e9 / float(np.median(steps))


def main(args=None):
    sys.exit(runtime.run_node(Controller, args))


if __name__ == "__main__":
    main()
