"""The `omx_driver` node over DDS (issue 3 "Tests"): the driver runs as its own process (conftest `launch`),
an in-process probe (conftest `probe`) answers its joint_states and reads diagnostics.

Most runs are lockstep, so they are deterministic and cost a few seconds of wall time however loaded the
machine is. Pure servo / plant behaviour is unit-tested in test_servo.py / test_plant.py; these tests prove
the wiring and the node contract, each with numbers.
"""
import math
import os
import signal
import time

import numpy as np
import pytest
import yaml

from omx_control.config import config_path
from omx_control.model import load_robot
from omx_control.ros.runtime import joint_state, stamp_to_ns

from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

ROBOT = load_robot("omx_x")
NAMES = list(ROBOT.joint_names)
KT = 1.78
LSB = 2.69e-3
LIMIT_A = 1193 * LSB
Q_START = [0.0, -1.0, 1.0, 0.0]


def params(**kw):
    """--ros-args -p name:=value for the driver (lists in YAML flow style)."""
    args = ["--ros-args"]
    for key, value in kw.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            text = "[" + ",".join(repr(float(v)) for v in value) + "]"
        else:
            text = str(value)
        args += ["-p", f"{key}:={text}"]
    return args


class Bus:
    """The probe's side of the driver's topics. `answer(msg) -> (kind, values) | None` is called for every
    joint_states sample on the probe's executor thread and published with the sample's stamp."""

    def __init__(self, probe, answer=None):
        self.probe = probe
        self.answer = answer
        self.publishers = {"current": probe.publisher("goal_current", JointState),
                           "effort": probe.publisher("goal_effort", JointState)}
        self.states = probe.collect("joint_states", JointState, depth=1000, callback=self._on_state)
        self.diagnostics = probe.collect("diagnostics", DiagnosticArray)
        self.clock = probe.collect("clock", Clock)

    def _on_state(self, msg):
        if self.answer is not None:
            reply = self.answer(msg)
            if reply is not None:
                kind, values = reply
                self.send(kind, values, msg.header.stamp)

    def send(self, kind, values, stamp, names=None):
        msg = joint_state(NAMES if names is None else names, stamp, effort=np.asarray(values, float))
        self.publishers[kind].publish(msg)

    def send_raw(self, kind, msg):
        self.publishers[kind].publish(msg)

    def wait_ready(self, timeout=30.0):
        assert self.probe.wait_until(lambda: len(self.states) > 0, timeout), "no joint_states from the driver"
        for pub in self.publishers.values():
            assert self.probe.wait_for_subscribers(pub, timeout=timeout)

    def wait_steps(self, count, timeout=60.0):
        """Wait until `count` distinct sample stamps were seen; returns the states, one per stamp, in order."""
        assert self.probe.wait_until(lambda: len(self.unique()) >= count, timeout), \
            f"only {len(self.unique())} of {count} samples"
        return self.unique()

    def unique(self):
        seen, out = set(), []
        for msg in list(self.states):
            ns = stamp_to_ns(msg.header.stamp)
            if ns not in seen:
                seen.add(ns)
                out.append(msg)
        return out

    def latest(self):
        return self.states[-1]

    def diag(self, wait_for=None, timeout=10.0):
        """Latest diagnostics as {status name: {key: value}}; optionally wait for a predicate on it."""
        def parse():
            if not self.diagnostics:
                return None
            return {s.name: {kv.key: kv.value for kv in s.values} | {"_level": _level(s.level), "_message": s.message}
                    for s in self.diagnostics[-1].status}
        if wait_for is not None:
            ok = self.probe.wait_until(lambda: parse() is not None and wait_for(parse()), timeout)
            assert ok, f"diagnostics never satisfied the condition; last: {parse()}"
        return parse()

    def call(self, srv_type, name, request, timeout=10.0):
        client = self.probe.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f"service {name} not available"
        future = client.call_async(request)
        assert self.probe.wait_until(future.done, timeout), f"service {name} did not answer"
        return future.result()


def _level(level):
    """DiagnosticStatus.level (a byte in rclpy) as an int: 0 OK, 1 WARN, 2 ERROR."""
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def positions(states):
    return np.array([m.position for m in states])


def efforts(states):
    return np.array([m.effort for m in states])


def stamps(states):
    return np.array([stamp_to_ns(m.header.stamp) for m in states])


@pytest.fixture
def driver(launch, probe):
    """start(answer=None, **params) -> (Proc, Bus): an omx_driver process and the probe's bus view."""
    def start(answer=None, **kw):
        proc = launch("omx_driver", *params(**kw))
        bus = Bus(probe, answer)
        bus.wait_ready()
        return proc, bus
    return start


# ------------------------------------------------------------------------------------- dynamics
def test_holding_with_goal_effort_gravity_drifts_at_most_1e_9_rad_in_2_s(driver):
    """u = G(q) answered each lockstep sample (goal_effort): q̈ = 0 in seed 000 eq. 39, so the arm stays put
    (measured drift 5.9e-14 rad: round-off of the RK4 stages)."""
    proc, bus = driver(lambda m: ("effort", ROBOT.gravity(np.array(m.position))), mode="lockstep",
                       rate=1000.0, command_timeout=0.5, initial_positions=Q_START)
    states = bus.wait_steps(2001)[:2001]
    q = positions(states)
    assert stamps(states)[-1] - stamps(states)[0] == 2_000_000_000
    assert np.max(np.abs(q - np.array(Q_START))) <= 1e-9
    assert proc.running


def test_free_fall_matches_pinocchio_aba_rk4_within_1e_9_rad(driver):
    """Zero current from Q_START at 1 kHz lockstep (auto substeps: RK4 at 0.5 ms) against Pinocchio ABA + RK4 at
    0.1 ms (test_plant), until a joint reaches its stop: measured 1.3e-11 rad (the 0.5 ms step's h⁴ error; a
    second-order integrator, Heun at 0.5 ms, is off by 4.7e-6)."""
    from test_plant import pinocchio_free_fall
    proc, bus = driver(lambda m: ("current", np.zeros(4)), mode="lockstep", rate=1000.0, command_timeout=0.5,
                       initial_positions=Q_START)
    states = bus.wait_steps(501)[:501]
    t_ref, q_ref = pinocchio_free_fall(Q_START, 0.5)
    inside = np.all((q_ref >= ROBOT.lower) & (q_ref <= ROBOT.upper), axis=1)
    t_end = t_ref[np.argmin(inside) - 1] if not inside.all() else 0.5     # until a joint reaches a limit
    t = stamps(states) * 1e-9
    use = t <= t_end + 1e-12
    k = np.rint(t[use] / 1e-4).astype(int)
    error = np.max(np.abs(positions(states)[use] - q_ref[k]))
    assert use.sum() >= 50 and error <= 1e-9
    assert np.max(np.abs(positions(states)[use][-1] - Q_START)) > 0.05


def test_joint_limit_stop_never_more_than_0_01_rad_past_the_limit(driver):
    # joint2 falls backwards from -1.4 onto its -1.5 stop with zero current
    proc, bus = driver(lambda m: ("current", np.zeros(4)), mode="lockstep", rate=500.0, command_timeout=0.5,
                       initial_positions=[0.0, -1.4, 0.0, 0.0])
    q = positions(bus.wait_steps(501)[:501])
    assert np.min(q - ROBOT.lower) >= -0.01 and np.min(ROBOT.upper - q) >= -0.01
    assert q[-1, 1] == pytest.approx(-1.5, abs=1e-6)           # resting on the stop


def test_lockstep_runs_are_deterministic(launch, probe):
    """Two identical lockstep runs with the same (deterministic) answering law: identical joint_states."""
    def law(m):
        q, dq = np.array(m.position), np.array(m.velocity)
        return "effort", ROBOT.gravity(q) + 2.0 * (np.array([0.3, -0.2, 0.4, 0.1]) - q) - 0.05 * dq
    runs = []
    for _ in range(2):
        proc = launch("omx_driver", *params(mode="lockstep", rate=1000.0, command_timeout=1.0))
        bus = Bus(probe, law)
        bus.wait_ready()
        states = bus.wait_steps(400)[:400]
        runs.append((stamps(states), positions(states), np.array([m.velocity for m in states]), efforts(states)))
        assert proc.stop() == 0
        bus.answer = None
    for a, b in zip(runs[0], runs[1]):
        np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(runs[0][1][-1])) > 0.05                 # the law moved the arm


def test_lockstep_publishes_clock_equal_to_the_sample_stamps(driver):
    proc, bus = driver(lambda m: ("current", np.zeros(4)), mode="lockstep", rate=250.0, command_timeout=0.5)
    bus.wait_steps(50)
    assert bus.probe.wait_until(lambda: len(bus.clock) >= 50)
    clock_ns = {stamp_to_ns(c.clock) for c in list(bus.clock)}
    state_ns = stamps(bus.unique()[:50])
    assert set(state_ns) <= clock_ns
    assert np.all(np.diff(state_ns) == 4_000_000)


def test_lockstep_does_not_advance_before_the_first_valid_command(driver):
    """Lockstep before any command: the first state is republished every command_timeout (the driver is alive
    and its timeout fires: the positive event waited for), and time does not advance (stamp 0 only)."""
    proc, bus = driver(None, mode="lockstep", rate=1000.0, command_timeout=0.05)
    assert bus.probe.wait_until(lambda: len(bus.states) >= 6, 10.0)   # >= 5 timeouts without any command
    assert {stamp_to_ns(m.header.stamp) for m in bus.states} == {0}
    bus.send("current", np.zeros(4), bus.latest().header.stamp)
    assert bus.probe.wait_until(lambda: stamp_to_ns(bus.latest().header.stamp) > 0, 5.0)


def test_lockstep_late_command_leaves_the_last_valid_one_in_force(driver):
    """A command that arrives after its state's command_timeout (the driver already advanced with the command in
    force) is rejected as stale and the last valid one stays in force (ZOH). The valid one is resent until it is
    in force: on a loaded host an answer may itself miss the 50 ms window and be the stale one."""
    proc, bus = driver(None, mode="lockstep", rate=1000.0, command_timeout=0.05)
    goal = np.array([0.4, 0.0, 0.0, 0.0])
    assert bus.probe.retry_until(lambda: bus.send("current", goal, bus.latest().header.stamp),
                                 lambda: bus.latest().effort[0] == pytest.approx(KT * 0.4, rel=1e-9), 10.0)
    count = len(bus.unique())
    assert bus.probe.wait_until(lambda: len(bus.unique()) >= count + 2, 5.0)    # timeouts (ZOH)
    last = bus.unique()[-1]
    assert last.effort[0] == pytest.approx(KT * 0.4, rel=1e-9)
    bus.send("current", np.zeros(4), states_stamp(0))            # answers t = 0, long gone: late
    d = bus.diag(lambda d: int(d["omx_driver: bus"].get("rejected: stale stamp", 0)) >= 1)
    assert bus.latest().effort[0] == pytest.approx(KT * 0.4, rel=1e-9)
    assert int(d["omx_driver: bus"]["command_timeouts"]) >= 2


def states_stamp(ns):
    from omx_control.ros.runtime import ns_to_stamp
    return ns_to_stamp(ns)


# ------------------------------------------------------------------------------------ servo model
def test_goal_current_clamped_to_the_current_limit(driver):
    proc, bus = driver(lambda m: ("current", [10.0, -10.0, 0.0, 0.0]), mode="lockstep", rate=1000.0,
                       command_timeout=0.5, diagnostics_rate=20.0)
    states = bus.wait_steps(5)
    assert states[-1].effort[0] == pytest.approx(KT * LIMIT_A, rel=1e-12)     # 5.712 N·m
    assert states[-1].effort[1] == pytest.approx(-KT * LIMIT_A, rel=1e-12)
    d = bus.diag(lambda d: d["omx_driver: joint1"]["goal_current_raw"] == "1193")
    assert float(d["omx_driver: joint1"]["goal_current_a"]) == pytest.approx(3.20917, abs=1e-5)
    assert d["omx_driver: joint2"]["goal_current_raw"] == "-1193"


def test_quantize_rounds_goal_current_to_2_69_ma_and_reports_at_servo_resolution(driver):
    proc, bus = driver(lambda m: ("current", [1.0, 0.0, 0.0, 0.0]), mode="lockstep", rate=1000.0,
                       command_timeout=0.5, quantize=True, initial_positions=[0.1, 0.0, 0.0, 0.0])
    states = bus.wait_steps(20)
    assert states[-1].effort[0] == pytest.approx(KT * 372 * LSB, rel=1e-12)   # 1.000 A -> 372 LSB
    step = 2 * math.pi / 4096
    q = positions(states)
    np.testing.assert_allclose(q / step, np.rint(q / step), atol=1e-9)
    vstep = 0.229 * 2 * math.pi / 60
    dq = np.array([m.velocity for m in states])
    np.testing.assert_allclose(dq / vstep, np.rint(dq / vstep), atol=1e-9)
    assert states[0].position[0] == pytest.approx(round(0.1 / step) * step, abs=1e-12)


def test_goal_effort_converted_to_current_with_the_torque_constant(driver):
    proc, bus = driver(lambda m: ("effort", [1.0, 0.0, 0.0, 0.0]), mode="lockstep", rate=1000.0,
                       command_timeout=0.5, torque_constant=2.0, diagnostics_rate=20.0)
    states = bus.wait_steps(5)
    assert states[-1].effort[0] == pytest.approx(1.0, rel=1e-12)             # k_t × (1.0 / k_t)
    d = bus.diag(lambda d: float(d["omx_driver: joint1"]["goal_current_a"]) != 0.0)
    assert float(d["omx_driver: joint1"]["goal_current_a"]) == pytest.approx(0.5, rel=1e-12)
    assert d["omx_driver: joint1"]["goal_current_raw"] == str(round(0.5 / LSB))   # 186


def test_bus_watchdog_trips_within_one_period_of_its_window(driver):
    """bus_watchdog 5 = 100 ms: answered for 20 samples at 100 Hz, then silent (the lockstep driver advances
    every command_timeout with the held goal) -> goal current 0 at t_last + 100 ms, within one period. Each answer
    carries its own current (0.2 A + k mA), so the last *accepted* write is read from the states themselves (an
    answer later than command_timeout on a loaded host is rejected as stale and never shows)."""
    answered = []

    def answer(m):
        if len(answered) < 20:
            answered.append(stamp_to_ns(m.header.stamp))
            return "current", [0.2 + 1e-3 * len(answered), 0.0, 0.0, 0.0]
        return None
    rate = 100.0
    proc, bus = driver(answer, mode="lockstep", rate=rate, command_timeout=0.1, bus_watchdog=5,
                       diagnostics_rate=20.0)
    assert bus.probe.wait_until(lambda: len(bus.unique()) >= 35, 30.0)
    states = bus.unique()
    t, e = stamps(states), efforts(states)[:, 0]
    cut = int(np.argmax((np.arange(len(e)) > 0) & (e == 0.0)))
    last_value = e[cut - 1]                                      # the last write in force
    assert min(abs(last_value - KT * (0.2 + 1e-3 * k)) for k in range(1, 21)) < 1e-12   # one of the answers
    t_last = t[int(np.argmax(e == last_value)) - 1]              # the state that write answered
    assert t_last in answered and t_last >= answered[10]         # most answers were in time
    trip = t[cut]
    assert t_last + 100_000_000 <= trip <= t_last + 100_000_000 + int(1e9 / rate)
    before = e[(t > t_last) & (t < t_last + 100_000_000)]
    assert before.size == 9 and np.all(before == last_value)    # ZOH until then
    d = bus.diag(lambda d: d["omx_driver: joint1"]["bus_watchdog"] == "-1")
    assert d["omx_driver: joint1"]["_level"] == 1                                      # WARN
    # refused until re-armed
    bus.send("current", [0.2, 0.0, 0.0, 0.0], bus.latest().header.stamp)
    bus.diag(lambda d: int(d["omx_driver: bus"].get("rejected: refused by bus watchdog", 0)) >= 1)
    assert bus.latest().effort[0] == 0.0
    response = bus.call(SetBool, "/omx_driver/torque_enable", SetBool.Request(data=True))
    assert response.success and "re-armed" in response.message
    bus.diag(lambda d: d["omx_driver: joint1"]["bus_watchdog"] == "5")
    bus.answer = lambda m: ("current", [0.2, 0.0, 0.0, 0.0])
    bus.send("current", [0.2, 0.0, 0.0, 0.0], bus.latest().header.stamp)
    assert bus.probe.wait_until(lambda: bus.latest().effort[0] == pytest.approx(KT * 0.2), 5.0)


def test_overload_sets_hardware_error_bit_5_and_turns_the_torque_off(driver):
    # held at a (low) Current Limit of 0.05 A for overload_time = 0.2 s
    proc, bus = driver(lambda m: ("current", [1.0, 0.0, 0.0, 0.0]), mode="lockstep", rate=500.0,
                       command_timeout=0.5, current_limit=0.05, overload_time=0.2, diagnostics_rate=20.0)
    states = bus.wait_steps(150)
    t, e = stamps(states), efforts(states)[:, 0]
    off = t[1:][np.argmax(e[1:] == 0.0)]                        # first zero after the first command
    assert e[0] == 0.0 and e[1] == pytest.approx(KT * 0.05)
    assert off == 200_000_000                                   # 0.2 s at the limit after the write at t = 0
    d = bus.diag(lambda d: d["omx_driver: joint1"]["hardware_error_status"] == "32")
    assert d["omx_driver: joint1"]["_level"] == 2 and "overload" in d["omx_driver: joint1"]["_message"]
    assert d["omx_driver: joint2"]["hardware_error_status"] == "0"
    response = bus.call(SetBool, "/omx_driver/torque_enable", SetBool.Request(data=True))
    assert not response.success and "reboot" in response.message


def test_reboot_clears_the_overload_and_restores_torque(driver):
    holding = {"goal": [1.0, 0.0, 0.0, 0.0]}
    proc, bus = driver(lambda m: ("current", holding["goal"]), mode="lockstep", rate=500.0, command_timeout=0.5,
                       current_limit=0.05, overload_time=0.05, diagnostics_rate=20.0)
    bus.diag(lambda d: d["omx_driver: joint1"]["hardware_error_status"] == "32")
    holding["goal"] = [0.02, 0.0, 0.0, 0.0]                      # below the limit from now on
    response = bus.call(Trigger, "/omx_driver/reboot", Trigger.Request())
    assert response.success and "0x20" in response.message
    bus.diag(lambda d: d["omx_driver: joint1"]["hardware_error_status"] == "0"
             and d["omx_driver: joint1"]["torque_enable"] == "True")
    assert bus.probe.wait_until(lambda: bus.latest().effort[0] == pytest.approx(KT * 0.02), 5.0)


def test_dc_motor_current_step_settles_with_the_circuit_time_constant(driver, tmp_path):
    """Seed 001 eqs. (1), (33): I(t) = β I*/(R_a+β) (1 − e^{−t/τ}), τ = L/(R_a+β). A servo YAML with a slow
    circuit (L = 50 mH, β = 5 Ω -> τ = 4.89 ms) and negligible back-EMF makes τ visible at 1 kHz."""
    spec = yaml.safe_load(config_path("servos", "xm430_w350.yaml").read_text())
    spec["dc_motor"].update(inductance_h=0.05, current_loop_gain_ohm=5.0, back_emf_v_s_per_rad=1e-4,
                            saturate_voltage=False)
    path = tmp_path / "slow_servo.yaml"
    path.write_text(yaml.safe_dump(spec))
    r, ind, beta = spec["dc_motor"]["resistance_ohm"], 0.05, 5.0
    tau = ind / (r + beta)
    goal = 0.1
    proc, bus = driver(lambda m: ("current", [goal, 0.0, 0.0, 0.0]), mode="lockstep", rate=1000.0,
                       command_timeout=0.5, motor_model="dc_motor", servo_config=str(path))
    states = bus.wait_steps(40)[:40]
    t = stamps(states) * 1e-9
    current = efforts(states)[:, 0] / KT
    i_ss = beta * goal / (r + beta)
    assert current[0] == 0.0 and current[-1] == pytest.approx(i_ss, rel=1e-3)
    use = (t > 0) & (t <= 4 * tau)
    fit = -1.0 / np.polyfit(t[use], np.log(1.0 - current[use] / i_ss), 1)[0]
    assert fit == pytest.approx(tau, rel=0.05)


# ------------------------------------------------------------------------------------- bad input
def _bad_input_case(bus, kind, msg, reason):
    """Valid command first, then the bad one answering the pending state: rejected, counted, warned, and the
    valid command stays in force (the state after the timeout still carries its torque)."""
    bus.send("current", [0.3, 0.0, 0.0, 0.0], bus.latest().header.stamp)
    assert bus.probe.wait_until(lambda: bus.latest().effort[0] == pytest.approx(KT * 0.3), 5.0)
    before = len(bus.unique())
    msg.header.stamp = bus.latest().header.stamp
    bus.send_raw(kind, msg)
    d = bus.diag(lambda d: int(d["omx_driver: bus"].get(f"rejected: {reason}", 0)) >= 1)
    assert bus.probe.wait_until(lambda: len(bus.unique()) > before, 5.0)      # advanced by the timeout
    assert bus.latest().effort[0] == pytest.approx(KT * 0.3)                   # last valid in force
    return d


def _js(names, effort):
    msg = JointState()
    msg.name = list(names)
    msg.effort = [float(v) for v in effort]
    return msg


BAD_INPUTS = {
    "nan": ("current", _js(NAMES, [math.nan, 0, 0, 0]), "NaN or inf value"),
    "inf": ("effort", _js(NAMES, [0, math.inf, 0, 0]), "NaN or inf value"),
    # an unknown name is ignored (issue 13: extra joints), so a foreign one in place of ours leaves ours missing
    "foreign_name": ("current", _js(["joint1", "joint2", "joint3", "wrist"], [0, 0, 0, 0]), "missing joint name"),
    "missing_name": ("current", _js(["joint1", "joint2", "joint3"], [0, 0, 0]), "missing joint name"),
    "duplicate_name": ("effort", _js(["joint1", "joint1", "joint3", "joint4"], [0, 0, 0, 0]),
                       "duplicate joint name"),
    "length_mismatch": ("current", _js(NAMES, [0, 0, 0]), "length mismatch"),
    "empty": ("current", _js([], []), "empty message"),
    "absurd_magnitude": ("current", _js(NAMES, [1e6, 0, 0, 0]), "absurd magnitude"),
}


def test_command_with_an_extra_joint_is_used_by_name(lockstep_bus):
    """Issue 13: a goal_current that also names a joint this bus does not have (a gripper), in another order, is
    used for the bus's joints by name: joint1's 0.25 A acts, the extra value is ignored."""
    proc, bus = lockstep_bus
    msg = _js(["gripper_left_joint", "joint4", "joint3", "joint2", "joint1"], [9.0, 0.0, 0.0, 0.0, 0.25])
    msg.header.stamp = bus.latest().header.stamp
    bus.send_raw("current", msg)
    assert bus.probe.wait_until(lambda: bus.latest().effort[0] == pytest.approx(KT * 0.25), 5.0)
    assert list(bus.latest().effort[1:]) == [0.0, 0.0, 0.0]


def test_unreadable_command_bytes_rejected_counted_and_warned(lockstep_bus):
    """goal_current is read as bytes (omx_control.ros.wire): bytes no JointState reader accepts are
    rejected as "unreadable bytes" and the last valid command stays in force."""
    proc, bus = lockstep_bus
    bus.send("current", [0.3, 0.0, 0.0, 0.0], bus.latest().header.stamp)
    assert bus.probe.wait_until(lambda: bus.latest().effort[0] == pytest.approx(KT * 0.3), 5.0)
    bus.send_raw("current", b"\x00\x01\x00\x00" + b"\xff" * 40)
    bus.diag(lambda d: int(d["omx_driver: bus"].get("rejected: unreadable bytes", 0)) == 1)
    assert bus.probe.wait_until(lambda: "goal_current rejected: unreadable bytes" in proc.stderr, 5.0), proc.stderr
    assert bus.latest().effort[0] == pytest.approx(KT * 0.3)


@pytest.fixture
def lockstep_bus(driver):
    proc, bus = driver(None, mode="lockstep", rate=1000.0, command_timeout=0.2, diagnostics_rate=20.0)
    yield proc, bus
    assert proc.running                                          # never crashed on input


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_command_rejected_counted_and_warned(lockstep_bus, case):
    proc, bus = lockstep_bus
    kind, msg, reason = BAD_INPUTS[case]
    d = _bad_input_case(bus, kind, msg, reason)
    assert int(d["omx_driver: bus"]["rejected_commands"]) >= 1
    assert bus.probe.wait_until(lambda: reason in proc.stderr, 5.0), proc.stderr       # throttled warning


# ------------------------------------------------------------------------------------- the process
@pytest.mark.parametrize("bad, message", [
    ({"rate": -5.0}, "rate"),
    ({"robot": "no_such_robot"}, "unknown robot"),
    ({"initial_positions": [0.0, 1.0]}, "initial_positions"),
    ({"mode": "fast"}, "mode"),
    ({"motor_model": "stepper"}, "motor_model"),
    ({"bus_watchdog": 200}, "bus_watchdog"),
])
def test_bad_parameter_exits_2_with_one_error_line(launch, bad, message):
    proc = launch("omx_driver", *params(**bad))
    assert proc.wait(30) == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("omx_driver: error:") and message in lines[0], proc.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly_with_exit_0(driver, sig):
    proc, bus = driver(None, mode="realtime", rate=200.0)
    assert proc.stop(sig=sig) == 0
    assert "Traceback" not in proc.stderr


def test_realtime_mode_publishes_at_the_rate_and_reports_timing(driver):
    """Realtime at 200 Hz: stamps on a 5 ms grid of wall-clock sample times (not publish times),
    and timing diagnostics that add up: the periods scheduled since start are the ticks published plus the
    periods missed, jitter mean <= p99 <= max. (How late ticks are on this machine is bench_driver's figure.)"""
    proc, bus = driver(None, mode="realtime", rate=200.0, diagnostics_rate=10.0)
    states = bus.wait_steps(100, timeout=30.0)
    t = stamps(states)
    assert np.all(np.diff(t) % 5_000_000 == 0)                   # the 5 ms grid from the driver's start
    assert abs(t[-1] - time.time_ns()) < 2_000_000_000                          # wall-clock sample times
    d = bus.diag(lambda d: int(d["omx_driver: bus"].get("ticks", 0)) >= 100)["omx_driver: bus"]
    ticks, missed, fraction = int(d["ticks"]), int(d["missed_periods"]), float(d["missed_fraction"])
    assert missed >= 0 and fraction == pytest.approx(missed / (ticks + missed), abs=1e-12)
    mean, p99, worst = (float(d[k]) for k in ("jitter_mean_s", "jitter_p99_s", "jitter_max_s"))
    assert 0.0 <= mean <= worst and 0.0 < p99 <= worst < 60.0     # percentiles are clipped to the max seen


def test_realtime_mode_holds_the_latest_command(driver):
    """Realtime: any (here unstamped) valid command is applied from the next period on and held (ZOH)."""
    proc, bus = driver(None, mode="realtime", rate=200.0)
    bus.send("current", [0.25, 0.0, 0.0, 0.0], states_stamp(0))
    assert bus.probe.wait_until(lambda: bus.latest().effort[0] == pytest.approx(KT * 0.25), 5.0)
    count = len(bus.unique())
    assert bus.probe.wait_until(lambda: len(bus.unique()) >= count + 40, 5.0)    # 0.2 s later: still held
    assert all(m.effort[0] == pytest.approx(KT * 0.25) for m in bus.unique()[count:])


def test_realtime_answer_latency_is_measured_and_reset_on_request(driver):
    """Realtime: each state answered with its stamp -> diagnostics give the answer latency (command arrival at
    the driver − sample time) and the unanswered fraction; ~/reset_statistics starts them again."""
    proc, bus = driver(lambda m: ("current", [0.0] * 4), mode="realtime", rate=200.0, diagnostics_rate=10.0)
    bus.diag(lambda d: int(d["omx_driver: bus"].get("answered_samples", 0)) >= 1, timeout=20.0)
    # the states published before the probe's answers were matched stay unanswered (start-up, up to seconds on a
    # loaded machine): count from now on
    assert bus.call(Trigger, "/omx_driver/reset_statistics", Trigger.Request()).success
    bus.diagnostics.clear()
    d = bus.diag(lambda d: int(d["omx_driver: bus"].get("answered_samples", 0)) >= 100, timeout=20.0)
    s = {k: float(v) for k, v in d["omx_driver: bus"].items() if k.startswith(("answer_", "unanswered", "late"))}
    answered, ticks = int(d["omx_driver: bus"]["answered_samples"]), int(d["omx_driver: bus"]["ticks"])
    # invariants (the figures themselves are bench_driver's: a loaded host once left 82 % unanswered here)
    assert 0.0 < s["answer_latency_p50_s"] <= s["answer_latency_p99_s"] <= s["answer_latency_max_s"]
    assert s["answer_latency_max_s"] < 60.0                      # latency = arrival - sample time, both wall clock
    assert 0 <= s["late_answers"] <= answered <= ticks + 1       # at most one answer counted per published sample
    assert s["unanswered_fraction"] == pytest.approx(max(0.0, 1.0 - answered / ticks), abs=1e-12)
    reply = bus.call(Trigger, "/omx_driver/reset_statistics", Trigger.Request())
    assert reply.success, reply.message
    count = int(d["omx_driver: bus"]["answered_samples"])
    after = bus.diag(lambda d: 0 < int(d["omx_driver: bus"]["answered_samples"]) < count // 2)
    assert int(after["omx_driver: bus"]["ticks"]) < count // 2


def test_payload_parameter_loads_the_plant(driver):
    """payload 0.3 kg at the end effector, commands = the nominal (payload-free) G(q): the arm sags."""
    def nominal(m):
        return "effort", ROBOT.gravity(np.array(m.position))
    proc, bus = driver(nominal, mode="lockstep", rate=1000.0, command_timeout=0.5, initial_positions=Q_START,
                       payload=0.3)
    q = positions(bus.wait_steps(200)[:200])
    sag = np.max(np.abs(q[-1] - Q_START))
    heavy = ROBOT.with_payload(0.3)
    # first-sample check against the model: q̈(0) = M_p⁻¹ (G(q0) − G_p(q0)) with the payload model
    ddq0 = heavy.forward_dynamics(np.array(Q_START), np.zeros(4), ROBOT.gravity(np.array(Q_START)))
    assert q[1] - Q_START == pytest.approx(0.5 * ddq0 * 1e-6, rel=0.02, abs=1e-12)
    assert sag > 1e-3


def test_realtime_priority_is_applied_where_the_machine_allows_it_and_reported_refused_elsewhere(driver):
    """realtime_priority 10 (runtime.set_realtime_priority): on a machine that grants SCHED_FIFO (asked in a child
    first) every thread of the driver process runs SCHED_FIFO at priority 10 (read back from the kernel) and the
    driver says so; where it is refused, diagnostics say "refused" with the reason and the driver runs on at normal
    scheduling. Either way it keeps publishing."""
    proc, bus = driver(None, mode="realtime", rate=500.0, realtime_priority=10, diagnostics_rate=10.0)
    d = bus.diag(lambda d: "realtime_priority" in d["omx_driver: bus"])
    status = d["omx_driver: bus"]["realtime_priority"]
    from conftest import fifo_allowed, thread_policies
    if fifo_allowed():
        assert status == "10 (SCHED_FIFO)", status
        assert thread_policies(proc.pid) == {(os.SCHED_FIFO, 10)}     # every thread: the executor's and DDS's
    else:
        assert status.startswith("10 refused (") and ": normal scheduling; slice" in status, status
        assert thread_policies(proc.pid) == {(os.SCHED_OTHER, 0)}
        assert bus.probe.wait_until(lambda: "realtime_priority refused" in proc.stderr, 5.0), proc.stderr
    count = len(bus.unique())
    assert bus.probe.wait_until(lambda: len(bus.unique()) >= count + 100, 10.0)   # and it keeps publishing


def test_realtime_at_normal_scheduling_runs_every_thread_with_the_time_slice(driver):
    """realtime_priority 0 (config/driver.yaml): normal scheduling with the default time_slice 0.5 ms
    (runtime.set_scheduling, issue 11) on every thread of the driver, read from the kernel where it honours it
    (Linux >= 6.12), and the diagnostics say so; the policy stays SCHED_OTHER; large allocations are kept on the
    heap (scheduling.keep_large_allocations, through run_node)."""
    proc, bus = driver(None, mode="realtime", rate=500.0, diagnostics_rate=10.0)
    info = bus.diag(lambda d: "realtime_priority" in d["omx_driver: bus"])["omx_driver: bus"]
    status = info["realtime_priority"]
    assert info["allocator"] == "heap up to 32 MiB"
    from conftest import custom_slices_supported, thread_policies, thread_slices
    assert thread_policies(proc.pid) == {(os.SCHED_OTHER, 0)}
    if custom_slices_supported():
        assert status == "0 (normal scheduling); slice 0.5 ms"
        assert thread_slices(proc.pid) == {500_000}
    else:
        assert status.startswith("0 (normal scheduling); slice not honoured ("), status


@pytest.mark.parametrize("settings", [dict(substeps=1), dict(substeps=8), dict(friction=True)],
                         ids=["substeps1", "substeps8", "friction"])
def test_plant_settings_reach_the_node_states_equal_the_plant_run_in_process(driver, settings):
    """`substeps` and `friction` through the node: 300 lockstep samples at 1 kHz of an arm driven by a fixed
    current (0.3 A on joint1, zero elsewhere: joint1 swings, the others fall) equal, bit for bit, the same Plant
    (omx_sim_driver.plant) stepped in this process with those settings; and they differ from the default plant's
    run (auto substeps 2, no friction) by more than round-off, so a node ignoring the setting fails here."""
    from omx_sim_driver.driver import auto_substeps
    from omx_sim_driver.plant import Plant
    from omx_sim_driver.servo import ServoBank, load_servo_params
    current = [0.3, 0.0, 0.0, 0.0]
    proc, bus = driver(lambda m: ("current", current), mode="lockstep", rate=1000.0, command_timeout=1.0,
                       initial_positions=Q_START, **settings)
    states = bus.wait_steps(300)[:300]

    def in_process(substeps, friction):
        servos = ServoBank(load_servo_params("xm430_w350"), (4,), motor_model="ideal")
        plant = Plant(ROBOT, servos, rate_hz=1000.0, substeps=substeps, q0=np.array(Q_START), friction=friction)
        q = [plant.q.copy()]
        for _ in range(299):
            plant.step(np.array(current))
            q.append(plant.q.copy())
        return np.array(q)
    expected = in_process(settings.get("substeps", auto_substeps(1000.0)), settings.get("friction", False))
    default = in_process(auto_substeps(1000.0), False)
    np.testing.assert_array_equal(positions(states), expected)
    assert np.abs(expected - default).max() > 1e-12


def test_torque_enable_false_zero_effort_and_one_warning(driver):
    """~/torque_enable false (Torque Enable, addr 64 = 0): the goal writes are still taken but no current flows
    (effort 0 in every later state while commands keep coming), the joints' diagnostics say "torque disabled"
    (WARN), and one warning says commands arrive while the torque is off; true again -> the command acts again."""
    proc, bus = driver(lambda m: ("current", [0.3, 0.0, 0.0, 0.0]), mode="lockstep", rate=1000.0,
                       command_timeout=0.5, diagnostics_rate=20.0)
    assert bus.probe.wait_until(lambda: bus.latest().effort[0] == pytest.approx(KT * 0.3), 5.0)
    response = bus.call(SetBool, "/omx_driver/torque_enable", SetBool.Request(data=False))
    assert response.success and response.message == "torque disabled"
    assert bus.probe.wait_until(lambda: bus.latest().effort[0] == 0.0, 5.0)
    count = len(bus.unique())
    assert bus.probe.wait_until(lambda: len(bus.unique()) >= count + 1500, 30.0)   # 1.5 s of answered samples
    assert np.all(efforts(bus.unique()[count:]) == 0.0)
    d = bus.diag(lambda d: d["omx_driver: joint1"]["torque_enable"] == "False")
    assert d["omx_driver: joint1"]["_level"] == 1 and d["omx_driver: joint1"]["_message"] == "torque disabled"
    assert bus.probe.wait_until(lambda: "received while the torque is off" in proc.stderr, 5.0), proc.stderr
    assert proc.stderr.count("received while the torque is off") == 1          # one warning, not one per command
    assert bus.call(SetBool, "/omx_driver/torque_enable", SetBool.Request(data=True)).success
    assert bus.probe.wait_until(lambda: bus.latest().effort[0] == pytest.approx(KT * 0.3), 5.0)


def test_spin_wait_reaches_the_realtime_node_at_most_half_a_period(driver):
    """`spin_wait` (realtime busy-wait before each sample) as the node applies it: 0.002 s at 500 Hz is capped at
    half the 2 ms period (diagnostics spin_wait_s 0.001), 0 means sleep only; both publish on the period grid."""
    for value, effect in ((0.002, 0.001), (0.0, 0.0)):
        proc, bus = driver(None, mode="realtime", rate=500.0, spin_wait=value, diagnostics_rate=10.0)
        d = bus.diag(lambda d: "spin_wait_s" in d["omx_driver: bus"])
        assert float(d["omx_driver: bus"]["spin_wait_s"]) == pytest.approx(effect, abs=1e-12)
        t = stamps(bus.wait_steps(50, timeout=30.0))
        assert np.all(np.diff(t) % 2_000_000 == 0)
        assert proc.stop() == 0
        bus.states.clear()
        bus.diagnostics.clear()


# ------------------------------------------------------------------------------------- stalls (issue 11)
@pytest.mark.parametrize("stall_s", [0.3, 1.0])
def test_realtime_samples_return_to_the_wall_clock_after_the_driver_stalls(launch, stall_s):
    """Issue 11: the driver process is stopped (SIGSTOP) for stall_s, then resumed. Within 10 ms of resuming an
    outside subscriber again receives states at most 5 ms old (age = arrival − stamp, both wall clock), later
    ones stay fresh, and the driver counts the missed periods (the skipped ones beyond its 20 ms catch-up too).
    Before the fix the stamps stayed ~stall − 50 ms behind wall time for good. (Bounds: 50 ms, then a median of
    5 ms over 50-600 ms after resuming and over its last 100 ms: room for a loaded shared host; quiet runs measure
    2.5-4 ms and < 1 ms, printed; the issue's figures are bench_loop_stress's.)"""
    from conftest import Probe
    proc = launch("omx_driver", *params(mode="realtime", rate=1000.0, diagnostics_rate=10.0))
    probe = Probe("stall_probe", executor="events")
    try:
        arrivals = []                                    # (arrival ns, stamp ns), wall clock
        from rclpy.qos import QoSProfile, ReliabilityPolicy   # best effort: a reliable reader would hold later
        probe.node.create_subscription(                       # samples back behind one lost under load
            JointState, "joint_states", lambda m: arrivals.append((time.time_ns(), stamp_to_ns(m.header.stamp))),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
        diagnostics = probe.collect("diagnostics", DiagnosticArray)
        assert probe.wait_until(lambda: len(arrivals) > 500, 60.0), proc.stderr
        missed_before = _bus_value(diagnostics, "missed_periods", probe)
        proc.send_signal(signal.SIGSTOP)
        time.sleep(stall_s)
        resumed = time.time_ns()
        proc.send_signal(signal.SIGCONT)
        assert probe.wait_until(lambda: arrivals[-1][0] > resumed + 600_000_000, 10.0)
        after = np.array([a for a in list(arrivals) if a[0] >= resumed], dtype=np.int64)
        age_ms = (after[:, 0] - after[:, 1]) * 1e-6
        since_ms = (after[:, 0] - resumed) * 1e-6
        first_fresh = since_ms[np.argmax(age_ms <= 5.0)] if (age_ms <= 5.0).any() else np.inf
        print(f"stall {stall_s} s: first state after resuming {since_ms[0]:.2f} ms, age {age_ms[0]:.2f} ms; "
              f"first <= 5 ms old at {first_fresh:.2f} ms; ages after 10 ms: p50 "
              f"{np.median(age_ms[since_ms > 10]):.3f} ms, max {age_ms[since_ms > 10].max():.2f} ms")
        assert first_fresh <= 50.0          # the 10 ms, with room for a loaded host (quiet: 2.5-4 ms)
        # the defect was "behind for good" (a constant offset): the window's median age, and that of its last 100 ms,
        # are fresh; no wall-clock percentile bound (one ~120 ms hiccup of a shared host put CI's p99 at 116 ms)
        window = (since_ms > 50.0) & (since_ms < 600.0)
        later, last = age_ms[window], age_ms[window & (since_ms >= 500.0)]
        assert later.size > 400 and np.median(later) < 5.0
        assert last.size > 50 and np.median(last) < 5.0
        missed = _bus_value(diagnostics, "missed_periods", probe,
                            lambda v: v >= missed_before + 0.9 * stall_s * 1000)
        skipped = _bus_value(diagnostics, "skipped_periods", probe)
        assert missed - missed_before >= 0.9 * stall_s * 1000
        assert skipped >= 0.9 * stall_s * 1000 - 20
    finally:
        probe.close()
    assert proc.stop() == 0


def _bus_value(diagnostics, key, probe, condition=lambda v: True, timeout=10.0):
    """The latest value of `key` in the driver's bus status (diagnostics collected by a probe), as a number,
    once `condition(value)` holds."""
    def value():
        for array in reversed(list(diagnostics)):
            for status in array.status:
                if status.name.endswith(": bus"):
                    values = {kv.key: kv.value for kv in status.values}
                    if key in values:
                        return float(values[key])
        return None
    assert probe.wait_until(lambda: value() is not None and condition(value()), timeout), (key, value())
    return value()


def test_realtime_diagnostics_wait_for_the_next_applied_command_while_commands_come():
    """Issue 11, the loop's thread: the diagnostics timer's work (~0.25 ms) goes through `runtime.DeferredWork`. In
    realtime, with a command that answered a sample within DEFER_MAX_S (20 ms), it runs right after the next
    applied one (its period integrated ahead); before any command, or 20 ms after the last, at once."""
    import rclpy

    from omx_control.ros.runtime import DEFER_MAX_S
    from omx_control.ros.wire import Sample
    from omx_sim_driver.node import DriverNode
    rclpy.init(args=["--ros-args", "-p", "mode:=realtime", "-p", "rate:=1000.0", "-p", "time_slice:=0.0"],
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = None
    try:
        node = DriverNode()
        events = []
        node.publish_diagnostics = lambda: events.append("diagnostics")
        node.deferred.request(node.publish_diagnostics)
        assert events == ["diagnostics"]                 # no clock, no command yet: at once
        for _ in range(3):
            node.on_spin()                               # the third spin starts the sample clock
        assert node.scheduler is not None
        zero, empty = np.zeros(4), np.zeros(0)

        def answer():
            sec, nanosec = divmod(node.core.published_stamp_ns, 1_000_000_000)
            node._command("current", Sample(sec, nanosec, "", NAMES, empty, empty, zero))
            events.append("command")

        answer()
        events.clear()
        node._applied_ns = time.monotonic_ns()                   # (not a stall of the test process between)
        node.deferred.request(node.publish_diagnostics)
        node.deferred.request(node.publish_diagnostics)
        assert events == []                              # a command answered just now: waits
        node.on_tick(node.scheduler.next_deadline_ns)    # the next sample
        answer()
        assert events == ["diagnostics", "command"]      # right after the command was applied, once
        node._applied_ns -= int(1.5 * DEFER_MAX_S * 1e9)
        events.clear()
        node.deferred.request(node.publish_diagnostics)
        assert events == ["diagnostics"]                 # no command for 30 ms: at once
    finally:
        if node is not None:     # also after a failure: a node left in the graph would answer no later test
            node.destroy_node()
        rclpy.shutdown()


def test_realtime_command_arriving_during_the_busy_wait_answers_its_sample():
    """Issue 11, the first answer within one period: a command that reaches the realtime driver while it busy-waits
    the last `spin_wait` before the next sample is taken there (`JointStateSubscription.poll`) and answers the
    sample it was stamped for: that sample counts as answered (latency < one period) and the next period is
    integrated with it, so the sample after carries its current. Without the poll the command waited for the
    executor after the tick (a period late, or, as here with no executor, never). 50 Hz and spin_wait 10 ms (its
    largest, half a period), so that the command is certainly waiting in the busy-wait; no executor: only the poll
    can take it."""
    import rclpy

    from omx_control.ros.runtime import NEWEST_QOS
    from omx_sim_driver.node import DriverNode
    rclpy.init(args=["--ros-args", "-p", "mode:=realtime", "-p", "rate:=50.0", "-p", "spin_wait:=0.01",
                     "-p", "time_slice:=0.0", "-p", "quantize:=false"],
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = commander = None
    try:
        node = DriverNode()
        commander = rclpy.create_node("test_busy_wait_commander")
        pub = commander.create_publisher(JointState, "goal_current", NEWEST_QOS)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert pub.get_subscription_count() >= 1
        for _ in range(3):
            node.on_spin()                               # the third spin starts the sample clock: sample 0 out
        assert node.scheduler is not None and node.latency.answers == 0
        msg = JointState(name=list(NAMES), effort=[0.25, 0.0, 0.0, 0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(node.core.published_stamp_ns, 1_000_000_000)
        pub.publish(msg)
        # into the busy-wait (the last 10 ms of the 20 ms period) with the command delivered to the reader meanwhile
        while time.monotonic_ns() < node.scheduler.next_deadline_ns - 7_000_000:
            time.sleep(0.001)
        node.on_spin()                                   # busy-waits to the sample time, polling; then sample 1
        assert node.latency.answers == 1, node.latency.stats(2)
        assert node.latency.first_ns < node.core.period_ns
        assert node.core.accepted == 1
        _stamp, _q, _dq, effort = node.core.sample()
        assert effort[0] == pytest.approx(0.25 * node.core.k_t[0], rel=1e-6)   # sample 1: the command in force
    finally:
        for n in (commander, node):
            if n is not None:
                n.destroy_node()
        rclpy.shutdown()
