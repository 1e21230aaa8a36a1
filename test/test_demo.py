"""`omx_demo`, the main job (issue 9): tune (or take gains), driver + controller + recorder as processes, seed 000's
π/4 step, the bag analysed beside the tuner's prediction and Table IV."""
import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from conftest import REPO

from omx_control import demo as omx_demo
from omx_control.bags import analyze

GAINS = REPO / "config" / "gains" / "tuned_ise.yaml"


def demo(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "omx_control.demo", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


def test_demo_with_tuned_gains_measures_what_the_tuner_predicted(tmp_path):
    """Stages 2-5 with config/gains/tuned_ise.yaml: exit 0, a progress line per stage, and the bag's indices over
    t ∈ [t0, t0 + 1 s] within 1 % of the tuner's prediction in its sidecar (IAE, ISE, ITAE, ITSE: measured here
    1e-4 relative; the lockstep loop over DDS is the tuner's plant sampled at 4 kHz), the plot and the result
    JSON written."""
    out = tmp_path / "demo"
    result = demo("--gains", GAINS, "--out", out)
    assert result.returncode == 0, result.stderr
    for stage in ("tune: skipped", "start:", "step:", "stop:", "analyse:", "done:"):
        assert stage in result.stderr, result.stderr
    saved = json.loads((out / "demo_result.json").read_text())
    predicted = json.loads((GAINS.parent / (GAINS.name + ".json")).read_text())["indices"]
    for key in ("IAE", "ISE", "ITAE", "ITSE"):
        assert saved["measured"][key] == pytest.approx(predicted[key], rel=0.01)
        assert saved["predicted"][key] == predicted[key]
    assert saved["paper_table4"]["ISE"] == 0.1280
    assert "ISE" in result.stdout and "Table IV (ISE)" in result.stdout
    assert (out / "step.png").stat().st_size > 10_000
    assert (out / "bag" / "metadata.yaml").exists()
    recorded = analyze.analyse(out / "bag")
    step = [s for s in recorded["segments"] if s["goal"] == pytest.approx(omx_demo.STEP, abs=1e-9)][0]
    assert recorded["span_s"] >= step["t0"] + omx_demo.RECORD_AFTER_STEP_S      # 2 s of samples after the step


class _ScriptedExecutor:
    """Stands in for rclpy's executor: each spin_once runs the next scripted callback (one message per spin)."""

    def __init__(self, script):
        self.script = list(script)

    def spin_once(self, timeout_sec=None):
        if self.script:
            self.script.pop(0)()


def _clock_with(script_of):
    clock = omx_demo.SampleClock.__new__(omx_demo.SampleClock)      # no rclpy: the callbacks are driven by hand
    clock.now_s, clock.step_s, clock._reference = None, None, None
    clock.node = type("Node", (), {"destroy_subscription": lambda self, sub: None})()
    clock.executor = _ScriptedExecutor(script_of(clock))
    return clock


def _stamp(seconds):
    return type("Time", (), {"sec": int(seconds), "nanosec": round((seconds % 1) * 1e9)})()


def test_recording_after_the_step_counts_from_the_step_not_from_a_clock_message_taken_before_it():
    """Stage 3 records 2 s of sample time after the controller took the goal. The first message taken after
    omx_goal returns can be a `clock` one, 0.9 s past the step (PTL settles at 0.8 s): counted from the goal's
    sending (here 1.3 s of omx_goal start-up before the step), a CI bag ended 0.87 s after its step. The wait
    must end at step + 2 s (3.26 + 2), not on that first clock message."""
    def script(clock):
        def tick(now):
            return lambda: clock._on_clock(type("Clock", (), {"clock": _stamp(now)})())

        def reference(stamp, position):
            msg = type("JointState", (), {"position": list(position),
                                          "header": type("Header", (), {"stamp": _stamp(stamp)})()})()
            return lambda: clock._on_reference(msg)
        return ([tick(1.96), tick(4.18), reference(3.20, (0.0,) * 4), reference(3.2630, omx_demo.STEP)]
                + [tick(4.18 + 0.25 * k) for k in range(1, 12)])

    clock = _clock_with(script)
    assert clock.wait_until(lambda now: True, 1.0) and clock.now_s == pytest.approx(1.96)   # the clock is up
    assert clock.wait_after_step(omx_demo.RECORD_AFTER_STEP_S, 5.0)
    assert clock.step_s == pytest.approx(3.263)
    assert clock.now_s == pytest.approx(5.43)       # the first clock message >= 3.263 + 2 s, not 4.18


def test_recording_after_the_step_fails_when_no_reference_of_the_step_is_seen():
    clock = _clock_with(lambda c: [lambda: c._on_clock(type("Clock", (), {"clock": _stamp(9.0)})())] * 50)
    assert not clock.wait_after_step(omx_demo.RECORD_AFTER_STEP_S, 0.2)


def test_demo_tunes_first_when_no_gains_are_given(tmp_path):
    """Stage 1 (a small GA: population 8, 2 generations, to keep the test short): the tuner's YAML and sidecar
    are written and used, and the measured ISE is within 1 % of that sidecar's prediction."""
    out = tmp_path / "demo"
    result = demo("--population", 8, "--generations", 2, "--out", out)
    assert result.returncode == 0, result.stderr
    assert (out / "tuned_ise.yaml").exists()
    predicted = json.loads((out / "tuned_ise.yaml.json").read_text())["indices"]
    saved = json.loads((out / "demo_result.json").read_text())
    assert saved["measured"]["ISE"] == pytest.approx(predicted["ISE"], rel=0.01)


@pytest.mark.parametrize("args, message", [
    (["--gains", "no_such.yaml"], "no such file"),
    (["--population", "1"], "--population"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, args, message):
    result = demo(*args, "--out", tmp_path / "d")
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.stderr


def test_an_existing_bag_is_never_overwritten(tmp_path):
    (tmp_path / "d" / "bag").mkdir(parents=True)
    result = demo("--gains", GAINS, "--out", tmp_path / "d")
    assert result.returncode == 2 and "exists" in result.stderr


def _processes_with(marker: str) -> list:
    """Pids of this host's processes whose environment holds `marker` (the demo's children inherit it)."""
    found = []
    for environ in Path("/proc").glob("[0-9]*/environ"):
        try:
            if marker.encode() in environ.read_bytes():
                found.append(int(environ.parent.name))
        except OSError:                 # gone, or not ours
            continue
    return found


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_or_ctrl_c_in_the_step_stops_every_process_and_exits_130(launch, tmp_path, sig):
    """A supervisor's SIGTERM is Ctrl-C: the driver, controller and recorder are stopped (none left running: the
    children run in sessions of their own, so before this a SIGTERM left them all behind) and the exit is 130."""
    marker = f"OMX_DEMO_TEST_{uuid.uuid4().hex}"
    demo_proc = launch(sys.executable, "-m", "omx_control.demo", "--gains", GAINS, "--out", tmp_path / "d",
                       env={marker: "1"})
    assert demo_proc.wait_for_output("step: omx_goal", 180.0, stream="stderr"), demo_proc.stderr
    assert len(_processes_with(marker)) >= 4               # demo, driver, controller, recorder (omx_goal)
    demo_proc.send_signal(sig)
    try:
        assert demo_proc.wait(60.0) == 130, demo_proc.stderr
        assert "interrupted in stage start" in demo_proc.stderr, demo_proc.stderr
        deadline = time.monotonic() + 10.0
        while _processes_with(marker) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = _processes_with(marker)
        assert left == [], [os.popen(f"ps -o args= -p {pid}").read().strip() for pid in left]
    finally:
        for pid in _processes_with(marker):           # what a failing run left behind
            os.kill(pid, signal.SIGKILL)


def test_signals_held_are_raised_at_the_end_of_the_block_or_swallowed():
    """omx_demo.signals_held: a SIGINT or SIGTERM inside the block (where a child is started and recorded, or the
    children are stopped) does not interrupt it; it is raised as KeyboardInterrupt once the block is done."""
    done, before = [], {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    with pytest.raises(KeyboardInterrupt):
        with omx_demo.signals_held():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)                  # the handler runs here: it only holds the signal
            done.append("block")
    assert done == ["block"]
    with omx_demo.signals_held(raise_after=False):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)
    assert {sig: signal.getsignal(sig) for sig in before} == before          # handlers restored
