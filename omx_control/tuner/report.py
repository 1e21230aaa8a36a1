"""The tuner's outputs: gain YAML (a ROS 2 params file, DESIGN §5) with a comment header, its JSON sidecar, the
Table IV-like comparison table and the step-response plots (seed 000 Figs. 4-8)."""
from __future__ import annotations

import datetime as _dt
import json
import math
from pathlib import Path

import numpy as np
import yaml

from omx_control.config import config_path

NODE_KEY = "/**/pdgc_controller"
TABLE_COLUMNS = ("IAE", "ISE", "ITAE", "ITSE", "L", "ONI", "J0", "cost")

PAPER_TABLE4 = {   # seed 000 Table IV (L and ONI as printed: see DESIGN §7 on why ours differ)
    "iae": {"IAE": 0.2164, "ISE": 0.1315, "ITAE": 0.0114, "ITSE": 0.0051, "L": 828.4333, "J0": 1.97e-4},
    "ise": {"IAE": 0.2232, "ISE": 0.1280, "ITAE": 0.0120, "ITSE": 0.0047, "L": 619.8830, "J0": 1.6179e-4},
    "itae": {"IAE": 0.2146, "ISE": 0.1316, "ITAE": 0.0111, "ITSE": 0.0050, "L": 1091.2, "J0": 9.79e-5},
    "itse": {"IAE": 0.2189, "ISE": 0.1285, "ITAE": 0.0117, "ITSE": 0.0047, "L": 699.5834, "J0": 1.196e-4},
    "ptl": {"IAE": 0.3526, "ISE": 0.1641, "ITAE": 0.0353, "ITSE": 0.0089, "L": 397.0680, "J0": 0.0110},
}


def version() -> str:
    try:
        from importlib.metadata import version as _v
        return _v("omx_control")
    except Exception:       # not installed (a source checkout)
        return "unknown"


def read_gains(path) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kd) (n,) of a gain params file (key `/**/pdgc_controller` or `pdgc_controller`); ValueError naming
    what is wrong."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read gain file {path}: {exc}") from None
    node = data.get(NODE_KEY, data.get("pdgc_controller"))
    if not isinstance(node, dict) or not isinstance(node.get("ros__parameters"), dict):
        raise ValueError(f"{path}: expected '{NODE_KEY}:' (or 'pdgc_controller:') with 'ros__parameters:'")
    params = node["ros__parameters"]
    try:
        kp, kd = np.asarray(params["kp"], dtype=float), np.asarray(params["kd"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{path}: ros__parameters needs numeric lists 'kp' and 'kd'") from None
    if kp.shape != kd.shape or kp.ndim != 1 or np.any(~np.isfinite(kp)) or np.any(kp <= 0) or np.any(kd <= 0):
        raise ValueError(f"{path}: kp and kd must be equal-length lists of positive numbers")
    return kp, kd


def paper_gains(criterion: str) -> tuple[np.ndarray, np.ndarray]:
    """Seed 000 Table III gains of a criterion (config/gains/paper_<criterion>.yaml)."""
    return read_gains(config_path("gains", f"paper_{criterion}.yaml"))


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def summary(result, task, indices: dict, scenarios: dict, stability: dict, paper: dict | None) -> dict:
    """The machine-readable record of one tuning (the JSON sidecar; the YAML header says the same)."""
    s = result.settings
    return {
        "tool": "omx_tuner", "version": version(),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "criterion": s.criterion, "cost": result.cost,
        "kp": [float(v) for v in result.kp], "kd": [float(v) for v in result.kd],
        "indices": {k: float(v) for k, v in indices.items()},
        "scenarios": scenarios,
        "interrupted": bool(result.interrupted), "generation": int(result.generation),
        "ga": {"algorithm": s.algorithm, "population": s.population, "generations": s.generations,
               "seed": s.seed, "rho": s.rho, "bounds_kp": list(s.bounds_kp), "bounds_kd": list(s.bounds_kd),
               "evaluations": int(result.evaluations), "stopped_early": int(result.aborted),
               "refused_unstable": int(result.unstable), "stability_constraint": s.stability_constraint,
               "stable_everywhere": s.stable_everywhere,
               "elapsed_s": round(result.elapsed_s, 3), "side_by_side": int(result.side_by_side)},
        "plant": {"robot": task.robot, "rate_hz": task.rate_hz, "duration_s": task.duration_s,
                  "step_rad": task.step_rad, "goal_rad": [float(v) for v in task.goal],
                  "torque_limit_nm": task.torque_limit_nm, "law": task.law, "motor_model": task.motor_model,
                  "quantize": task.quantize, "payloads_kg": list(s.payloads), "integrator": s.integrator,
                  "delay_periods": int(task.delay_periods), "substeps": int(task.substeps)},
        "stability": stability,
        "paper_table3": paper,
        "history": [float(v) for v in result.history],
    }


def write_gain_yaml(path, record: dict) -> None:
    """A params file `omx_controller --ros-args --params-file FILE` loads, with the record in its header."""
    path = Path(path)
    ix = record["indices"]
    ga, plant = record["ga"], record["plant"]
    status = (f"INTERRUPTED after generation {record['generation']} of {ga['generations']} (best so far)"
              if record["interrupted"] else f"completed {record['generation']} generations")
    lines = [
        f"# omx_tuner {record['version']} {record['date']}: seed 000 GA tuning (issue 8), {status}",
        f"# criterion {record['criterion']}: cost = {CRITERION_LABEL[record['criterion']]} + rho*sum(e^2(tf)) = "
        f"{_fmt(record['cost'])}  (rho {ga['rho']:g})",
        "# predicted indices (DESIGN §7): " + ", ".join(f"{k} {_fmt(ix[k])}" for k in
                                                          ("IAE", "ISE", "ITAE", "ITSE", "L", "ONI", "J0")),
        f"# GA: {ga['algorithm']}, population {ga['population']}, generations {ga['generations']}, seed {ga['seed']}, "
        f"bounds kp {ga['bounds_kp']} kd {ga['bounds_kd']}, {ga['evaluations']} rollouts "
        f"({ga['stopped_early']} stopped early) in {ga['elapsed_s']} s"
        + (f" (with {ga['side_by_side'] - 1} other GAs side by side)" if ga.get("side_by_side", 1) > 1 else "")
        + f", {ga['refused_unstable']} gain sets "
        "refused by the sample-rate check",
        f"# plant: robot {plant['robot']}, step {plant['step_rad']:.6g} rad -> goal "
        f"{np.round(plant['goal_rad'], 6).tolist()}"
        f", t_f {plant['duration_s']} s, rate {plant['rate_hz']:g} Hz (ZOH), |u| <= {plant['torque_limit_nm']} N·m, "
        f"law {plant['law']}, motor {plant['motor_model']}, quantize {plant['quantize']}, payload(s) "
        f"{plant['payloads_kg']} kg, integrator {plant['integrator']} ({plant.get('substeps', 1)} step(s) a period), "
        "commands act "
        f"{plant.get('delay_periods', 0)} period(s) after their sample",
    ]
    if len(record["scenarios"]) > 1:
        lines.append("# worst-case cost over payloads: " + ", ".join(f"{k} kg: {_fmt(v)}" for k, v in
                                                                      record["scenarios"].items()))
    st = record["stability"]
    if st:
        lines.append(f"# sample-rate check at {plant['rate_hz']:g} Hz with {plant.get('delay_periods', 0)} period(s) "
                     f"of delay (omx_control.stability, start/mid/goal poses): "
                     f"{'stable' if st['stable'] else 'UNSTABLE'}, max spectral radius "
                     f"{st['max_spectral_radius']:.4f}")
        if st.get("workspace"):
            w = st["workspace"]
            lines.append(f"# over the workspace ({w['poses']} poses of joints 2-4 over their limits): "
                         f"{w['unstable_poses']} unstable, max spectral radius {w['max_spectral_radius']:.4f}")
    if record.get("paper_table3"):
        p = record["paper_table3"]
        lines.append(f"# Table III gains on the same plant: cost {_fmt(p['cost'])} (tuned/paper "
                     f"{record['cost'] / p['cost']:.4f})")
    lines.append(f"# Use: omx_controller --ros-args --params-file {path.name}    (sidecar: {path.name}.json)")
    body = {NODE_KEY: {"ros__parameters": {
        "control_law": plant["law"],
        "kp": [float(v) for v in record["kp"]],        # 7 significant digits (cli.write_result)
        "kd": [float(v) for v in record["kd"]],
    }}}
    text = "\n".join(lines) + "\n" + yaml.safe_dump(body, default_flow_style=None, sort_keys=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    sidecar = path.with_name(path.name + ".json")
    sidecar.write_text(json.dumps(record, indent=2) + "\n")


CRITERION_LABEL = {"iae": "IAE", "ise": "ISE", "itae": "ITAE", "itse": "ITSE", "ptl": "L"}


def comparison_table(rows: list[dict]) -> str:
    """Table IV-like text: per criterion the tuned row, the Table III row on the same plant and their ratio.
    rows: dicts with criterion, tuned (indices + cost), paper (indices + cost)."""
    head = f"{'criterion':<10}{'gains':<8}" + "".join(f"{c:>12}" for c in TABLE_COLUMNS)
    out = [head, "-" * len(head)]
    for row in rows:
        for label, data in (("tuned", row["tuned"]), ("paper", row["paper"])):
            out.append(f"{row['criterion']:<10}{label:<8}" + "".join(f"{data[c]:>12.5g}" for c in TABLE_COLUMNS))
        ratio = [row["tuned"][c] / row["paper"][c] if row["paper"][c] else math.nan for c in TABLE_COLUMNS]
        out.append(f"{row['criterion']:<10}{'ratio':<8}" + "".join(f"{r:>12.4f}" for r in ratio))
    out.append("gains 'paper' = seed 000 Table III simulated on the same plant; L = ∫‖(ė, ë)‖ dt (DESIGN §7: "
               "3.5-10x below Table IV's printed L, same ranking); cost = criterion + J0.")
    return "\n".join(out)


def step_summary(t, q, goal, q0) -> tuple[float, float]:
    """Seed 000's qualitative step figures of one response q (N+1, n): the largest overshoot over the joints (% of
    the step, in its direction) and the slowest joint's 2 % settling time (s; nan when no joint settles), by
    `omx_control.metrics.step_response`. `omx_tuner --all` and `omx_study table4` compare the gain sets by them."""
    from omx_control import metrics
    fig = metrics.step_response(t, q, goal, q_initial=np.asarray(q0, float))
    settle = np.nanmax(fig["settling_time"]) if np.any(np.isfinite(fig["settling_time"])) else np.nan
    return float(np.nanmax(fig["overshoot_pct"])), float(settle)


def plot_responses(path, t, runs: list[dict], torque_limit: float) -> None:
    """Seed 000 Figs. 4-8 style: per criterion, the joint angles (tuned solid, Table III dashed) and the
    control inputs. runs: dicts with criterion, q_tuned, u_tuned, q_paper, u_paper ((N+1, n) arrays), goal."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, len(runs), figsize=(4.2 * len(runs), 6.4), sharex=True, squeeze=False)
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    for col, run in enumerate(runs):
        ax_q, ax_u = axes[0, col], axes[1, col]
        for j in range(run["q_tuned"].shape[1]):
            ax_q.plot(t, run["q_tuned"][:, j], color=colours[j], label=f"θ{j + 1}")
            ax_q.plot(t, run["q_paper"][:, j], color=colours[j], ls="--", lw=0.8)
            ax_q.axhline(run["goal"][j], color=colours[j], ls=":", lw=0.6)
            ax_u.step(t, run["u_tuned"][:, j], where="post", color=colours[j], label=f"u{j + 1}")
            ax_u.step(t, run["u_paper"][:, j], where="post", color=colours[j], ls="--", lw=0.8)
        ax_q.set_title(f"{CRITERION_LABEL[run['criterion']]} + J0")
        ax_u.axhline(torque_limit, color="k", lw=0.5)
        ax_u.axhline(-torque_limit, color="k", lw=0.5)
        ax_u.set_xlabel("t (s)")
        if col == 0:
            ax_q.set_ylabel("joint angle (rad, URDF)")
            ax_u.set_ylabel("control input u (N·m)")
            ax_q.legend(fontsize=7, loc="best")
            ax_u.legend(fontsize=7, loc="best")
    fig.suptitle("π/4 step: tuned (solid) vs seed 000 Table III (dashed)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
