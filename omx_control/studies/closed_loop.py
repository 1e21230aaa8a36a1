"""Seed 000 Table IV measured the way a user would: `omx_study closed_loop` (issue 10, DESIGN §8).

For each Table III gain set asked for (config/gains/paper_<criterion>.yaml): `omx_driver` (lockstep, 4 kHz, ideal
motor), `omx_controller --params-file` those gains and `omx_recorder` as processes over DDS, seed 000's π/4 step
sent with `omx_goal`, the bag analysed by `omx_analyze`'s code over t ∈ [t0, t0 + 1 s] — the loop stages of
`omx_demo` (omx_control.demo.run_loop), one implementation. Beside the measurement: the tuner's in-process batched
rollout of the same gains (`omx_control.tuner.rollout`, the prediction) and the paper's Table IV row.

Checks: per row, IAE, ISE, ITAE, ITSE and L measured from the bag within 2 % of the rollout (issue 10), the
rollout's samples analysed by the same `omx_control.metrics` functions as the bag (ė = −θ̇ measured, ë by finite
differences, the arm at rest one sample before the step as in the bag; without that sample ë at t0 is one-sided and
L comes out ~1.5 higher: 1.4-3.7 % of the row, an edge effect, not the loop). J0 and ONI are printed (J0 = 10⁶ Σ e²(t_f) of sets that settle is ~1e-9: a ratio of rounding). The processes run on a ROS
graph of their own unless ROS_DOMAIN_ID is set (demo.ros_graph); each row's bag, plot and the processes' logs go
to OUTPUT_DIR/<criterion>/ (a bag left by an earlier run of this study is replaced).
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np

from .. import metrics
from ..config import config_path
from ..tuner import report
from ..tuner.rollout import StepTask, make_evaluator
from .common import Check, StudyResult, format_table
from .table4 import CRITERIA, LABEL, paper_row

COLUMNS = ("IAE", "ISE", "ITAE", "ITSE", "L", "ONI", "J0")
CHECKED = ("IAE", "ISE", "ITAE", "ITSE", "L")
TOLERANCE_REL = 0.02
WINDOW_S = 1.0


def run(output_dir: Path, criteria=CRITERIA, plot: bool = True) -> StudyResult:
    """The chosen Table III rows through the processes, the bag and the analyser, beside rollout and paper."""
    from .. import demo
    from ..bags import analyze

    criteria = tuple(criteria)
    unknown = [c for c in criteria if c not in CRITERIA]
    if unknown or not criteria:
        raise ValueError(f"criteria {list(unknown) or '[]'}: expected some of {', '.join(CRITERIA)}")
    gains = {c: config_path("gains", f"paper_{c}.yaml") for c in criteria}
    kp = np.array([report.read_gains(gains[c])[0] for c in criteria])
    kd = np.array([report.read_gains(gains[c])[1] for c in criteria])
    task = StepTask()
    run_ = make_evaluator(task)(kp, kd, record=True)               # the tuner's rollout, all rows at once
    # its samples through the analyser's functions as a bag gives them: the arm at rest one sample before the
    # step, so ë at t0 is the central difference of ė over it (the rollout's own arrays start at t0, where ë is
    # one-sided: its L is ~1.5 higher, 1.4 % of the ISE row's, 3.7 % of the PTL row's — an edge, not the loop)
    h = 1.0 / task.rate_hz
    t = np.concatenate([[-h], run_.t])
    q = np.concatenate([np.broadcast_to(np.asarray(task.q0, float), (len(criteria), 1, 4)), run_.q], axis=1)
    dq = np.concatenate([np.zeros((len(criteria), 1, 4)), run_.dq], axis=1)
    predicted = metrics.performance_indices(t, task.goal - q, de=-dq, t0=0.0, tf=float(run_.t[-1]))
    env, _held = demo.ros_graph()
    output_dir = Path(output_dir)
    started = time.monotonic()
    data, rows, checks, files = {}, [], [], []
    for b, c in enumerate(criteria):
        out = output_dir / c
        out.mkdir(parents=True, exist_ok=True)
        if (out / "bag").exists():
            shutil.rmtree(out / "bag")                               # this study's own bag of an earlier run
        bag = demo.run_loop(gains[c], out, env, started)
        result = analyze.analyse(bag, window=WINDOW_S)
        steps = [s for s in result["segments"] if np.allclose(s["goal"], demo.STEP, atol=1e-6)]
        if not steps:
            raise RuntimeError(f"{bag}: no π/4 step found (segments {[s['goal'] for s in result['segments']]})")
        measured = {k: float(steps[0]["indices"][k]) for k in COLUMNS}
        rollout = {k: float(predicted[k][b]) for k in COLUMNS}
        paper = paper_row(c)
        vs_rollout = {k: measured[k] / rollout[k] for k in COLUMNS}
        data[c] = {"bag": measured, "rollout": rollout, "paper": paper, "bag_over_rollout": vs_rollout,
                   "bag_over_paper": {k: measured[k] / paper[k] for k in COLUMNS}, "samples": steps[0]["samples"],
                   "kp": kp[b].tolist(), "kd": kd[b].tolist()}
        rows += [[LABEL[c], "bag"] + [measured[k] for k in COLUMNS],
                 ["", "rollout"] + [rollout[k] for k in COLUMNS],
                 ["", "bag/rollout"] + [f"{vs_rollout[k]:.4f}" for k in COLUMNS],
                 ["", "Table IV"] + [paper[k] for k in COLUMNS],
                 ["", "bag/paper"] + [f"{measured[k] / paper[k]:.4f}" for k in COLUMNS]]
        want = int(round(WINDOW_S * task.rate_hz)) + 1
        checks.append(Check(f"{LABEL[c]} row: samples of the bag in [t0, t0 + {WINDOW_S:g} s]",
                            steps[0]["samples"], want, bool(steps[0]["samples"] >= want)))
        worst = max(abs(vs_rollout[k] - 1.0) for k in CHECKED)
        checks.append(Check(f"{LABEL[c]} row: max |bag/rollout - 1| over {', '.join(CHECKED)}", worst,
                            TOLERANCE_REL, bool(worst <= TOLERANCE_REL)))
        files.append(bag)
        if plot:
            analyze.plot(result, out / "step.png")
            files.append(out / "step.png")
    table = "\n\n".join([
        format_table(["gains", ""] + list(COLUMNS), rows),
        f"bag: omx_driver (lockstep 4 kHz) + omx_controller (Table III gains) + omx_recorder as processes, the π/4 "
        f"step by omx_goal, omx_analyze over [t0, t0 + {WINDOW_S:g} s]; rollout: the tuner's batched rollout of the "
        "same gains (its prediction); L = ∫‖(ė, ë)‖ dt (DESIGN §7: below Table IV's printed L)."])
    result = StudyResult("seed 000 Table IV through the processes: lockstep driver + controller over DDS, "
                         "recorded and analysed, beside the in-process rollout and the paper", table, checks, files)
    result.data = data
    (output_dir / "closed_loop.txt").write_text(result.report() + "\n")
    result.files.append(output_dir / "closed_loop.txt")
    return result
