"""Seed 000 Tables III/IV and Figs. 4–8 on the OM-X: `omx_study table4`.

The five Table III gain sets (config/gains/paper_*.yaml) run seed 000's π/4 step (DESIGN §7: URDF q = 0 →
(π/4, −π/4, −π/4, −π/4), t ∈ [0, 1] s, |u| ≤ 4 N·m, PD with gravity compensation, eq. 54) on the tuner's
batched rollout (`omx_control.tuner.rollout.FastRollout`: the driver's plant and the controller's compiled law,
control sampled at 4 kHz, zero-order hold; within 0.15 % of a 20 kHz RK4 reference, test_tuner.py). Every
Table IV column (IAE, ISE, ITAE, ITSE, L, ONI = L / ISE, J0 = 10⁶ Σ e_i²(t_f); `omx_control.metrics`) is printed
beside the paper's with the ratio ours / paper; L is ∫‖(ė, ë)‖ dt and, as DESIGN §7 says, 3.5–10× below the
printed column (compare the ranking, not the values). Per joint: overshoot (% of the step, in its direction)
and 2 % settling time (`metrics.step_response`). `--gains DIR` adds the tuner's tuned_<criterion>.yaml found in
DIR as more rows (no paper check on them).

Checks: IAE, ISE, ITAE, ITSE within 10 % of Table IV in every row; the findings of seed 000 §IV.B — the PTL
(L + J0) set has no overshoot and is the slowest (largest settling time of its slowest joint), the ITAE set has
the largest overshoot, the largest undershoot and the largest L, and the IAE and PTL sets never saturate
negatively (u > −4 N·m in the paper's DH signs, τ_DH = theta_sign · u: there every joint steps by +π/4).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import metrics
from ..model import load_robot
from ..tuner import report
from ..tuner.rollout import StepTask, make_evaluator
from .common import Check, StudyResult, format_table

CRITERIA = ("iae", "ise", "itae", "itse", "ptl")
LABEL = {"iae": "IAE + J0", "ise": "ISE + J0", "itae": "ITAE + J0", "itse": "ITSE + J0", "ptl": "L + J0"}
COLUMNS = ("IAE", "ISE", "ITAE", "ITSE", "L", "ONI", "J0")
CHECKED = ("IAE", "ISE", "ITAE", "ITSE")
PAPER_ONI = {"iae": 6300.1, "ise": 4843.8, "itae": 8291.6, "itse": 5445.1, "ptl": 2419.4}
"""Table IV's ONI column as printed (= its L / ISE to four digits, DESIGN §7); the others: report.PAPER_TABLE4."""
TOLERANCE_REL = 0.10            # Table IV integral indices
OVERSHOOT_ZERO_PCT = 0.01       # "no overshoot": the largest excursion beyond the goal, % of the step
SETTLING_BAND = 0.02


def paper_row(criterion: str) -> dict:
    """Seed 000 Table IV row of a criterion, all seven columns."""
    return {**report.PAPER_TABLE4[criterion], "ONI": PAPER_ONI[criterion]}


def gain_rows(gains_dir: Path | None) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
    """(row name, criterion, kp, kd): the five Table III sets, then tuned_<criterion>.yaml of gains_dir if given."""
    rows = [(f"paper {c}", c, *report.paper_gains(c)) for c in CRITERIA]
    if gains_dir is not None:
        gains_dir = Path(gains_dir)
        if not gains_dir.is_dir():
            raise ValueError(f"--gains {gains_dir}: not a directory")
        found = [c for c in CRITERIA if (gains_dir / f"tuned_{c}.yaml").is_file()]
        if not found:
            raise ValueError(f"--gains {gains_dir}: no tuned_<criterion>.yaml ({', '.join(CRITERIA)}) in it")
        rows += [(f"tuned {c}", c, *report.read_gains(gains_dir / f"tuned_{c}.yaml")) for c in found]
    return rows


def run(output_dir: Path, duration_s: float = 1.0, rate_hz: float = 4000.0, gains_dir: Path | None = None,
        plot: bool = True) -> StudyResult:
    """Seed 000 Table IV, the step figures and Figs. 4–8 for the Table III (and optionally tuned) gain sets."""
    task = StepTask(rate_hz=rate_hz, duration_s=duration_s)
    rows = gain_rows(gains_dir)
    kp = np.array([r[2] for r in rows])
    kd = np.array([r[3] for r in rows])
    if kp.shape[1] != 4:
        raise ValueError(f"gain sets must have 4 joints for the OM-X, got {kp.shape[1]}")
    run_ = make_evaluator(task)(kp, kd, record=True)        # the tuner's batched rollout, all rows at once
    t, limit = run_.t, task.torque_limit_nm
    figures = metrics.step_response(t, run_.q, task.goal, q_initial=np.asarray(task.q0, float), band=SETTLING_BAND)
    # the paper's figures and "negative saturation" are in its DH angles: θ = θ_init + s·q, so τ_DH = s·u
    u_dh = load_robot(task.robot).kinematics.theta_sign * run_.u
    negative = metrics.torque_usage(t, np.minimum(u_dh, 0.0), limit)["saturation_time"]      # τ_DH <= −limit
    positive = metrics.torque_usage(t, np.maximum(u_dh, 0.0), limit)["saturation_time"]
    summary = [report.step_summary(t, run_.q[b], task.goal, task.q0) for b in range(len(rows))]
    under = undershoot_pct(run_.q, task.goal, task.q0)

    data, index_rows, figure_rows = {}, [], []
    for b, (name, criterion, kpb, kdb) in enumerate(rows):
        ours = {c: float(run_.indices[c][b]) for c in COLUMNS}
        paper = paper_row(criterion)
        ratio = {c: ours[c] / paper[c] for c in COLUMNS}
        index_rows.append([name, "ours"] + [ours[c] for c in COLUMNS])
        index_rows.append(["", "Table IV"] + [paper[c] for c in COLUMNS])
        index_rows.append(["", "ours/paper"] + [f"{ratio[c]:.4f}" for c in COLUMNS])
        per_joint = {k: [float(v) for v in figures[k][b]] for k in ("overshoot_pct", "settling_time", "rise_time",
                                                                    "steady_state_error")}
        per_joint["undershoot_pct"] = [float(v) for v in under[b]]
        figure_rows.append([name] + [f"{v:.2f}" for v in per_joint["overshoot_pct"]]
                           + [f"{v:.3f}" for v in per_joint["settling_time"]]
                           + [f"{summary[b][0]:.2f}", f"{under[b].max():.2f}", f"{summary[b][1]:.3f}",
                              f"{negative[b].sum():.4f}", f"{positive[b].sum():.4f}"])
        data[name] = {"criterion": criterion, "kp": [float(v) for v in kpb], "kd": [float(v) for v in kdb],
                      "ours": ours, "paper": paper, "ratio": ratio, **per_joint,
                      "max_overshoot_pct": summary[b][0], "max_undershoot_pct": float(under[b].max()),
                      "slowest_settling_s": summary[b][1],
                      "negative_saturation_s": [float(v) for v in negative[b]],
                      "positive_saturation_s": [float(v) for v in positive[b]],
                      "peak_torque_Nm": [float(v) for v in np.abs(run_.u[b]).max(axis=0)]}

    checks = _checks(data)
    table = "\n\n".join([
        format_table(["gains", ""] + list(COLUMNS), index_rows),
        format_table(["gains"] + [f"OS{i} %" for i in range(1, 5)] + [f"ts{i} s" for i in range(1, 5)]
                     + ["max OS %", "max US %", "slowest ts s", "t(u=-4) s", "t(u=+4) s"], figure_rows),
        "L = ∫‖(ė, ë)‖ dt of the sampled loop (DESIGN §7: 3.5-10x below Table IV's printed L, same ranking); "
        "ONI = L / ISE; OS overshoot % of the step; US undershoot (first moving the wrong way) % of the step; "
        "ts 2 % settling time; t(u=∓4) time at the negative / positive "
        "limit summed over the joints, in the paper's DH sign convention (tau_DH = theta_sign * u: every joint "
        "steps by +pi/4 there, so the initial push is +4 N·m)."])
    result = StudyResult(
        f"seed 000 Tables III/IV: PD + gravity compensation (eq. 54), pi/4 step, {duration_s:g} s, |u| <= "
        f"{limit:g} N·m, control at {rate_hz:g} Hz (the tuner's batched rollout)", table, checks)
    result.data = data
    output_dir.mkdir(parents=True, exist_ok=True)
    result.files.append(_save_csv(output_dir / "table4_responses.csv", t, run_, rows))
    (output_dir / "table4.txt").write_text(result.report() + "\n")
    result.files.append(output_dir / "table4.txt")
    if plot:
        result.files.append(_plot(output_dir / "table4_figs4_8.png", t, run_, u_dh, rows, task, limit))
        tuned = [b for b, r in enumerate(rows) if r[0].startswith("tuned")]
        if tuned:
            paper_index = {r[1]: b for b, r in enumerate(rows) if r[0].startswith("paper")}
            runs = [{"criterion": rows[b][1], "q_tuned": run_.q[b], "u_tuned": run_.u[b],
                     "q_paper": run_.q[paper_index[rows[b][1]]], "u_paper": run_.u[paper_index[rows[b][1]]],
                     "goal": task.goal} for b in tuned]
            path = output_dir / "table4_tuned_vs_paper.png"
            report.plot_responses(path, t, runs, limit)
            result.files.append(path)
    return result


def _checks(data: dict) -> list[Check]:
    paper = {data[n]["criterion"]: data[n] for n in data if n.startswith("paper")}
    checks = []
    for c in CRITERIA:
        worst = max(abs(paper[c]["ratio"][k] - 1.0) for k in CHECKED)
        checks.append(Check(f"Table IV {LABEL[c]} row: max |ours/paper - 1| over IAE, ISE, ITAE, ITSE", worst,
                            TOLERANCE_REL, bool(worst <= TOLERANCE_REL)))
    ptl_os = paper["ptl"]["max_overshoot_pct"]
    checks.append(Check("PTL (L + J0): no overshoot, max over joints", ptl_os, OVERSHOOT_ZERO_PCT,
                        bool(ptl_os <= OVERSHOOT_ZERO_PCT), "%"))
    others = [c for c in CRITERIA if c != "ptl"]
    slowest_other = max(paper[c]["slowest_settling_s"] for c in others)
    ptl_ts = paper["ptl"]["slowest_settling_s"]
    checks.append(Check("PTL is the slowest: its settling time minus the slowest other row's", ptl_ts - slowest_other,
                        0.0, bool(ptl_ts > slowest_other), "s"))
    largest = {"overshoot": (lambda c: paper[c]["max_overshoot_pct"], "%"),
               "undershoot": (lambda c: paper[c]["max_undershoot_pct"], "%"),
               "L": (lambda c: paper[c]["ours"]["L"], "")}
    for what, (value, unit) in largest.items():
        best_other = max((c for c in CRITERIA if c != "itae"), key=value)
        margin = value("itae") - value(best_other)
        checks.append(Check(f"ITAE has the largest {what}: ITAE minus the next largest ({best_other.upper()})",
                            margin, 0.0, bool(margin > 0), unit))
    for c in ("iae", "ptl"):
        neg = float(sum(paper[c]["negative_saturation_s"]))
        checks.append(Check(f"{LABEL[c]}: no negative saturation, time at u = -4 N·m summed over joints", neg, 0.0,
                            bool(neg == 0.0), "s"))
    return checks


def undershoot_pct(q, goal, q0):
    """Per joint (..., n): the largest excursion of q (..., N, n) *against* the step's direction, % of |step|
    (seed 000's "undershoot": a joint first pulled the wrong way by the coupling). 0 when it never moves back."""
    step = np.asarray(goal, float) - np.asarray(q0, float)
    progress = np.sign(step) * (np.asarray(q) - np.asarray(q0, float)[..., None, :])
    return 100.0 * np.maximum(-progress.min(axis=-2), 0.0) / np.abs(step)


def _save_csv(path: Path, t, run_, rows) -> Path:
    cols, head = [t], ["t_s"]
    for b, row in enumerate(rows):
        tag = row[0].replace(" ", "_")
        for i in range(run_.q.shape[-1]):
            cols += [run_.q[b, :, i], run_.u[b, :, i]]
            head += [f"q{i + 1}_{tag}_rad", f"u{i + 1}_{tag}_Nm"]
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(head), comments="", fmt="%.10g")
    return path


def _plot(path: Path, t, run_, u_dh, rows, task, limit) -> Path:
    """Seed 000 Figs. 4–8: per Table III set the joint angles θ − θ_init and the control inputs (±4 N·m) in the
    paper's DH angles (every joint steps by +π/4)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paper = [b for b, r in enumerate(rows) if r[0].startswith("paper")]
    sign = load_robot(task.robot).kinematics.theta_sign
    dq_dh = sign * (run_.q - np.asarray(task.q0, float))
    goal_dh = sign * (task.goal - np.asarray(task.q0, float))
    fig, axes = plt.subplots(2, len(paper), figsize=(4.0 * len(paper), 6.2), sharex=True, squeeze=False)
    for col, b in enumerate(paper):
        ax_q, ax_u = axes[0, col], axes[1, col]
        for j in range(run_.q.shape[-1]):
            ax_q.plot(t, dq_dh[b, :, j], color=f"C{j}", label=f"θ{j + 1} − θ{j + 1},init")
            ax_q.axhline(goal_dh[j], color="k", ls=":", lw=0.7)
            ax_u.step(t, u_dh[b, :, j], where="post", color=f"C{j}", label=f"u{j + 1}")
        for sign in (1, -1):
            ax_u.axhline(sign * limit, color="k", lw=0.5)
        ax_q.set_title(f"Fig. {4 + CRITERIA.index(rows[b][1])}: {LABEL[rows[b][1]]}")
        ax_u.set_xlabel("t (s)")
        ax_q.grid(alpha=0.3)
        ax_u.grid(alpha=0.3)
        if col == 0:
            ax_q.set_ylabel("θ − θ_init (rad, DH angles)")
            ax_u.set_ylabel("control input u (N·m, DH signs)")
            ax_q.legend(fontsize=7)
            ax_u.legend(fontsize=7)
    fig.suptitle("Seed 000 Figs. 4-8: π/4 step with the Table III gains (PD + gravity compensation, 4 kHz)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
