"""The controller in closed loop with the simulated driver over DDS (issue 4).

Driver `omx_driver` in lockstep at 4 kHz with the ideal motor (seed 000's setting, deterministic,
independent of machine load); controller `omx_controller`. Times are the driver's sample stamps.
"""
import math
import os
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, Probe, Proc, set_parameters_request
from helpers.service import call_service
from omx_control.domains import hold_domain
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParameters
from scipy.optimize import fsolve
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from omx_control import metrics
from omx_control.model import load_robot
from omx_control.ros.runtime import LATCHED_QOS, joint_state, stamp_to_ns

ROBOT = load_robot("omx_x")
NAMES = list(ROBOT.joint_names)
BIN = Path(sys.executable).parent
GAINS = REPO / "config" / "gains"
ISE_KP = np.array([27.2611, 27.9522, 19.1607, 21.2494])
STEP = np.array([np.pi / 4, -np.pi / 4, -np.pi / 4, -np.pi / 4])  # seed 000's π/4 step (URDF angles)
RATE = 4000


def start(tmp_path, tag, executable, *args, env=None):
    env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
    return Proc([str(BIN / executable), *map(str, args)], tmp_path, env, tag)


def private_domain():
    """A ROS domain of its own (omx_control.domains: a free id in [1, 101], held until released): the module's
    loop stays up while other tests here start their own, and a loop that hears another loop's driver is not
    this test's loop."""
    return hold_domain()


def driver_args(rate=RATE, *extra, mode="lockstep"):
    # command_timeout 2 s: on a loaded machine a late answer must not let the lockstep driver
    # integrate on with the old command (that would be a slower, different loop)
    if mode == "realtime":          # the shipped config (bus watchdog on), at `rate`
        return ("--ros-args", "--params-file", REPO / "config" / "driver.yaml", "-p", f"rate:={rate}", *extra)
    return ("--ros-args", "-p", f"rate:={rate}", "-p", "mode:=lockstep", "-p", "motor_model:=ideal",
            "-p", "command_timeout:=2.0", *extra)


class Loop:
    """Driver + controller + a probe recording joint_states; goals and parameters from the probe."""

    def __init__(self, tmp_path, controller_args=(), rate=RATE, goal_first=None,
                 record_references=True, mode="lockstep"):
        self.mode = mode
        tmp_path.mkdir(parents=True, exist_ok=True)
        self.held = private_domain()
        self.domain = self.held.id
        saved = os.environ["ROS_DOMAIN_ID"]
        os.environ["ROS_DOMAIN_ID"] = str(self.domain)  # read by the probe's rclpy.init only
        try:
            # the EventsExecutor: several times less Python work per message, so the probe keeps up with a 4 kHz
            # lockstep loop on a busy machine (the driver's writer keeps only 100 samples for a reader that lags)
            self.probe = Probe("loop_probe", executor="events")
        finally:
            os.environ["ROS_DOMAIN_ID"] = saved
        self.driver = self.controller = None
        try:
            self._start(tmp_path, controller_args, rate, goal_first, record_references)
        except BaseException:
            # a failed start must not leave a live DDS participant (rclpy aborts the interpreter at exit)
            for proc in (self.controller, self.driver):
                if proc is not None:
                    proc.stop()
            self.probe.close()
            self.held.release()
            raise

    def _start(self, tmp_path, controller_args, rate, goal_first, record_references):
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain))
        self.record_references = record_references
        node = self.probe.node
        self.states = self.probe.collect("joint_states", JointState, 200000)
        self.references = (self.probe.collect("reference", JointState, 200000)
                           if record_references else [])
        self.goal_pub = node.create_publisher(JointState, "goal", LATCHED_QOS)
        self.pose_pub = node.create_publisher(PoseStamped, "goal_pose", LATCHED_QOS)
        self.trajectory_pub = node.create_publisher(JointTrajectory, "trajectory", LATCHED_QOS)
        self.set_client = node.create_client(SetParameters, "/pdgc_controller/set_parameters")
        time.sleep(0.5)  # discovery: nobody else may publish joint_states on this domain
        if node.count_publishers("joint_states"):
            pytest.fail(f"ROS domain {self.domain} already has a joint_states publisher")
        self.driver = start(tmp_path, "driver", "omx_driver", *driver_args(rate, mode=self.mode), env=self.env)
        # the lockstep driver republishes its first state until answered: once the probe has it,
        # the probe records every later sample
        assert self.probe.wait_until(lambda: len(self.states) > 0, 60.0), self.driver.stderr
        self.controller = start(tmp_path, "controller", "omx_controller", "--ros-args",
                                *controller_args, env=self.env)
        for publisher in (self.goal_pub, self.pose_pub, self.trajectory_pub):
            assert self.probe.wait_for_subscribers(publisher, timeout=60.0), self.controller.stderr
        if goal_first is not None:  # as early as possible: the arm holds its start until then
            self.goal(goal_first, wait=False)
        assert self.probe.wait_until(lambda: len(self.states) > 10, 60.0), \
            self.driver.stderr + self.controller.stderr

    def close(self):
        codes = [self.controller.stop(), self.driver.stop()]
        self.probe.close()
        self.held.release()
        return codes

    def goal(self, q, wait=True):
        """Publish a joint goal; with `wait`, return once the controller's θd has reached it
        (at once for a step), so sim-time budgets start when the controller has the goal."""
        q = np.asarray(q, dtype=float)
        self.goal_pub.publish(joint_state(NAMES, 0, position=q))
        if wait:
            self.wait_reference(q)

    def wait_reference(self, q, timeout=60.0):
        if not self.record_references:
            return
        assert self.probe.wait_until(
            lambda: len(self.references) > 0
            and np.abs(np.array(self.references[-1].position) - q).max() < 1e-9, timeout), \
            self.controller.stderr[-2000:]

    def pose(self, position, pitch, wait=True):
        msg = PoseStamped()
        msg.header.frame_id = "world"
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, position)
        yaw = math.atan2(position[1], position[0])
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        o = msg.pose.orientation
        o.w, o.x, o.y, o.z = cy * cp, -sy * sp, cy * sp, sy * cp
        self.pose_pub.publish(msg)
        if wait:
            self.wait_reference(ROBOT.ik(np.asarray(position, dtype=float), pitch, elbow="up"))

    def set(self, **values):
        assert self.set_client.wait_for_service(timeout_sec=10.0)
        results = call_service(self.set_client, set_parameters_request(**values), self.probe.wait_until).results
        assert all(r.successful for r in results), [r.reason for r in results]

    def now(self):
        return stamp_to_ns(self.states[-1].header.stamp) * 1e-9

    def run_for(self, seconds):
        """Wait until the simulation has advanced `seconds` s; return the start time (s)."""
        t_start = self.now()
        assert self.probe.wait_until(lambda: self.now() >= t_start + seconds, 30.0 + 20 * seconds), \
            self.controller.stderr[-2000:]
        return t_start

    def arrays(self, t_from=-1.0, t_to=1e18):
        """(t (N,), q (N, n), dq (N, n)) of the recorded samples with t_from <= t <= t_to."""
        by_stamp = {stamp_to_ns(m.header.stamp): m for m in list(self.states)}  # drop repeats
        msgs = [by_stamp[k] for k in sorted(by_stamp)]
        t = np.array([stamp_to_ns(m.header.stamp) * 1e-9 for m in msgs])
        keep = (t >= t_from) & (t <= t_to)
        q = np.array([m.position for m, k in zip(msgs, keep) if k])
        dq = np.array([m.velocity for m, k in zip(msgs, keep) if k])
        return t[keep], q, dq

    def settle(self, seconds=1.0):
        """Run `seconds` s and return the final (q, dq)."""
        self.run_for(seconds)
        _, q, dq = self.arrays(self.now() - 0.01)
        return q[-1], dq[-1]


VERDICT = re.compile(r"UNSTABLE at (\d+) Hz(?: with commands ([\d.]+) periods? late)?")


def test_gains_tuned_at_1khz_settle_the_step_on_the_realtime_driver(tmp_path):
    """Issue 8 '--rate 1000': config/gains/tuned_ise_1khz.yaml (`omx_tuner --criterion ise --rate 1000 --delay 1
    --stable-everywhere`, paper settings, seed 0) on the realtime driver at 1 kHz (config/driver.yaml) +
    omx_controller: the π/4 step from rest at q = 0 is within 1e-3 rad of θd 1 s after it starts (stamps: the
    driver's wall-clock sample times), and the controller's sample-rate check never calls the gains unstable at the
    loop's nominal timing (1 kHz, commands at most one period late), at whatever pose it checks.

    `--delay 1`: the controller measures its realtime commands one period late (they arrive ~0.5 ms after the
    sample; a servo acts on a command when it arrives) and judges the gains with that delay: gains tuned with
    delay 0 (ρ 0.984 along the step) are UNSTABLE for it (ρ 1.02–1.30). `--stable-everywhere`: it checks the pose
    the arm is at, which leaves the straight line of the step (joint 3 overshoots): a set checked only on that
    line (ρ 0.997 there) was called unstable at [0.688, −0.788, −0.805, −0.785] (ρ 1.011). A host stall that makes
    the controller measure commands 2 or more periods late, or a lower rate, rightly switches it to its fallback
    gains, and that trial says nothing of these gains: it is run again (at most 3 trials)."""
    for attempt in range(3):
        lp = Loop(tmp_path / f"trial{attempt}", ("--params-file", GAINS / "tuned_ise_1khz.yaml"), rate=1000,
                  mode="realtime")
        try:
            lp.goal(np.zeros(4))                 # the arm sagged with no current until the controller came
            lp.run_for(1.5)
            _, q, _ = lp.arrays(lp.now() - 0.01)
            t_goal = lp.now()
            lp.goal(STEP)
            lp.run_for(1.3)
            t, q_step, _ = lp.arrays(t_goal)
            logs = lp.controller.stderr
        finally:
            assert lp.close() == [0, 0]
        verdicts = [(float(m.group(1)), float(m.group(2) or 0)) for m in VERDICT.finditer(logs)]
        nominal = [v for v in verdicts if v[0] >= 990 and v[1] <= 1.0]
        assert not nominal, logs[-3000:]         # the gains themselves called unstable
        if not verdicts:
            break
        print(f"trial {attempt}: the loop's timing degraded ({verdicts}): fallback gains, run again")
    else:
        pytest.fail("the loop's timing degraded in 3 trials: nothing measured of the tuned gains")
    assert np.abs(q[-1]).max() < 1e-4, q[-1]     # at rest at q = 0 before the step: seed 000's start
    moving = np.flatnonzero(np.abs(q_step).max(axis=1) > 1e-3)
    assert len(moving), "the arm never moved"
    t0 = t[moving[0] - 1]                        # the last sample at rest (the step starts within that period)
    after = t >= t0 + 1.0
    assert np.any(after) and t[after][0] - (t0 + 1.0) < 0.01, "no sample 1 s after the step"
    error = np.abs(STEP - q_step[after][0]).max()
    assert error <= 1e-3, (error, logs[-3000:])
    print(f"1 kHz tuned ISE on the realtime driver: error {error:.2e} rad 1 s after the step")


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    """Shared loop: pdgc with seed 000's ISE gains (laws and goals are switched by the tests).

    Tests that start their own driver + controller (same ROS domain, same topics) come first in
    this file, before this fixture starts its processes."""
    lp = Loop(tmp_path_factory.mktemp("loop"), ("--params-file", GAINS / "paper_ise.yaml"))
    yield lp
    assert lp.close() == [0, 0]


def test_table4_ise_row_within_10_percent(tmp_path):
    """Seed 000 Table IV, row ISE: paper_ise.yaml, step q = 0 -> (π/4, −π/4, −π/4, −π/4), t in
    [0, 1] s: IAE, ISE, ITAE, ITSE within 10 % of 0.2232, 0.1280, 0.0120, 0.0047, and the final
    error below 1e-3 rad at 1 s."""
    for attempt in range(3):  # a probe that dropped samples measured nothing: run again
        lp = Loop(tmp_path / f"run{attempt}", ("--params-file", GAINS / "paper_ise.yaml"),
                  goal_first=STEP, record_references=False)
        try:
            lp.run_for(1.2)
            t, q, dq = lp.arrays()
        finally:
            assert lp.close() == [0, 0]
        moving = np.flatnonzero(np.abs(q).max(axis=1) > 1e-9)
        t0 = t[moving[0] - 1]  # the step was applied from the last sample at rest
        window = (t >= t0) & (t <= t0 + 1.0)
        if np.diff(t[window]).max() < 1.5 / RATE and t[moving[0]] - t0 < 1.5 / RATE:
            break
    else:
        pytest.fail("the probe dropped joint_states samples in 3 runs: no indices to compare")
    got = metrics.performance_indices(t, STEP - q, de=-dq, t0=t0, tf=t0 + 1.0)
    paper = {"IAE": 0.2232, "ISE": 0.1280, "ITAE": 0.0120, "ITSE": 0.0047}
    for key, value in paper.items():
        assert got[key] == pytest.approx(value, rel=0.10), (key, got[key])
    at_1s = np.argmin(np.abs(t - (t0 + 1.0)))
    assert np.abs(STEP - q[at_1s]).max() < 1e-3
    print("Table IV ISE row:", {k: round(float(v), 4) for k, v in got.items()})


def test_sample_rate_warning_for_ise_gains_at_1khz(tmp_path):
    """The same gains with the driver at 1 kHz: the controller warns (spectral radius > 1)."""
    lp = Loop(tmp_path, ("--params-file", GAINS / "paper_ise.yaml"), rate=1000)
    try:
        assert lp.controller.wait_for_output("PD gains UNSTABLE at 1000 Hz", 10.0, stream="stderr"), \
            lp.controller.stderr
        assert "worst joint4" in lp.controller.stderr
    finally:
        assert lp.close() == [0, 0]


@pytest.mark.parametrize("law", ["pdgc", "pd_desired_gravity", "pd_feedforward",
                                 "pd_feedforward_desired"])
def test_every_gravity_compensating_law_reaches_a_reachable_goal(loop, law):
    """From wherever the previous test left the arm, each law settles on the goal within 1e-3 rad."""
    loop.set(control_law=law, goal_duration=0.0)
    target = np.array([0.4, -0.3, 0.5, -0.6]) if law in ("pdgc", "pd_feedforward") else \
        np.array([-0.3, 0.2, -0.2, 0.4])
    loop.goal(target)
    q, dq = loop.settle(1.0)
    assert np.abs(q - target).max() < 1e-3, (law, q)
    assert np.abs(dq).max() < 1e-2


def test_pd_settles_where_kp_e_equals_gravity(loop):
    """Seed 002 eq. 3 at rest: plain PD leaves e with Kp e = G(θ) (no gravity compensation); the
    settled error matches that equilibrium within 5 %."""
    loop.set(control_law="pd", goal_duration=0.0)
    target = np.array([0.2, 0.3, 0.2, -0.5])
    loop.goal(target)
    q, _ = loop.settle(1.5)
    theta = fsolve(lambda th: ISE_KP * (target - th) - ROBOT.gravity(th), target)
    predicted = target - theta
    measured = target - q
    print("pd equilibrium error, rad: predicted", predicted, "measured", measured)
    assert np.abs(predicted[1:]).min() > 0.003  # gravity really bends joints 2-4
    for i in range(1, 4):
        assert measured[i] == pytest.approx(predicted[i], rel=0.05), (i, measured, predicted)
    assert abs(measured[0]) < 1e-4  # joint 1 (vertical axis) feels no gravity
    loop.set(control_law="pdgc")


def tracking_error(loop, law, q_from, q_to, duration):
    """Max |θd − θ| (rad) over a 4-5-6-7 move q_from -> q_to of `duration` s under `law`, from the
    controller's `reference` (θd) and joint_states (θ) matched by stamp."""
    loop.set(control_law="pdgc", goal_duration=0.0)
    loop.goal(q_from)
    loop.settle(0.8)
    loop.set(control_law=law, goal_duration=duration)
    t_start = loop.now()
    loop.goal(q_to, wait=False)
    loop.run_for(duration)
    assert loop.probe.wait_until(  # the move is over once θd rests at q_to
        lambda: np.abs(np.array(loop.references[-1].position) - q_to).max() < 1e-12, 60.0)
    loop.run_for(0.05)
    measured = {stamp_to_ns(m.header.stamp): np.array(m.position) for m in list(loop.states)
                if stamp_to_ns(m.header.stamp) * 1e-9 >= t_start}
    errors = [np.abs(np.array(r.position) - measured[stamp]).max()
              for r in list(loop.references)
              if (stamp := stamp_to_ns(r.header.stamp)) in measured]
    assert len(errors) > 0.5 * len(measured)  # the probe saw most references
    return float(max(errors))


def test_feedforward_laws_track_a_4567_move_better_than_pd_at_equal_gains(loop):
    """Seed 002 Figs. 1–3: with the same Kp, Kd, PD + feedforward (eq. 5) and its modified form
    (eq. 7) follow a 4-5-6-7 reference more closely than plain PD (eq. 2)."""
    q_from, q_to = np.array([0.0, -0.3, 0.3, 0.0]), np.array([0.6, 0.3, -0.3, 0.6])
    errors = {law: tracking_error(loop, law, q_from, q_to, 1.0)
              for law in ("pd", "pd_feedforward", "pd_feedforward_desired")}
    print("max tracking error, rad:", errors)
    assert errors["pd_feedforward"] < 0.5 * errors["pd"]
    assert errors["pd_feedforward_desired"] < 0.5 * errors["pd"]
    loop.set(control_law="pdgc", goal_duration=0.0)


def test_trajectory_with_accelerations_is_tracked_by_pd_feedforward(loop):
    """JointTrajectory points with positions, velocities and accelerations: the controller
    interpolates them (quintic Hermite) and PD + feedforward (seed 002 eq. 5, using θ̈d) tracks
    the reference within 1e-3 rad and ends on the last point."""
    loop.set(control_law="pdgc", goal_duration=0.0)
    loop.goal(np.zeros(4))
    loop.settle(0.8)
    loop.set(control_law="pd_feedforward")
    msg = JointTrajectory()
    msg.joint_names = NAMES
    points = [(0.5, [0.3, 0.2, -0.2, 0.3], [0.6, 0.0, -0.4, 0.5], [0.0, -1.0, 0.0, 0.0]),
              (1.0, [0.5, -0.1, -0.4, 0.6], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])]
    for t, q, v, a in points:
        point = JointTrajectoryPoint(positions=q, velocities=v, accelerations=a)
        point.time_from_start.sec, point.time_from_start.nanosec = int(t), int(round(t % 1 * 1e9))
        msg.points.append(point)
    t_start = loop.now()
    loop.trajectory_pub.publish(msg)
    loop.run_for(1.6)
    measured = {stamp_to_ns(m.header.stamp): np.array(m.position) for m in list(loop.states)
                if stamp_to_ns(m.header.stamp) * 1e-9 >= t_start}
    refs = [r for r in list(loop.references) if stamp_to_ns(r.header.stamp) in measured]
    moving = [r for r in refs if np.abs(np.array(r.velocity)).max() > 0.05]
    assert len(moving) > 1000  # the reference really moved (~1 s at 4 kHz, most of it recorded)
    worst_error = max(np.abs(np.array(r.position) - measured[stamp_to_ns(r.header.stamp)]).max()
                       for r in refs)
    assert worst_error < 1e-3
    assert np.array(refs[-1].position) == pytest.approx(points[-1][1], abs=1e-12)
    _, q, _ = loop.arrays(loop.now() - 0.01)
    assert np.abs(q[-1] - points[-1][1]).max() < 1e-4
    loop.set(control_law="pdgc")


def test_goal_pose_settles_within_1mm_by_fk_and_unreachable_pose_keeps_the_arm(loop):
    """Cartesian goal -> seed 000 IK -> joint goal; the end effector ends within 1 mm (FK)."""
    loop.set(control_law="pdgc", goal_duration=0.0)
    target, pitch = np.array([0.20, 0.05, 0.15]), 0.3
    loop.pose(target, pitch)
    q, _ = loop.settle(1.0)
    position, reached_pitch = ROBOT.fk(q)
    assert np.linalg.norm(position - target) < 1e-3
    assert reached_pitch == pytest.approx(pitch, abs=1e-3)
    loop.pose(np.array([0.5, 0.0, 0.3]), 0.0, wait=False)  # 0.5 m: beyond the arm's reach
    assert loop.controller.wait_for_output("goal_pose refused: target out of reach", 5.0,
                                           stream="stderr")
    q_after, _ = loop.settle(0.5)
    assert np.abs(q_after - q).max() < 1e-4


def test_no_sample_rate_warning_for_ise_gains_at_4khz(loop):
    """DESIGN §5: the paper's ISE gains are stable sampled at 4 kHz: an info line, no warning."""
    assert loop.controller.wait_for_output("PD gains stable at 4000 Hz", 10.0, stream="stderr")
    assert "UNSTABLE" not in loop.controller.stderr


def test_current_and_effort_outputs_give_the_same_motion(loop):
    """goal_current (A, driver multiplies by k_t) and goal_effort (N·m) drive the same motion."""
    q_a, q_b = np.array([0.1, 0.1, 0.1, 0.1]), np.array([0.3, -0.2, 0.4, -0.1])
    runs = {}
    for interface in ("current", "effort"):
        loop.set(command_interface="current", control_law="pdgc", goal_duration=0.0)
        loop.goal(q_a)
        loop.settle(1.5)
        loop.set(command_interface=interface)
        t_start = loop.now()
        loop.goal(q_b)
        loop.run_for(0.8)
        t, q, _ = loop.arrays(t_start)
        moving = np.flatnonzero(np.abs(q - q[0]).max(axis=1) > 1e-6)
        runs[interface] = q[moving[0]:moving[0] + 1200]  # 0.3 s of the step response
        assert len(runs[interface]) == 1200
    loop.set(command_interface="current")
    assert np.abs(runs["current"][-1] - runs["current"][0]).max() > 0.1  # it did move
    # same to the settling residue at q_a (a k_t mismatch of 0.6 % would differ by ~1e-3 rad)
    assert np.abs(runs["current"] - runs["effort"]).max() < 1e-5
