"""`omx_demo`: the main job (issue 9) — tune, run the loop as processes, record, analyse, compare.

    omx_demo [--gains FILE] [--criterion ise] [--out demo_out] [--population 100] [--generations 90]

Stages, one progress line each on stderr:
1. tune: `omx_tuner --criterion C` (seed 000's GA at the paper's settings) writes OUT/tuned_C.yaml and its JSON
   sidecar (the predicted indices). `--gains FILE` skips this stage (its sidecar FILE.json, if any, is the
   prediction).
2. start: `omx_driver` (lockstep, 4 kHz, ideal motor: seed 000's setting), `omx_controller --params-file` the
   gains, and `omx_recorder -o OUT/bag` as processes; waits until each is up (the recorder records
   joint_states and reference; `goal` from its first, latched, publisher).
3. step: seed 000's π/4 step (DESIGN §7: q = 0 → (π/4, −π/4, −π/4, −π/4) rad) sent with `omx_goal --wait`; recorded
   until 2 s of sample time (the driver's `clock`) after it.
4. stop: SIGINT to the recorder (a complete bag), the controller and the driver; each must exit 0.
5. analyse: `omx_control.bags.analyze` on the bag over t ∈ [t0, t0 + 1 s] (the window of Table IV), one table —
   the tuner's prediction, the measurement from the bag and the paper's Table IV row — and OUT/step.png.

Every process runs on the caller's ROS_DOMAIN_ID when it is set, else on a free domain id held for the run
(`omx_control.domains`: the loop is not disturbed by, and does not disturb, another ROS graph on this host);
discovery is limited to localhost unless ROS_AUTOMATIC_DISCOVERY_RANGE is set. Exit status: 0; 1 when a stage
fails (it says which and why, and stops the processes it started); 2 on bad arguments or an existing OUT/bag; 130
on Ctrl-C or SIGTERM (processes stopped).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from omx_control.cli.args import OneLineParser, sigterm_as_ctrl_c, signals_held

PROGRAM = "omx_demo"
STEP = (math.pi / 4, -math.pi / 4, -math.pi / 4, -math.pi / 4)   # rad, URDF angles (DESIGN §7)
RECORD_AFTER_STEP_S = 2.0          # s of sample time recorded after the step
TABLE4_WINDOW_S = 1.0              # seed 000: t ∈ [0, 1] s
COMPARED = ("IAE", "ISE", "ITAE", "ITSE", "L", "ONI", "J0")


class StageError(RuntimeError):
    """A stage failed: `stage` names it, the message says why."""

    def __init__(self, stage: str, message: str):
        super().__init__(message)
        self.stage = stage


class Child:
    """One process of the demo (`python -m MODULE ARGS`), its stderr and stdout kept in OUT/logs/NAME.*.log."""

    def __init__(self, name: str, module: str, args, logs: Path, env: dict):
        self.name = name
        logs.mkdir(parents=True, exist_ok=True)
        self.out_path, self.err_path = logs / f"{name}.stdout.log", logs / f"{name}.stderr.log"
        self._out, self._err = open(self.out_path, "wb"), open(self.err_path, "wb")
        self.proc = subprocess.Popen([sys.executable, "-m", module, *map(str, args)], stdout=self._out,
                                     stderr=self._err, stdin=subprocess.DEVNULL, env=env, start_new_session=True)

    def text(self) -> str:
        return self.out_path.read_text(errors="replace") + self.err_path.read_text(errors="replace")

    def wait_for(self, marker: str, timeout: float, stage: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if marker in self.text():
                return
            if self.proc.poll() is not None:
                raise StageError(stage, f"{self.name} exited with {self.proc.returncode}: {self.tail()}")
            time.sleep(0.05)
        raise StageError(stage, f"{self.name} not up after {timeout:g} s (no {marker!r} in its log): {self.tail()}")

    def tail(self, lines: int = 3) -> str:
        text = [line for line in self.text().splitlines() if line.strip()]
        return " | ".join(text[-lines:]) or "(no output)"

    def stop(self, timeout: float = 15.0) -> int:
        """SIGINT, wait, SIGKILL the group if needed; the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5.0)
        self._out.close()
        self._err.close()
        return self.proc.returncode


class SampleClock:
    """The lockstep driver's sample time (its `clock` topic, the stamps of its states) seen from this process: an
    rclpy node of its own, spun by `spin` and `wait_until` (the demo itself has no other ROS work). `step_s`: the
    stamp of the first `reference` seen whose θd is the π/4 step (when the controller took the goal; None before:
    the demo spins while omx_goal runs, so it is seen within a spin of the controller taking it)."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"omx_demo_{os.getpid()}", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        from sensor_msgs.msg import JointState

        self.now_s = None
        self.step_s = None
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(Clock, "clock", self._on_clock, qos)
        self._reference = self.node.create_subscription(JointState, "reference", self._on_reference, qos)

    def _on_clock(self, msg):
        self.now_s = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def _on_reference(self, msg):
        if self.step_s is None and len(msg.position) == len(STEP) and np.allclose(msg.position, STEP, atol=1e-9):
            self.step_s = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            self.node.destroy_subscription(self._reference)      # one is enough: no 4 kHz work from here on

    def spin(self, duration: float = 0.05, until=None) -> bool:
        """Take the waiting messages (clock, reference) for `duration` s of wall time, or until `until()` holds
        (checked after each; returns whether it held). Ctrl-C / SIGTERM meanwhile are raised after the spin, not
        inside rclpy: raised in take_message, a KeyboardInterrupt came out as pybind11's RuntimeError 'Unable to
        convert call argument' (cli.args.signals_held)."""
        deadline = time.monotonic() + duration
        with signals_held():
            while (left := deadline - time.monotonic()) > 0:
                self.executor.spin_once(timeout_sec=left)
                if until is not None and until():
                    return True
        return False

    def wait_until(self, condition, timeout: float) -> bool:
        """Spin until `condition(now_s)` holds (False after `timeout` s of wall time)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.spin(min(0.05, max(deadline - time.monotonic(), 0.0)),
                         until=lambda: self.now_s is not None and condition(self.now_s)):
                return True
        return False

    def wait_after_step(self, seconds: float, timeout: float) -> bool:
        """Spin until the sample clock is `seconds` past `step_s`. Not before the step's reference is seen: one
        message is taken per spin, so a clock message can be taken before the reference of the step, and a window
        counted from anything earlier than the step (the goal's sending: omx_goal's start-up can take over a second
        of sample time) was cut short (a PTL bag ended 0.87 s after its step in CI, 0.92 s here)."""
        return self.wait_until(lambda now: self.step_s is not None and now >= self.step_s + seconds, timeout)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def ros_graph():
    """(environment for the loop's processes, the held domain or None): the caller's ROS_DOMAIN_ID when set, else a
    ROS graph of its own — a lockstep driver that hears another joint_states publisher (a robot, another demo) is
    not this loop (omx_control.domains: a free id in 1-101, held until this process ends); discovery on localhost
    unless ROS_AUTOMATIC_DISCOVERY_RANGE is set."""
    from omx_control.domains import own_ros_graph
    held = own_ros_graph(keep_caller=True)   # + UDPv4, no shared memory (omx_control/ros/transport.py), as the nodes
    return dict(os.environ, PYTHONUNBUFFERED="1"), held


def _progress(stage: str, text: str, started: float) -> None:
    print(f"{PROGRAM}: [{time.monotonic() - started:6.1f} s] {stage}: {text}", file=sys.stderr, flush=True)


def _run(name: str, module: str, args, logs: Path, env: dict, stage: str, timeout: float, meanwhile=None) -> None:
    """Run `python -m module args` to completion as a Child (its output in logs/NAME.*.log), calling `meanwhile()`
    (if given; it should return within ~50 ms) while it runs; StageError with its last line if it fails. Stopped
    like every child (SIGINT, then SIGKILL) on a timeout or an interrupt."""
    child = None
    try:
        with signals_held():                 # started and known, or neither (a held Ctrl-C is raised in here)
            child = Child(name, module, args, logs, env)
        deadline = time.monotonic() + timeout
        while child.proc.poll() is None:
            if time.monotonic() >= deadline:
                raise StageError(stage, f"{module} did not finish within {timeout:g} s")
            meanwhile() if meanwhile is not None else time.sleep(0.05)
    finally:
        if child is not None:
            with signals_held(raise_after=False):
                code = child.stop()
    if code != 0:
        raise StageError(stage, f"{module} exited with {code}: {child.tail(1)}")


def tune(args, out: Path, env: dict, started: float) -> tuple[Path, dict | None]:
    """Stage 1: the gain YAML and the tuner's predicted indices (None when not known)."""
    if args.gains is not None:
        sidecar = Path(f"{args.gains}.json")
        predicted = json.loads(sidecar.read_text()).get("indices") if sidecar.exists() else None
        _progress("tune", f"skipped: gains {args.gains}" + ("" if predicted else " (no sidecar: no prediction)"),
                  started)
        return args.gains, predicted
    path = out / f"tuned_{args.criterion}.yaml"
    _progress("tune", f"omx_tuner --criterion {args.criterion} --population {args.population} --generations "
              f"{args.generations} (seed 000's GA; ~15 s at the paper's settings here)", started)
    _run("tuner", "omx_control.tuner.cli", ["--criterion", args.criterion, "--population", args.population,
                                            "--generations", args.generations, "--output", path, "--no-plot",
                                            "--quiet"], out / "logs", env, "tune", timeout=1800.0)
    predicted = json.loads(Path(f"{path}.json").read_text())["indices"]
    _progress("tune", f"wrote {path} (predicted ISE {predicted['ISE']:.5f})", started)
    return path, predicted


def run_loop(gains: Path, out: Path, env: dict, started: float) -> Path:
    """Stages 2-4: driver + controller + recorder, the step, 2 s recorded, everything stopped cleanly."""
    bag, logs = out / "bag", out / "logs"
    children: list = []

    def start(name: str, module: str, args) -> Child:
        with signals_held():                 # started and known, or neither
            child = Child(name, module, args, logs, env)
            children.append(child)
        return child

    try:
        _progress("start", "omx_driver (lockstep 4 kHz), omx_controller, omx_recorder", started)
        driver = start("driver", "omx_sim_driver.node", ["--ros-args", "-p", "rate:=4000", "-p", "mode:=lockstep",
                                                         "-p", "motor_model:=ideal", "-p", "command_timeout:=2.0"])
        recorder = start("recorder", "omx_control.bags.recorder",
                         ["-o", bag, "--topics", "joint_states", "reference", "goal"])
        controller = start("controller", "omx_control.nodes.controller", ["--ros-args", "--params-file", gains])
        controller.wait_for("ready", 120.0, "start")
        # the recorder subscribes to a topic once it has a publisher (`goal` gets one with omx_goal, latched);
        # the step waits until the states and references are reaching the bag, not just subscribed
        for topic in ("joint_states", "reference"):
            recorder.wait_for(f"receiving /{topic}", 120.0, "start")
        _progress("start", "driver, controller and recorder up", started)

        clock = SampleClock()
        children.append(clock)
        if not clock.wait_until(lambda now: True, 60.0):
            raise StageError("start", "no sample clock from the driver (its `clock` topic) within 60 s")
        _progress("step", "omx_goal joint " + " ".join(f"{x:.4f}" for x in STEP) + " (seed 000's π/4 step)",
                  started)
        _run("goal", "omx_control.nodes.goal", ["joint", *(f"{x:.17g}" for x in STEP), "--wait", "--tolerance",
                                                "1e-3", "--timeout", "120"], logs, env, "step", timeout=180.0,
             meanwhile=clock.spin)
        # --wait returns once settled; record on until 2 s of sample time (the lockstep driver's clock: it runs
        # as fast as the loop answers, faster or slower than the wall clock) after the controller took the goal
        if not clock.wait_after_step(RECORD_AFTER_STEP_S, 300.0):
            seen = "no reference with the step seen" if clock.step_s is None else f"step at {clock.step_s:.3f} s"
            raise StageError("step", f"the sample clock stopped at {clock.now_s:.3f} s, {seen} (driver log: "
                             f"{driver.tail()})")
        _progress("step", f"settled within 1e-3 rad; recorded until {RECORD_AFTER_STEP_S:g} s of sample time after "
                  "the goal", started)
    except BaseException:
        with signals_held(raise_after=False):
            for child in reversed(children):
                child.close() if isinstance(child, SampleClock) else child.stop()
        raise
    clock.close()
    _progress("stop", "SIGINT to recorder, controller, driver", started)
    with signals_held():                     # a Ctrl-C here is answered once all three are stopped
        codes = {child.name: child.stop() for child in (recorder, controller, driver)}
    bad = {name: code for name, code in codes.items() if code != 0}
    if bad:
        raise StageError("stop", "exit status " + ", ".join(f"{n} {c}" for n, c in bad.items())
                         + f" (logs in {logs})")
    return bag


def analyse(bag: Path, predicted: dict | None, criterion: str, out: Path, started: float) -> str:
    """Stage 5: the comparison table (text) and OUT/step.png."""
    from omx_control.bags import analyze
    from omx_control.tuner.report import PAPER_TABLE4

    result = analyze.analyse(bag, window=TABLE4_WINDOW_S)
    steps = [s for s in result["segments"] if np.allclose(s["goal"], STEP, atol=1e-6)]
    if not steps:
        raise StageError("analyse", f"no π/4 step in {bag} (segments: {[s['goal'] for s in result['segments']]})")
    measured = steps[0]["indices"]
    plot = out / "step.png"
    analyze.plot(result, plot)
    paper = PAPER_TABLE4.get(criterion, {})
    rows = [f"seed 000 π/4 step, t in [t0, t0 + {TABLE4_WINDOW_S:g} s], {steps[0]['samples']} samples at 4 kHz "
            f"(lockstep driver + controller over DDS, recorded in {bag})",
            f"{'index':<6} {'tuner predicted':>16} {'measured (bag)':>16} {'meas/pred':>10} "
            f"{'Table IV (' + criterion.upper() + ')':>16} {'meas/paper':>11}"]
    for key in COMPARED:
        value = measured[key]
        want = (predicted or {}).get(key)
        ref = paper.get(key)
        rows.append(f"{key:<6} {_fmt(want):>16} {_fmt(value):>16} {_ratio(value, want):>10} {_fmt(ref):>16} "
                    f"{_ratio(value, ref):>11}")
    joints = steps[0]["joints"]
    rows.append("")
    rows.append(f"{'joint':<7} {'overshoot %':>12} {'settling s':>11} {'ss error rad':>13} {'peak |u| N·m':>13}")
    for name, figures in joints.items():
        rows.append(f"{name:<7} {_fmt(figures['overshoot_pct']):>12} {_fmt(figures['settling_time']):>11} "
                    f"{_fmt(figures['steady_state_error']):>13} {_fmt(figures['peak_torque']):>13}")
    rows.append("")
    rows.append(f"plot: {plot}" if plot.exists() else "plot: not written")
    (out / "demo_result.json").write_text(json.dumps({"predicted": predicted, "measured": measured,
                                                       "paper_table4": paper, "joints": joints}, indent=2,
                                                      default=float))
    _progress("analyse", f"{bag}: ISE {measured['ISE']:.5f}", started)
    return "\n".join(rows)


def _fmt(x) -> str:
    return "-" if x is None or not math.isfinite(float(x)) else f"{float(x):.5g}"


def _ratio(a, b) -> str:
    return "-" if a is None or b in (None, 0.0) else f"{float(a) / float(b):.4f}"


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROGRAM, description=__doc__.splitlines()[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--gains", type=Path, help="a gain params file: skip the tuning stage")
    parser.add_argument("--criterion", default="ise", choices=("iae", "ise", "itae", "itse", "ptl"),
                        help="criterion to tune for and Table IV row to compare with (default ise)")
    parser.add_argument("--out", type=Path, default=Path("demo_out"), help="output directory (default demo_out)")
    parser.add_argument("--population", type=int, default=100, help="GA population (default 100, the paper's)")
    parser.add_argument("--generations", type=int, default=90, help="GA generations (default 90, the paper's)")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.population < 2 or args.generations < 1:
        print(f"{PROGRAM}: error: --population must be >= 2 and --generations >= 1", file=sys.stderr)
        return 2
    if args.gains is not None and not args.gains.is_file():
        print(f"{PROGRAM}: error: --gains {args.gains}: no such file", file=sys.stderr)
        return 2
    if (args.out / "bag").exists():
        print(f"{PROGRAM}: error: {args.out / 'bag'} exists: choose another --out (a bag is never overwritten)",
              file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    env, held = ros_graph()
    _progress("start", f"ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}" + (" (held for this run)" if held else ""),
              time.monotonic())
    started = time.monotonic()
    stage = "tune"
    try:
        with sigterm_as_ctrl_c():
            gains, predicted = tune(args, args.out, env, started)
            stage = "start"
            bag = run_loop(gains, args.out, env, started)
            stage = "analyse"
            print(analyse(bag, predicted, args.criterion, args.out, started), flush=True)
    except StageError as exc:
        print(f"{PROGRAM}: stage {exc.stage} failed: {exc}", file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        print(f"{PROGRAM}: interrupted in stage {stage} (processes stopped)", file=sys.stderr, flush=True)
        return 130
    _progress("done", f"outputs in {args.out}", started)
    return 0


if __name__ == "__main__":
    sys.exit(main())
