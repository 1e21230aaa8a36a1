"""`omx_driver`: the simulated DYNAMIXEL XM430 bus + arm as a ROS 2 node (DESIGN §4, §6; issue 3).

Thin: parameters -> DriverConfig, messages <-> arrays, everything else in omx_sim_driver.driver.DriverCore.
Topics: subscribes `goal_current` (A) and `goal_effort` (N·m), publishes `joint_states` (rad, rad/s,
effort N·m = k_t × present current, stamp = sample time), `diagnostics` and, in lockstep, `clock`.
Realtime: one thread does everything. The executor waits for commands until just before the next sample time
(run_node asks `spin_timeout_s`), the node busy-waits the last `spin_wait`, taking any command that arrives
meanwhile (so it still answers its sample), and publishes the sample at its time (`on_spin` -> `on_tick`); a
command answering the newest sample (its stamp) gets the next period integrated at once in the command callback
(DriverCore.integrate_ahead), so the tick only publishes. (A separate period thread
was measured here to cost the loop 7-13 % of its samples unanswered, against 1-3 %: the two threads fought for
the GIL at 1 kHz.) Diagnostics report how long after its sample time each state was answered
(`answer_latency_*`, measured at the command callback's entry, monotonic clock).
Services: `~/reboot` (std_srvs/Trigger), `~/torque_enable` (std_srvs/SetBool), `~/reset_statistics`
(std_srvs/Trigger: realtime timing and answer-latency figures count from now on).

`interface: ros2_control` (issue 13) stands in for ROBOTIS' Jazzy stack (open_manipulator_bringup omx.launch.py:
ros2_control_node with the DYNAMIXEL hardware interface, joint_state_broadcaster, here an effort group controller):
commands are std_msgs/Float64MultiArray, N·m in `joints` order, on `command_topic` (default
/effort_controller/commands); `joint_states` carry `state_joints` in that order (default joint1..joint4,
gripper_left_joint: the joints of ROBOTIS' omx.ros2_control.xacro in the order the broadcaster publishes them), the
joints that are not the arm's (the gripper) at position, velocity and effort 0; the default `rate` is 100 Hz
(`update_rate` of ROBOTIS' config/omx/hardware_controller_manager.yaml). Timing as the controller manager's loop:
at each sample time the state goes out, then the newest command received since the previous sample time is written
(DriverCore.write_pending) and the period after it is integrated at once, so a command acts one period after the
state it answered. A command has no stamp: it is counted as the answer to the newest published sample (answer
latency = its arrival − that sample's time; a second command within the period is not a second answer); lockstep:
each command answers the waiting state (so a controller that answers the first state twice, once as republished
while nothing answered it, advances the loop twice: at start-up only). Unlike the real hardware interface, which writes the forward controller's
last command every cycle, only new commands are written, so a stopped controller trips the simulated bus watchdog.
"""
from __future__ import annotations

import gc
import sys
import time

from omx_control.ros import runtime  # noqa: I001  (first: start-up signal cover)
from omx_control.ros.runtime import (COMMAND_QOS, NEWEST_QOS, Float64ArrayReader, JointStatePublisher, Sample,
                                       ThrottledWarnings, declare, sample_qos, subscribe_joint_states)
from omx_control.ros.wire import FIELDS

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

import numpy as np

from .driver import (CATCH_UP_BUDGET_S, MODES, XM430_CURRENT_LIMIT_A, AnswerLatency, DriverConfig, DriverCore,
                     PeriodScheduler)
from .servo import MOTOR_MODELS, ConfigError

INTERFACES = ("dynamixel", "ros2_control")
#: ns: a system-clock reading for the stamps' drift check counts only when the two monotonic readings around it are
#: closer than this (a preemption between them would fake a drift)
WALL_READ_NS = 100_000
#: ROBOTIS-GIT/open_manipulator (jazzy): open_manipulator_bringup/config/omx/hardware_controller_manager.yaml,
#: `update_rate: 100  # Hz` (the older config/om_x/ file had 1000)
ROS2_CONTROL_RATE_HZ = 100.0
ROS2_CONTROL_COMMAND_TOPIC = "/effort_controller/commands"
#: open_manipulator_description/ros2_control/omx.ros2_control.xacro declares joint1..joint4 and gripper_left_joint
#: (gripper_right_joint, its mimic, only with use_sim); joint_state_broadcaster publishes them in that order
ROS2_CONTROL_STATE_JOINTS = ("joint1", "joint2", "joint3", "joint4", "gripper_left_joint")


class DriverNode(Node):
    """Simulated XM430 servos in current mode driving the arm model."""

    NODE_NAME = "omx_driver"

    def __init__(self) -> None:
        super().__init__(self.NODE_NAME)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.core = DriverCore(self._declare_parameters(), start_ns=0)
        self.names = self.core.joints
        self.warnings = ThrottledWarnings(self, period=1.0)
        self.ros2_control = self.interface == "ros2_control"
        state_names = self._state_layout() if self.ros2_control else self.names
        state_qos = sample_qos(self.core.config.rate_hz)       # 0.25 s of history for reliable readers (bags)
        self.state_pub = JointStatePublisher(self, "joint_states", state_names, FIELDS, state_qos)   # CDR bytes
        self.diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.clock_pub = self.create_publisher(ClockMsg, "clock", state_qos) if self.core.lockstep else None
        command_qos = COMMAND_QOS if self.core.lockstep else NEWEST_QOS    # see runtime.NEWEST_QOS
        if self.ros2_control:
            self.forward_reader = Float64ArrayReader(len(self.names))
            self.command_sub = self.create_subscription(Float64MultiArray, self.command_topic, self.on_forward,
                                                        command_qos, raw=True)
            self._command_subs = ()      # none polled in the busy-wait: the newest command is written at the tick
        else:
            self._command_subs = tuple(
                subscribe_joint_states(self, f"goal_{kind}", callback, command_qos, self.names, ("effort",))
                for kind, callback in (("current", self.on_goal_current), ("effort", self.on_goal_effort)))
        self.create_service(Trigger, "~/reboot", self.on_reboot)
        self.create_service(SetBool, "~/torque_enable", self.on_torque_enable)
        self.create_service(Trigger, "~/reset_statistics", self.on_reset_statistics)
        # diagnostics (~0.25 ms here) share the loop's thread: in realtime, while commands come, they run right after
        # the next applied one, the next sample time most of a period away (runtime.DeferredWork)
        self._applied_ns = None          # realtime: monotonic ns of the last command that answered a sample
        self.deferred = runtime.DeferredWork(self._commanded)
        self.create_timer(1.0 / self.diagnostics_rate, lambda: self.deferred.request(self.publish_diagnostics),
                          clock=steady)
        self.scheduler = None
        self._spin_waiting = False       # True while the busy-wait polls: deferred work waits for a later command
        self._catch_up_ns = int(CATCH_UP_BUDGET_S * 1e9)
        self._spin_ns = int(min(self.spin_wait, 0.5 / self.core.config.rate_hz) * 1e9)
        self.priority_status = "0 (normal scheduling)"
        self.latency = AnswerLatency(self.core.period_ns)
        self._ready = None               # realtime: the next sample's bytes, serialized when integrated ahead
        self._published_ns = time.monotonic_ns()
        if self.core.lockstep:
            self._timeout_ns = int(self.core.config.command_timeout_s * 1e9)
            self.create_timer(min(self.core.config.command_timeout_s / 4, 0.01), self.on_watch, clock=steady)
            self.publish_state()
        else:
            self.publish_diagnostics()   # first-use costs (type support, serialisation) before the clock runs

    def on_spin(self) -> None:
        """Called by run_node after every spin_once. Realtime: starts the clock once the executor has spun a
        few times (its start-up holds the GIL for tens of ms, which would count as missed periods); then, when
        the next sample time is within `spin_wait`, busy-waits to it and publishes the sample (`on_tick`)."""
        if self.scheduler is not None:
            deadline = self.scheduler.next_deadline_ns
            clock = time.monotonic_ns
            if clock() >= deadline - self._spin_ns:
                # busy-wait the last spin_wait (a sleep or a wait wakes ~0.1-0.2 ms late here), taking the commands
                # that arrive meanwhile: one that comes 0.8-1 ms after its sample still answers it (integrated ahead
                # now) instead of waiting for the executor after this tick and acting a period late
                polled, self._spin_waiting = self._command_subs, True
                while clock() < deadline:
                    for subscription in polled:
                        subscription.poll()
                self._spin_waiting = False
                self.on_tick(clock())
            return
        if self.core.lockstep:
            return
        self._spins = getattr(self, "_spins", 0) + 1
        if self._spins < 3:              # the executor's first spins hold the GIL for ~20 ms
            return
        gc.collect()
        gc.freeze()                      # start-up objects out of the collector's way: shorter GIL pauses
        self.priority_status = runtime.set_scheduling(self.realtime_priority, self.time_slice)
        self.core.start_clock(self.get_clock().now().nanoseconds)   # sample k at ROS (wall) time start + k T
        self.scheduler = PeriodScheduler(self.core.period_ns, time.monotonic_ns())
        self.publish_state()

    def spin_timeout_s(self) -> float:
        """run_node: how long the next spin_once may wait for an event (realtime: until `spin_wait` before the
        next sample time)."""
        if self.scheduler is None:
            return 0.05
        return max(0.0, (self.scheduler.next_deadline_ns - self._spin_ns - time.monotonic_ns()) * 1e-9)

    def _declare_parameters(self) -> DriverConfig:
        from omx_control.model import load_robot
        robot_name = declare(self, "robot", "omx_x", "robot config name (config/robots) or path to a robot YAML",
                             read_only=True)
        robot = load_robot(robot_name)   # ConfigError names an unknown robot
        d = DriverConfig()
        self.interface = declare(self, "interface", INTERFACES[0], "dynamixel: goal_current / goal_effort "
                                 "JointStates in, joint_states of the arm's joints out | ros2_control: stand-in for "
                                 "ROBOTIS' ros2_control stack (Float64MultiArray N·m on command_topic, joint_states "
                                 "with the gripper joints, rate 100 Hz by default)", read_only=True)
        if self.interface not in INTERFACES:
            raise ConfigError(f"interface {self.interface!r}: expected {' | '.join(INTERFACES)}")
        ros2_control = self.interface == "ros2_control"
        self.command_topic = declare(self, "command_topic", ROS2_CONTROL_COMMAND_TOPIC, "interface ros2_control: "
                                     "the effort group controller's std_msgs/Float64MultiArray topic (N·m, `joints` "
                                     "order)", read_only=True)
        self.state_joints = declare(self, "state_joints", list(ROS2_CONTROL_STATE_JOINTS), "interface ros2_control: "
                                    "joint_states names in the joint_state_broadcaster's order, each of `joints` "
                                    "once; the others (the gripper's) are reported at 0", read_only=True)
        cfg = DriverConfig(
            robot=robot_name,
            joints=tuple(declare(self, "joints", list(robot.joint_names),
                                 "joint names on the topics, in the robot's joint order", read_only=True)),
            rate_hz=declare(self, "rate", ROS2_CONTROL_RATE_HZ if ros2_control else d.rate_hz,
                            "control / state rate, Hz (default 1000; 100 with interface ros2_control)",
                            float_range=(0.1, 100000.0), read_only=True),
            mode=declare(self, "mode", d.mode, f"{' | '.join(MODES)}: wall-clock timer, or one period per "
                         "answered state (deterministic)", read_only=True),
            command_timeout_s=declare(self, "command_timeout", d.command_timeout_s,
                                      "lockstep: wait this long for the answering command, s",
                                      float_range=(1e-4, 3600.0), read_only=True),
            substeps=declare(self, "substeps", d.substeps, "RK4 steps per control period, 0 = auto (internal "
                             "step <= 0.5 ms: 2 at 1 kHz, 1 at 4 kHz; dc_motor in lockstep <= 50 us: 5 at 4 kHz)",
                             int_range=(0, 1000), read_only=True),
            initial_positions=tuple(declare(self, "initial_positions", [0.0] * robot.n,
                                            "initial joint positions, rad", read_only=True)),
            payload_kg=declare(self, "payload", d.payload_kg, "point mass at the end effector, kg",
                               float_range=(0.0, 100.0), read_only=True),
            motor_model=declare(self, "motor_model", d.motor_model,
                                f"{' | '.join(MOTOR_MODELS)}: torque = k_t I* at once, or seed 001 eqs. (1)-(2), (33)",
                                read_only=True),
            torque_constant=declare(self, "torque_constant", d.torque_constant,
                                    "k_t, N·m/A (goal_effort -> A, effort = k_t × present current)",
                                    float_range=(1e-6, 1000.0), read_only=True),
            current_limit_a=declare(self, "current_limit", XM430_CURRENT_LIMIT_A,
                                    "Current Limit, A (XM430 default and max 1193 × 2.69 mA)",
                                    float_range=(1e-6, 1000.0), read_only=True),
            bus_watchdog=declare(self, "bus_watchdog", d.bus_watchdog, "Bus Watchdog, 20 ms units, 0 = off",
                                 int_range=(0, 127), read_only=True),
            friction=declare(self, "friction", d.friction, "viscous + Coulomb joint friction (servo config)",
                             read_only=True),
            quantize=declare(self, "quantize", d.quantize, "goal current to 2.69 mA, reports at the servo's "
                             "resolutions (4096 pulse/rev, 0.229 rpm, 2.69 mA)", read_only=True),
            overload_time_s=declare(self, "overload_time", d.overload_time_s,
                                    "time at the Current Limit before the overload error, s",
                                    float_range=(1e-3, 3600.0), read_only=True),
            servo_config=declare(self, "servo_config", d.servo_config,
                                 "servo config name (config/servos) or path to a servo YAML", read_only=True),
        )
        self.diagnostics_rate = declare(self, "diagnostics_rate", 2.0, "diagnostics publication rate, Hz",
                                        float_range=(0.01, 100.0), read_only=True)
        self.realtime_priority = declare(self, "realtime_priority", 0, "realtime mode: SCHED_FIFO priority of "
                                         "the driver's threads (1-99, needs CAP_SYS_NICE), 0 = normal scheduling",
                                         int_range=(0, 99), read_only=True)
        self.time_slice = declare(self, "time_slice", runtime.TIME_SLICE_S,
                                  "realtime mode, " + runtime.TIME_SLICE_DOC, float_range=(0.0, 0.1),
                                  read_only=True)
        self.spin_wait = declare(self, "spin_wait", 0.0002, "realtime: busy-wait this long before each sample "
                                 "time instead of sleeping through it, s (tick lateness ~5 µs instead of ~0.1 ms; "
                                 "costs spin_wait × rate of a core), at most half a period, 0 = sleep only",
                                 float_range=(0.0, 0.01), read_only=True)
        return cfg

    def _state_layout(self) -> list:
        """interface ros2_control: check `state_joints` and prepare the arrays joint_states are filled into (the
        arm's values at their slots, the other joints at 0)."""
        names = [str(name) for name in self.state_joints]
        missing = [j for j in self.names if names.count(j) != 1]
        if missing or len(set(names)) != len(names):
            raise ConfigError(f"state_joints {names}: expected each of {self.names} once and no duplicates")
        self._slots = np.array([names.index(j) for j in self.names], dtype=np.intp)
        self._state_arrays = tuple(np.zeros(len(names)) for _ in FIELDS)
        return names

    # ------------------------------------------------------------------------------------------ state
    def state_message(self):
        """The current state as joint_states publishes it (CDR bytes, or a JointState without the codec)."""
        stamp_ns, q, dq, effort = self.core.sample()
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        if self.ros2_control:
            slots, (q_all, dq_all, effort_all) = self._slots, self._state_arrays
            q_all[slots], dq_all[slots], effort_all[slots] = q, dq, effort
            q, dq, effort = q_all, dq_all, effort_all
        return self.state_pub.serialize(sec, nanosec, q, dq, effort)

    def publish_state(self, msg=None) -> None:
        msg = self.state_message() if msg is None else msg
        if self.clock_pub is not None:
            clock = ClockMsg()
            clock.clock = runtime.ns_to_stamp(self.core.stamp_ns)
            self.clock_pub.publish(clock)
        self.state_pub.publisher.publish(msg)
        self._published_ns = time.monotonic_ns()

    def on_tick(self, now_ns: int) -> None:
        """Realtime: integrate the periods due at this wall-clock time, publish the newest (ros2_control: then write
        the newest command and integrate the period after it, see the module docstring)."""
        due = self.scheduler.due(now_ns)
        if due:
            # the sample's system-clock time (time.time_ns: the node's ROS clock is the system clock in realtime),
            # read between two monotonic readings so that a preemption cannot fake a drift; a drift beyond
            # REANCHOR_NS re-anchors the stamps, and the bytes made ahead carry the old stamp
            before, wall, after = time.monotonic_ns(), time.time_ns(), time.monotonic_ns()
            k = self.scheduler.done
            if after - before < WALL_READ_NS and self.core.follow_wall_clock(
                    k, wall - ((before + after) // 2 - self.scheduler.start_ns - k * self.core.period_ns)):
                self._ready = None
        if due and self.ros2_control:
            self.core.tick(due, now_ns + self._catch_up_ns, time.monotonic_ns)
            self.state_pub.publisher.publish(self.state_message())
            self._note(self.core.write_pending(), "commands")
            self.core.integrate_ahead()
        elif due:
            ready = self.core.tick(due, now_ns + self._catch_up_ns, time.monotonic_ns)
            msg = self._ready if ready and self._ready is not None else self.state_message()
            self._ready = None
            self.state_pub.publisher.publish(msg)

    def _commanded(self) -> bool:
        """Realtime: did a command answer a sample within runtime.DEFER_MAX_S? (Then diagnostics wait for the next.)"""
        return (self.scheduler is not None and self._applied_ns is not None
                and time.monotonic_ns() - self._applied_ns <= runtime.DEFER_MAX_S * 1e9)

    def on_watch(self) -> None:
        """Lockstep: no answer within command_timeout -> integrate with the last command; before the first
        valid command, republish the waiting state (at least every 0.1 s, for late-joining controllers)."""
        wait_ns = self._timeout_ns if self.core.have_command else min(self._timeout_ns, 100_000_000)
        if time.monotonic_ns() - self._published_ns >= wait_ns:
            self.core.on_timeout()
            self.publish_state()

    # --------------------------------------------------------------------------------------- commands
    def on_goal_current(self, sample: Sample) -> None:
        self._command("current", sample)

    def on_goal_effort(self, sample: Sample) -> None:
        self._command("effort", sample)

    def _command(self, kind: str, sample: Sample) -> None:
        arrival_ns = time.monotonic_ns()
        if sample.name is None:
            outcome = self.core.unreadable(kind, sample.frame_id)
        else:
            outcome = self.core.command(kind, sample.name, sample.effort, sample.stamp_ns)
        if self.core.lockstep:
            if outcome.answers:
                self.core.advance()
                self.publish_state()
        elif outcome.sample is not None and self.scheduler is not None:
            scheduled_ns = self.scheduler.start_ns + outcome.sample * self.core.period_ns
            self.latency.answered(outcome.sample, arrival_ns - scheduled_ns)
            if outcome.answers:
                self.core.integrate_ahead()
                self._ready = self.state_message()
                self._applied_ns = arrival_ns
                if self.deferred.pending and not self._spin_waiting:   # in the busy-wait the sample time is near
                    self.deferred.run()
        if outcome.reason is not None:
            self.warnings.note(f"goal_{kind} rejected: {outcome.reason}", outcome.detail)
        if outcome.notice is not None:
            self.warnings.note("torque off", outcome.notice)    # logged by the warnings' timer, not in this callback

    def on_forward(self, data) -> None:
        """interface ros2_control: a Float64MultiArray command (bytes) — validated and kept as the newest; lockstep:
        it answers the waiting state (the period is integrated with the command in force, then it is written)."""
        arrival_ns = time.monotonic_ns()
        values, reason = self.forward_reader.read(data)
        if values is None:
            self._note(self.core.unreadable(self.command_topic, reason), "commands")
            return
        outcome = self.core.forward_command(values)
        if self.core.lockstep:
            if outcome.answers:
                self.core.advance()
                state = self.state_message()      # read before the write: its effort is the current in force
                self._note(self.core.write_pending(), "commands")
                self.publish_state(state)
        elif outcome.sample is not None and self.scheduler is not None:
            self.latency.answered(outcome.sample, arrival_ns - self.scheduler.start_ns - outcome.sample *
                                  self.core.period_ns)
        self._note(outcome, "commands")

    def _note(self, outcome, kind: str) -> None:
        """A command's rejection or notice, for the warnings' timer (never logged from the callback)."""
        if outcome is None:
            return
        if outcome.reason is not None:
            self.warnings.note(f"{self.command_topic if kind == 'commands' else 'goal_' + kind} rejected: "
                               f"{outcome.reason}", outcome.detail)
        if outcome.notice is not None:
            self.warnings.note("torque off", outcome.notice)

    # --------------------------------------------------------------------------------------- services
    def on_reboot(self, _request, response):
        response.success, response.message = self.core.reboot()
        return response

    def on_torque_enable(self, request, response):
        response.success, response.message = self.core.torque_enable(request.data)
        return response

    def on_reset_statistics(self, _request, response):
        """~/reset_statistics: realtime timing and answer-latency figures count from now on (e.g. after a
        controller's start-up); lockstep: nothing to reset."""
        if self.scheduler is None:
            response.success, response.message = False, "no realtime statistics (lockstep, or not started)"
            return response
        self.scheduler.reset_statistics()
        self.latency.reset_statistics(self.core.published_step)   # answers to older samples: not counted
        response.success, response.message = True, "realtime statistics reset"
        return response

    # ------------------------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self) -> None:
        array = DiagnosticArray()
        array.header.stamp = runtime.ns_to_stamp(self.core.published_stamp_ns)
        servos, info = self.core.servo_status(), self.core.driver_status()
        info["interface"] = self.interface
        info["dds_transport"] = runtime.DDS_TRANSPORT
        info["allocator"] = runtime.allocator_status()
        info["command_topics"] = (self.command_sub.topic_name if self.ros2_control else
                                  "goal_current, goal_effort")
        if self.scheduler is not None:
            info.update(self.scheduler.stats())
            info.update(self.latency.stats(self.scheduler.ticks + 1))   # one sample per tick + the one out
            info["realtime_priority"] = self.priority_status
            info["spin_wait_s"] = self._spin_ns * 1e-9          # in effect: spin_wait, at most half a period
            if "refused" in self.priority_status and not getattr(self, "_priority_warned", False):
                self._priority_warned = True
                self.warnings.note("realtime_priority refused", self.priority_status)
        for servo in servos:
            status = DiagnosticStatus(name=f"{self.NODE_NAME}: {servo['joint']}", hardware_id=servo["joint"])
            if servo["hardware_error_status"]:
                status.level, status.message = DiagnosticStatus.ERROR, "hardware error: " + ", ".join(
                    servo["hardware_errors"])
            elif servo["bus_watchdog"] == -1:
                status.level, status.message = DiagnosticStatus.WARN, "bus watchdog tripped"
            elif not servo["torque_enable"]:
                status.level, status.message = DiagnosticStatus.WARN, "torque disabled"
            else:
                status.level, status.message = DiagnosticStatus.OK, "ok"
            status.values = [KeyValue(key=k, value=str(v)) for k, v in servo.items() if k not in ("joint",)]
            array.status.append(status)
        bus = DiagnosticStatus(name=f"{self.NODE_NAME}: bus", hardware_id="bus", level=DiagnosticStatus.OK,
                               message=f"{info['mode']}, {info['rejected_commands']} rejected commands")
        rejections = info.pop("rejections")
        bus.values = [KeyValue(key=k, value=str(v)) for k, v in info.items()]
        bus.values += [KeyValue(key=f"rejected: {reason}", value=str(count)) for reason, count in rejections.items()]
        array.status.append(bus)
        self.diag_pub.publish(array)


def main(args=None) -> None:
    sys.exit(runtime.run_node(DriverNode, args))


if __name__ == "__main__":
    main()
