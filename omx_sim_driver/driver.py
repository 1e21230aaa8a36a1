"""The simulated XM430 bus + arm as a pure state machine: the driver node's functional core (no ROS).

`DriverCore` owns the plant (arm + ServoBank) and implements DESIGN §6 / issue 3 on plain arrays:
- commands (`goal_current` in A, `goal_effort` in N·m -> A with k_t) are validated (joint_io: empty, length,
  NaN/inf, unknown / missing / duplicate names, absurd magnitude) and, in lockstep, matched against the stamp
  of the state they answer; a rejected or late command leaves the last valid one in force (the servos'
  Goal Current registers hold it: zero-order hold);
- `lockstep`: one period is integrated per answered state (or per `command_timeout` once a first valid command
  arrived); sample times are t0 + k T exactly;
- `realtime`: `PeriodScheduler` turns wall-clock ticks into the number of periods due, counting missed periods
  and jitter. Samples are on the wall clock: sample k is stamped start + k T whatever happened before it;
  after a stall at most MAX_CATCH_UP_S of the missed periods are integrated (zero-order hold), the rest are
  skipped (counted), so a state is never published with a stamp behind wall time. A command stamped with the newest published sample *answers* it: the period that follows is
  integrated at once (`integrate_ahead`), so the tick at the next sample time only publishes (`tick`) and the
  plant's cost stays off the state -> command -> state path; `AnswerLatency` keeps how long after its sample
  time each published state was answered. Any other valid command is held from the next period on;
- forward commands (the node's `interface: ros2_control`, issue 13): a std_msgs/Float64MultiArray of N·m in the
  joints' order has no stamp; `forward_command` validates it and keeps it as the newest, and `write_pending` writes
  it to the Goal Current registers at the next sample time, after that sample's state went out — ros2_control's
  controller manager (read, update: joint_state_broadcaster publishes, the forward controller takes the newest
  message, write), so a command acts one period after the state it answered, as on the real arm;
- counters and per-servo registers for the diagnostics.
Times are int nanoseconds (ROS stamps), SI units everywhere else.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from omx_control.joint_io import JointInputError, JointOrder
from omx_control.timing import DelayHistogram

from .plant import Plant
from .servo import HARDWARE_ERROR_BITS, MOTOR_MODELS, ConfigError, ServoBank, dc_motor_substeps, load_servo_params

MODES = ("realtime", "lockstep")
#: A command beyond this many times the Current Limit (A, or its torque in N·m) is not a saturating
#: request but garbage (units mix-up, uninitialised memory): rejected as "absurd magnitude".
ABSURD_FACTOR = 100.0
STALE = "stale stamp"
REFUSED = "refused by bus watchdog"
UNREADABLE = "unreadable bytes"
XM430_CURRENT_LIMIT_A = 1193 * 2.69e-3


@dataclass(frozen=True)
class DriverConfig:
    """The driver's parameters (DESIGN §6), SI units; validated by DriverCore."""
    joints: tuple = ()                     # topic joint names: the robot's (any order), or new names in the
                                           # robot's joint order; () = the robot's
    rate_hz: float = 1000.0
    mode: str = "realtime"
    command_timeout_s: float = 0.5          # s; long enough that a loaded machine does not break determinism
    substeps: int = 0                      # RK4 steps per period; 0 = auto (auto_substeps: step <= 0.5 ms; dc_motor
                                           # in lockstep <= 50 µs)
    initial_positions: tuple = ()          # rad; () = zeros (seed 000's initial configuration)
    robot: str = "omx_x"
    payload_kg: float = 0.0
    motor_model: str = "ideal"
    torque_constant: float = 1.78          # N·m/A
    current_limit_a: float = XM430_CURRENT_LIMIT_A
    bus_watchdog: int = 0                  # 20 ms units, 0 = off
    friction: bool = False
    quantize: bool = False
    overload_time_s: float = 1.0
    servo_config: str = "xm430_w350"


AUTO_STEP_S = 0.5e-3
#: Realtime: after a stall, at most this much simulated time (s) is integrated at once with the command in force,
#: and the node stops earlier when its wall-clock budget is spent (CATCH_UP_BUDGET_S); the rest of the missed
#: samples are skipped: the simulated arm does not move over them (its process was not running), and the next
#: state is stamped with its wall-clock sample time.
MAX_CATCH_UP_S = 0.02
#: Realtime: wall time (s) a tick may spend catching up missed periods before it publishes (each period costs
#: ~0.05-0.15 ms at 1 kHz, 2 substeps, depending on the machine's load): bounds the age of the state it publishes.
CATCH_UP_BUDGET_S = 1e-3
#: Realtime: the stamps are start + k·T on the monotonic schedule; when the system (ROS) clock runs ahead of that
#: by more than this (a step or a slew of the system clock), the stamps are re-anchored to the system clock at the
#: next published sample (`DriverCore.follow_wall_clock`): the bus samples on the wall clock, and a controller
#: judges a state's age by its own clock (in one CI run every state looked 5-35 ms old at an outside subscriber,
#: growing ~5 ms/s: consistent with the two clocks drifting apart, not proven). A system clock that falls behind is
#: not followed: the stamps stay increasing, and states that look younger than they are stop nothing.
REANCHOR_NS = 1_000_000
#: Earlier stamp epochs kept for decoding commands that answer samples published before a re-anchor.
MAX_EPOCHS = 4


def auto_substeps(rate_hz: float, motor_model: str = "ideal", lockstep: bool = False) -> int:
    """Substeps for an internal RK4 step of at most 0.5 ms (2 at 1 kHz, 1 at 4 kHz): free fall from the issue
    pose matches a 0.1 ms reference to 1.3e-11 rad over 0.3 s (4 substeps: 8e-13; the torque is held over the
    period, so the step only has to resolve the arm's own, slow dynamics), at half the cost of 0.25 ms steps
    (the realtime driver's largest cost per period). dc_motor in lockstep: steps of at most
    servo.DC_MOTOR_STEP_S (50 µs: 5 at 4 kHz, 20 at 1 kHz), which its stiff back-EMF damping needs. In realtime
    dc_motor keeps the 0.5 ms rule: 20 dc steps cost ~1.3 ms here, more than a 1 kHz period (its accelerations,
    and the phase-trajectory length L, are then coarser: run lockstep to measure them)."""
    if motor_model == "dc_motor" and lockstep:
        return dc_motor_substeps(rate_hz)
    return max(1, math.ceil(1.0 / (rate_hz * AUTO_STEP_S) - 1e-9))


class PeriodScheduler:
    """Realtime bookkeeping: which periods are due at a wall-clock tick, missed periods and jitter.

    Period k is scheduled at start_ns + k·period_ns (k = 1, 2, ...) on the monotonic clock: the bus samples on
    the wall clock. `due(now_ns)` returns how many periods have elapsed since the last tick (0 for an early
    wake-up); more than one means the tick(s) in between were missed (a stall of the process), and the next
    deadline is the next period after `now_ns` whatever the stall was (the schedule never falls behind).
    Jitter = lateness of the tick behind the schedule of the latest due period, over every tick since start (so a
    stall shows in the missed periods, not in the jitter); the longest stall = the most periods missed at one tick.
    """

    def __init__(self, period_ns: int, start_ns: int):
        self.period_ns = int(period_ns)
        self.start_ns = int(start_ns)
        self.done = 0
        self.ticks = 0
        self.missed = 0
        self.longest_miss = 0                # the most periods missed at one tick (the longest stall)
        self.jitter = DelayHistogram()
        self._base = 0                       # periods done at the last reset_statistics

    def reset_statistics(self) -> None:
        """Counters and jitter from now on (the schedule itself is kept)."""
        self.ticks = self.missed = self.longest_miss = 0
        self.jitter.reset()
        self._base = self.done

    @property
    def next_deadline_ns(self) -> int:
        """Scheduled time of the next period (monotonic ns)."""
        return self.start_ns + (self.done + 1) * self.period_ns

    def due(self, now_ns: int) -> int:
        target = (int(now_ns) - self.start_ns) // self.period_ns
        due = target - self.done
        if due <= 0:
            return 0
        self.ticks += 1
        self.missed += due - 1
        if due - 1 > self.longest_miss:
            self.longest_miss = due - 1
        self.jitter.add(now_ns - self.start_ns - target * self.period_ns)
        self.done = target
        return due

    def stats(self) -> dict:
        """missed periods, their fraction, the most missed in a row (one stall), jitter mean / p99 / max (s) since
        start (or the last reset)."""
        scheduled = self.done - self._base
        (p99,) = self.jitter.percentiles_s(99)
        return {"ticks": self.ticks, "missed_periods": self.missed, "missed_periods_in_a_row": self.longest_miss,
                "missed_fraction": self.missed / scheduled if scheduled else 0.0,
                "jitter_mean_s": self.jitter.mean_s(), "jitter_p99_s": p99, "jitter_max_s": self.jitter.max_ns * 1e-9}


class AnswerLatency:
    """Realtime: how long after its sample time each published state was answered (issue 4's figure).

    `answered(k, latency_ns)` for a valid command stamped with sample k; only the first answer of a sample
    counts (the last `window` samples are remembered for that). `stats(published)`: latency p50 / p99 /
    p99.9 / max (s) since start (or the last reset), answers later than one period (the sample after it was
    already due), the fraction of published samples (all but the newest, which may still be in flight)
    without an answer, and the latency of the very first answer since start (a controller's start-up).
    """

    def __init__(self, period_ns: int, window: int = 4096):
        self.period_ns = int(period_ns)
        self.latency = DelayHistogram()
        self._sample = np.full(int(window), -1, dtype=np.int64)   # which sample each slot last counted
        self.answers = 0
        self.late = 0
        self.first_ns = None                         # latency of the first answer since start (kept on reset)
        self._from = 0                               # the first sample counted (the newest one at the last reset)

    def reset_statistics(self, newest_sample: int = 0) -> None:
        """Count from now on: answers to `newest_sample` (the one out at the reset) and later samples only, so
        that the answered samples never exceed the samples published since the reset (answers still in flight
        for older samples are not counted)."""
        self.latency.reset()
        self.answers = self.late = 0
        self._from = int(newest_sample)

    def answered(self, k: int, latency_ns: int) -> None:
        if k < self._from:
            return                                   # a sample published before the last reset
        slot = k % self._sample.size
        if self._sample[slot] == k:
            return                                   # a second answer to the same sample
        self._sample[slot] = k
        if self.first_ns is None:
            self.first_ns = int(latency_ns)
        self.latency.add(latency_ns)
        self.answers += 1
        self.late += latency_ns > self.period_ns

    def stats(self, published: int) -> dict:
        """`published` = samples published since start or the last reset (missed periods publish none)."""
        pending = max(published - 1, 0)
        p50, p99, p999 = self.latency.percentiles_s(50, 99, 99.9)
        return {"answered_samples": self.answers, "late_answers": self.late,
                "unanswered_fraction": max(0.0, 1.0 - self.answers / pending) if pending else 0.0,
                "answer_latency_p50_s": p50, "answer_latency_p99_s": p99, "answer_latency_p999_s": p999,
                "answer_latency_max_s": self.latency.max_ns * 1e-9,
                "first_answer_latency_s": None if self.first_ns is None else self.first_ns * 1e-9}


@dataclass
class CommandOutcome:
    """Result of one command message: `answers` = it answers the pending lockstep state or, in realtime, the
    newest published sample (integrate the next period now); `sample` = the index of the published sample
    its stamp names (realtime, else None); `reason`/`detail` name why it was rejected (None when accepted);
    `notice`: a one-time warning for an accepted command (the first one while the torque is off)."""
    answers: bool = False
    reason: str | None = None
    detail: str = ""
    sample: int | None = None
    notice: str | None = None


class DriverCore:
    """Plant + servos + command handling of the simulated driver (see the module docstring)."""

    def __init__(self, config: DriverConfig, *, start_ns: int = 0):
        from omx_control.model import load_robot   # bottom floor; imported here to keep servo/plant light
        cfg = config
        if cfg.mode not in MODES:
            raise ConfigError(f"mode {cfg.mode!r}: expected one of {', '.join(MODES)}")
        if cfg.motor_model not in MOTOR_MODELS:
            raise ConfigError(f"motor_model {cfg.motor_model!r}: expected one of {', '.join(MOTOR_MODELS)}")
        if not np.isfinite(cfg.rate_hz) or cfg.rate_hz <= 0:
            raise ConfigError(f"rate {cfg.rate_hz!r} Hz: expected a value > 0")
        if not np.isfinite(cfg.command_timeout_s) or cfg.command_timeout_s <= 0:
            raise ConfigError(f"command_timeout {cfg.command_timeout_s!r} s: expected a value > 0")
        robot = load_robot(cfg.robot)
        joints = tuple(cfg.joints) or tuple(robot.joint_names)
        if len(joints) != robot.n:
            raise ConfigError(f"joints has {len(joints)} names, robot {robot.name!r} has {robot.n} joints "
                              f"{list(robot.joint_names)}")
        if set(joints) == set(robot.joint_names):
            joints = tuple(robot.joint_names)   # the robot's names in any order: matched by name
        # otherwise: new names for the robot's joints, in the robot's joint order
        # ConfigError on duplicates; commands may carry joints this bus does not have (a gripper): ignored by name
        self.order = JointOrder(joints, ignore_extra=True)
        self.joints = list(joints)
        n = robot.n
        q0 = np.zeros(n) if len(cfg.initial_positions) == 0 else np.asarray(cfg.initial_positions, dtype=float)
        if q0.shape != (n,):
            raise ConfigError(f"initial_positions has {q0.size} values: expected {n} (rad)")
        params = load_servo_params(cfg.servo_config).with_overrides(
            torque_constant_nm_per_a=cfg.torque_constant, current_limit_a=cfg.current_limit_a,
            overload_time_s=cfg.overload_time_s)
        servos = ServoBank(params, (n,), motor_model=cfg.motor_model, quantize=cfg.quantize,
                           bus_watchdog=cfg.bus_watchdog)
        substeps = cfg.substeps or auto_substeps(cfg.rate_hz, cfg.motor_model, cfg.mode == "lockstep")
        self.plant = Plant(robot, servos, rate_hz=cfg.rate_hz, substeps=substeps, q0=q0,
                           payload_kg=cfg.payload_kg, friction=cfg.friction)
        self.plant.warm_up()
        self.config = cfg
        self.servos = servos
        self.robot = robot
        self.lockstep = cfg.mode == "lockstep"
        self.period_ns = int(round(1e9 / cfg.rate_hz))
        self._epochs = [(0, int(start_ns))]      # (first sample index, start_ns) of each stamp epoch, newest last
        self.reanchors = 0                       # realtime: re-anchors of the stamps to the system clock
        self.k_t = servos.torque_constant
        self._current_bound = ABSURD_FACTOR * servos.current_limit_a
        self._effort_bound = self._current_bound * self.k_t
        self.have_command = False
        self.sample_index = 0                    # schedule index k of the plant's state (stamp start + k T)
        self.published_step = 0                  # realtime: schedule index of the newest published sample
        self.max_catch_up = max(1, int(round(MAX_CATCH_UP_S * cfg.rate_hz)))
        self.skipped_periods = 0                 # realtime: missed periods not simulated (after stalls)
        self.ahead = False                       # realtime: the period after it is already integrated
        self.accepted = 0
        self._pending = None                     # forward commands: the newest, as goal currents (A), not yet written
        self._torque_off_noticed = False    # the torque-off notice went with a command since the last disable
        self.timeouts = 0
        self.rejections: Counter = Counter()

    # ---------------------------------------------------------------------------------------- time
    @property
    def step_index(self) -> int:
        return self.plant.steps

    @property
    def stamp_ns(self) -> int:
        """Sample time of the current state: start + k·T (ns); lockstep: k = periods integrated."""
        return self.start_ns + self.sample_index * self.period_ns

    @property
    def published_stamp_ns(self) -> int:
        """Stamp of the newest published sample (realtime; it lags stamp_ns by one period when integrated
        ahead); lockstep: stamp_ns."""
        return self.stamp_ns if self.lockstep else self.start_ns + self.published_step * self.period_ns

    @property
    def start_ns(self) -> int:
        """Stamp of sample 0 on the current epoch's grid: sample k (of this epoch) is stamped start_ns + k·T."""
        return self._epochs[-1][1]

    def start_clock(self, start_ns: int) -> None:
        """Realtime: sample k is stamped start_ns + k·T (ns, system clock) from now on (k counts from 0 here)."""
        self._epochs = [(0, int(start_ns))]

    def follow_wall_clock(self, k: int, wall_ns: int) -> bool:
        """Realtime: `wall_ns` = the system-clock time (ns) of sample k, the next to be published. If its stamp
        start + k·T is more than REANCHOR_NS behind it, samples k, k+1, ... are stamped wall_ns + (j − k)·T from
        now on (a new epoch; commands answering earlier samples still decode, `command`). True when re-anchored."""
        if wall_ns - (self.start_ns + k * self.period_ns) <= REANCHOR_NS:
            return False
        self._epochs = (self._epochs + [(int(k), int(wall_ns) - int(k) * self.period_ns)])[-MAX_EPOCHS:]
        self.reanchors += 1
        return True

    def sample_of_stamp(self, stamp_ns: int):
        """Realtime: the index k of the published sample stamped stamp_ns, or None (not a sample's stamp, or not
        published yet, or from an epoch no longer kept). Newest epoch first."""
        end = self.published_step
        for first, start in reversed(self._epochs):
            k, rest = divmod(stamp_ns - start, self.period_ns)
            if rest == 0 and first <= k <= end:
                return int(k)
            end = first - 1
        return None

    def advance(self, periods: int = 1) -> None:
        """Integrate `periods` control periods with the goal currents in force (zero-order hold)."""
        for _ in range(periods):
            self.plant.step()
        self.sample_index += periods

    def integrate_ahead(self) -> None:
        """Realtime: the newest published sample was answered; integrate the period after it now (the command
        in force over it is known), so the tick at the next sample time has only to publish."""
        self.advance()
        self.ahead = True

    def tick(self, due: int, deadline_ns: int | None = None, clock=None) -> bool:
        """Realtime: `due` (>= 1) periods have elapsed since the newest published sample. Integrates those not
        integrated ahead (zero-order hold: the command in force), at most `max_catch_up` of them and, after the
        first, only while clock() < deadline_ns (the node's catch-up budget in wall time); the rest are skipped
        (a stall: counted in `skipped_periods`). Marks the state of sample published_step + due published. True
        when nothing was integrated now (the state is the one `integrate_ahead` produced)."""
        ready = self.ahead and due == 1
        pending = due - int(self.ahead)
        budget = min(pending, self.max_catch_up)
        run = 0
        while run < budget and (run == 0 or deadline_ns is None or clock() < deadline_ns):
            self.plant.step()
            run += 1
        self.sample_index += pending
        self.skipped_periods += pending - run
        self.ahead = False
        self.published_step = self.sample_index
        return ready

    def on_timeout(self) -> bool:
        """Lockstep: no answer within command_timeout. Once a valid command exists, integrate one period with
        it (True); before the first valid command, do not advance (False: republish the state)."""
        if not self.have_command:
            return False
        self.timeouts += 1
        self.advance()
        return True

    # ------------------------------------------------------------------------------------- commands
    def command(self, kind: str, names, values, stamp_ns: int) -> CommandOutcome:
        """A goal_current (kind 'current', A) or goal_effort ('effort', N·m) message, stamped stamp_ns."""
        try:
            bound = self._current_bound if kind == "current" else self._effort_bound
            value = self.order.order(names, values, field=f"goal_{kind}.effort", limit=bound)
        except JointInputError as err:
            return self._reject(err.reason, str(err))
        if self.lockstep and stamp_ns != self.stamp_ns:
            return self._reject(STALE, f"goal_{kind} stamped {stamp_ns * 1e-9:.6f} s, the state waiting for an "
                                       f"answer is {self.stamp_ns * 1e-9:.6f} s")
        if self.lockstep:
            outcome = CommandOutcome(answers=True)
        else:
            sample = self.sample_of_stamp(stamp_ns)
            outcome = CommandOutcome(answers=sample == self.published_step and not self.ahead, sample=sample)
        self._write(kind, value if kind == "current" else value / self.k_t, outcome)
        return outcome

    def forward_command(self, values) -> CommandOutcome:
        """A forward command (N·m, one value per joint in `joints` order; ros2_control's effort group controller):
        validated now (length, NaN/inf, absurd magnitude), kept as the newest until `write_pending`. It has no
        stamp, so it is taken to answer the newest published sample (lockstep: the waiting state), which `sample`
        names for the answer-latency figures (realtime)."""
        try:
            value = self.order.order(self.joints, values, field="commands.data", limit=self._effort_bound)
        except JointInputError as err:
            return self._reject(err.reason, str(err))
        self._pending = value / self.k_t
        if self.lockstep:
            return CommandOutcome(answers=True)
        return CommandOutcome(sample=self.published_step)

    def write_pending(self) -> CommandOutcome | None:
        """The controller manager's write at a sample time: the newest forward command since the last write ->
        Goal Current registers (None when none came: the registers keep the last one, as the forward controller
        keeps its last command)."""
        if self._pending is None:
            return None
        current, self._pending = self._pending, None
        outcome = CommandOutcome()
        self._write("effort", current, outcome)
        return outcome

    def _write(self, kind: str, current, outcome: CommandOutcome) -> None:
        """Valid goal currents (A) -> the registers; refusals (bus watchdog) and the torque-off notice on `outcome`."""
        accepted = self.plant.write_goal_current(current)
        self.have_command = True
        if not accepted.all():
            bad = [self.joints[i] for i in np.flatnonzero(~accepted)]
            self.rejections[REFUSED] += 1
            outcome.reason, outcome.detail = REFUSED, f"joints {bad}: call ~/reboot or ~/torque_enable"
        else:
            self.accepted += 1
        off = ~self.servos.torque_enabled
        if off.any() and not self._torque_off_noticed:
            # the register takes the write (as the servo's RAM does) but the motor is not driven: say so once
            self._torque_off_noticed = True
            outcome.notice = (f"goal_{kind} received while the torque is off on "
                              f"{[self.joints[i] for i in np.flatnonzero(off)]}: no output until ~/torque_enable true")

    def unreadable(self, kind: str, detail: str) -> CommandOutcome:
        """A goal_current / goal_effort (kind current / effort) or forward command (any other kind: the topic)
        message whose bytes nothing could read (counted, rejected)."""
        return self._reject(UNREADABLE, f"{'goal_' + kind if kind in ('current', 'effort') else kind}: {detail}")

    def _reject(self, reason: str, detail: str) -> CommandOutcome:
        self.rejections[reason] += 1
        return CommandOutcome(False, reason, detail)

    # --------------------------------------------------------------------------------------- servos
    def reboot(self) -> tuple[bool, str]:
        """~/reboot: every servo rebooted (errors cleared, goal 0, watchdog re-armed, torque on again)."""
        errors = self.servos.hardware_error.copy()
        self.servos.reboot()
        cleared = [f"{self.joints[i]}: 0x{int(e):02x}" for i, e in enumerate(errors) if e]
        return True, "rebooted" + (f", cleared hardware errors {', '.join(cleared)}" if cleared else "")

    def torque_enable(self, enable: bool) -> tuple[bool, str]:
        """~/torque_enable (SetBool). Disabling: the servos take goal writes but drive no current; the first
        command after it carries a one-time notice (`CommandOutcome.notice`)."""
        ok, message = self.servos.set_torque_enable(bool(enable))
        if ok and not enable:
            self._torque_off_noticed = False
        return ok, message

    # ------------------------------------------------------------------------------------ reporting
    def sample(self):
        """(stamp ns, position rad, velocity rad/s, effort N·m = k_t × present current) of the current state."""
        q, dq, _current, effort = self.plant.report()
        return self.stamp_ns, q, dq, effort

    def servo_status(self) -> list[dict]:
        """Per servo: registers in SI and raw units, for diagnostics."""
        s = self.servos
        _q, _dq, present, _effort = self.plant.report()
        raw_present, raw_goal = s.raw_current(present), s.raw_current(s.goal_current_a)
        watchdog = s.watchdog_register
        out = []
        for i, name in enumerate(self.joints):
            error = int(s.hardware_error[i])
            out.append({
                "joint": name,
                "present_current_a": float(present[i]),
                "present_current_raw": None if raw_present is None else int(raw_present[i]),
                "goal_current_a": float(s.goal_current_a[i]),
                "goal_current_raw": None if raw_goal is None else int(raw_goal[i]),
                "hardware_error_status": error,
                "hardware_errors": [text for bit, text in HARDWARE_ERROR_BITS.items() if error & (1 << bit)],
                "torque_enable": bool(s.torque_enabled[i]),
                "bus_watchdog": int(watchdog[i]),
            })
        return out

    def driver_status(self) -> dict:
        return {"mode": self.config.mode, "motor_model": self.config.motor_model, "rate_hz": self.config.rate_hz,
                "steps": self.plant.steps, "sim_time_s": self.plant.time_s, "skipped_periods": self.skipped_periods,
                "stamp_reanchors": self.reanchors, "accepted_commands": self.accepted,
                "rejected_commands": int(sum(self.rejections.values())), "rejections": dict(self.rejections),
                "command_timeouts": self.timeouts}
