"""Seed 002 §4 (Figs. 1–3): PD, PD + feedforward and modified PD + feedforward tracking: `omx_study tracking`.

The laws are this package's (`omx_control.laws`): `pd` (seed 002 eq. 2), `pd_feedforward` (eq. 5: M(θ)θ̈d +
C(θ, θ̇)θ̇d + G(θ) at the measured state) and `pd_feedforward_desired` (eq. 7: the same terms at the reference),
saturated at the robot's torque limit, sampled with a zero-order hold, on the driver's plant
(`omx_sim_driver.plant.Plant`, RK4). A payload is in the plant only: the controller's model is the nominal one.

Seed 002's robot (config/robots/chen2003: absolute link angles, horizontal plane, G = 0, D11 = 2.462, D22 = 0.362,
D12 = 0.147 kg·m²) with kp = (3000, 2000), kv = (230, 210), tracking a 900 mm straight line at 1 m/s, without and
with a 1 kg load at the end effector (Figs. 1–2); then PD with kp1 = kp2 = 3300, kv1 = kv2 = 250 against the
20 N·m motor limit (Fig. 3: the torque the law computes, before the limit). The paper leaves open, and this
study ASSUMES:
- link lengths l1 = l2 = 0.6 m (chen2003.urdf; they only matter for the line and the 1 kg load, a point mass at
  the end of link 2);
- the line: from (0.8, −0.45) to (0.8, +0.45) m in the robot's plane (joint 1 at the origin), elbow 'up' (the IK
  branch with θ2 − θ1 ≥ 0), joint reference by the model's IK (`RobotModel.ik`);
- the velocity profile: from rest to 1 m/s in RAMP_S = 0.5 s with the 4-5-6-7 polynomial as the speed's
  S-curve, 1 m/s cruise, the mirror image to rest (1.4 s in all; path acceleration ≤ 4.4 m/s², jerk
  continuous), so the reference starts at rest where the arm is. With that ramp the unloaded arm's inverse
  dynamics peak at 16.6 N·m (joint 1), the loaded one's at 19.2 N·m: the torques stay near the 20 N·m limit,
  as the paper's Fig. 3 discussion suggests;
- the control rate (1 kHz: not given) and ideal direct drives (torque = command, no friction, no noise).
θ̇d and θ̈d follow from the path by the chain rule, θ̇d = θ'(s) ṡ, θ̈d = θ''(s) ṡ² + θ'(s) s̈, with θ'(s), θ''(s) of
the IK by central differences in s (h = 0.1 mm; error < 1e-7 relative).

Checks (seed 002 §4's findings): PD + FF tracks best, modified PD + FF next, PD worst (peak |e| over both
joints, with and without the load); the 1 kg load raises each law's peak error by less than 2×; PD with the
raised gains computes more than 20 N·m somewhere.

The same three laws on the OM-X (config/robots/omx_x, |u| ≤ 4 N·m, Table III ISE gains, control at 4 kHz) along
seed 000's 4-5-6-7 verification move (`dynamics.verification_move`: URDF q from 0 to (π/4, −π/4, π/4, −π/3),
2 s, then 0.5 s at rest), without and with a 0.1 kg payload the controller's model does not have: reported,
not checked (seed 002 makes no claim about the OM-X).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import laws, metrics
from ..model import load_robot
from ..references import poly4567
from ..tuner import report
from .common import Check, StudyResult, format_table, pyplot
from .dynamics import verification_move

LAWS = ("pd", "pd_feedforward", "pd_feedforward_desired")
LAW_LABEL = {"pd": "PD (eq. 2)", "pd_feedforward": "PD+FF (eq. 5)", "pd_feedforward_desired": "mod. PD+FF (eq. 7)"}

CHEN = "chen2003"
KP = np.array([3000.0, 2000.0])             # seed 002 §4, N·m/rad
KV = np.array([230.0, 210.0])               # N·m·s/rad
KP_RAISED = np.array([3300.0, 3300.0])      # Fig. 3
KV_RAISED = np.array([250.0, 250.0])
LOAD_KG = 1.0
MOTOR_LIMIT_NM = 20.0
LINE_START = np.array([0.8, -0.45, 0.0])    # m, assumed (see the module doc)
LINE_END = np.array([0.8, 0.45, 0.0])
SPEED_M_S = 1.0
RAMP_S = 0.5
HOLD_S = 0.2                                # at rest after the line
IK_STEP_M = 1e-4                            # central differences of the IK along the path
LOAD_RATIO_LIMIT = 2.0

OMX = "omx_x"
OMX_GAINS = "ise"                           # Table III row
OMX_PAYLOAD_KG = 0.1
OMX_HOLD_S = 0.5


# --------------------------------------------------------------------------------------------- the line
def _sigma_integral(x):
    """∫₀ˣ s(τ) dτ of the 4-5-6-7 polynomial s (`poly4567`): −2.5x⁸ + 10x⁷ − 14x⁶ + 7x⁵ on [0, 1], 0 before,
    1/2 + (x − 1) after (s = 1 there)."""
    x = np.asarray(x, dtype=float)
    c = np.clip(x, 0.0, 1.0)
    inside = c**5 * (7.0 + c * (-14.0 + c * (10.0 - 2.5 * c)))
    return inside + np.maximum(x - 1.0, 0.0)


@dataclass(frozen=True)
class LineMove:
    """A straight Cartesian line start → end (m) at `speed` m/s with 4-5-6-7 speed ramps of `ramp_s` s."""

    start: np.ndarray
    end: np.ndarray
    speed: float = SPEED_M_S
    ramp_s: float = RAMP_S

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def duration(self) -> float:
        """Ramp up, cruise, ramp down: length / speed + ramp_s."""
        return self.length / self.speed + self.ramp_s

    def path(self, t):
        """Arc length s (m), ṡ (m/s), s̈ (m/s²) at t (...) s."""
        t = np.asarray(t, dtype=float)
        x_up, x_down = t / self.ramp_s, (t - self.duration + self.ramp_s) / self.ramp_s
        s = self.speed * self.ramp_s * (_sigma_integral(x_up) - _sigma_integral(x_down))
        up, down = poly4567(x_up), poly4567(x_down)
        return s, self.speed * (up[0] - down[0]), self.speed / self.ramp_s * (up[1] - down[1])

    def point(self, s):
        return self.start + np.asarray(s, dtype=float)[..., None] * (self.end - self.start) / self.length

    def joint_reference(self, robot, t):
        """(θd, θ̇d, θ̈d) (N, n) at t (N,) through the robot's IK (elbow 'up') and the chain rule."""
        s, ds, dds = self.path(t)
        h = IK_STEP_M
        ik = lambda arc: np.array([robot.ik(p, elbow="up") for p in self.point(arc)])   # noqa: E731
        q, q_plus, q_minus = ik(s), ik(s + h), ik(s - h)
        dq_ds = (q_plus - q_minus) / (2.0 * h)
        ddq_ds = (q_plus - 2.0 * q + q_minus) / (h * h)
        return q, dq_ds * ds[:, None], ddq_ds * (ds * ds)[:, None] + dq_ds * dds[:, None]


# --------------------------------------------------------------------------------------------- simulation
@dataclass
class Run:
    """Closed-loop samples of B rows: t (N,), q, dq, e = θd − θ, u_law (before the limit), u (applied) (B, N, n)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    e: np.ndarray
    u_law: np.ndarray
    u: np.ndarray


def direct_drive_servos():
    """Seed 002's direct drives as a servo type: torque = command (k_t 1 N·m/A), the 20 N·m motor limit as the
    current limit, no shutdown on a long stay at the limit (the paper has no overload detector)."""
    from omx_sim_driver.servo import servo_params_from_dict

    return servo_params_from_dict({"model": "direct drive (seed 002, ideal)", "torque_constant_nm_per_a": 1.0,
                                   "current_limit_a": MOTOR_LIMIT_NM, "shutdown_mask": 0})


def simulate(robot, servo_params, reference, rows, *, payload_kg, rate_hz, substeps, torque_limit) -> Run:
    """Rows (law name, kp (n,), kd (n,)) on one batched plant carrying `payload_kg` (the controller keeps `robot`).

    reference: (θd, θ̇d, θ̈d) (N, n) at the control samples t_k = k / rate; the arm starts at rest at θd(0).
    u_k = sat(law(θ_k, θ̇_k, ref_k)) held over the period (the controller node's rule).
    """
    from omx_sim_driver.plant import Plant
    from omx_sim_driver.servo import ServoBank

    qd, dqd, ddqd = reference
    samples, n = qd.shape
    batch = len(rows)
    servos = ServoBank(servo_params, (batch, n))
    plant = Plant(robot, servos, rate_hz=rate_hz, substeps=substeps, q0=qd[0], payload_kg=payload_kg)
    plant.warm_up()
    kp = np.array([r[1] for r in rows], dtype=float)
    kd = np.array([r[2] for r in rows], dtype=float)
    groups = [(laws.get_law(name), np.array([b for b, r in enumerate(rows) if r[0] == name]))
              for name in dict.fromkeys(r[0] for r in rows)]
    q, dq = np.empty((batch, samples, n)), np.empty((batch, samples, n))
    u_law, u = np.zeros_like(q), np.zeros_like(q)
    command = np.empty((batch, n))
    for k in range(samples):
        qk, dqk = plant.q, plant.dq
        q[:, k], dq[:, k] = qk, dqk
        for law, idx in groups:
            command[idx] = law(robot, qk[idx], dqk[idx], qd[k], dqd[k], ddqd[k], kp[idx], kd[idx])
        u_law[:, k] = command
        u[:, k] = laws.saturate(command, torque_limit)
        if k + 1 < samples:
            plant.step(u[:, k] / servos.torque_constant)
    return Run(np.arange(samples) / rate_hz, q, dq, qd[None] - q, u_law, u)


def _peak(e):
    """Peak |e| (n,) over the samples of one row (N, n)."""
    return np.abs(e).max(axis=0)


def _rms(e):
    return np.sqrt((e * e).mean(axis=0))


# --------------------------------------------------------------------------------------------- the study
def run(output_dir: Path, rate_hz: float = 1000.0, omx_rate_hz: float = 4000.0, move_s: float = 2.0,
        substeps: int = 4, plot: bool = True) -> StudyResult:
    """Seed 002 §4 on chen2003 (Figs. 1–3) and the same laws on the OM-X along seed 000's 4-5-6-7 move."""
    robot = load_robot(CHEN)
    line = LineMove(LINE_START, LINE_END)
    t = np.arange(int(round((line.duration + HOLD_S) * rate_hz)) + 1) / rate_hz
    reference = line.joint_reference(robot, t)
    limit = np.asarray(robot.torque_limit, dtype=float)
    servo = direct_drive_servos()
    rows = [(name, KP, KV) for name in LAWS] + [("pd", KP_RAISED, KV_RAISED)]
    runs = {load: simulate(robot, servo, reference, rows, payload_kg=load, rate_hz=rate_hz, substeps=substeps,
                           torque_limit=limit) for load in (0.0, LOAD_KG)}
    ideal = {load: (robot.with_payload(load) if load else robot).inverse_dynamics(*reference)
             for load in (0.0, LOAD_KG)}

    data = {"assumptions": {"link_lengths_m": [0.6, 0.6], "line_start_m": LINE_START[:2].tolist(),
                            "line_end_m": LINE_END[:2].tolist(), "speed_m_s": SPEED_M_S, "ramp_s": RAMP_S,
                            "line_duration_s": line.duration, "hold_s": HOLD_S, "rate_hz": rate_hz,
                            "elbow": "up"},
            "chen2003": {}, "omx_x": {}}
    track_rows = []
    peak = {}
    for load, r in runs.items():
        tag = "1 kg" if load else "none"
        for b, name in enumerate(LAWS):
            p, rms = _peak(r.e[b]), _rms(r.e[b])
            peak[name, load] = float(p.max())
            used = metrics.torque_usage(r.t, r.u_law[b], limit)
            data["chen2003"][f"{name}, load {tag}"] = {
                "peak_error_rad": p.tolist(), "rms_error_rad": rms.tolist(), "final_error_rad": r.e[b, -1].tolist(),
                "peak_torque_Nm": used["peak_torque"].tolist(), "time_at_limit_s": used["saturation_time"].tolist()}
            track_rows.append([LAW_LABEL[name], tag] + [f"{1e3 * v:.4f}" for v in (*p, *rms)]
                              + [f"{v:.2f}" for v in used["peak_torque"]]
                              + [f"{v:.3f}" for v in used["saturation_time"]])
    raised = {load: runs[load].u_law[len(LAWS)] for load in runs}
    fig3_rows, raised_peak = [], {}
    for load, u in raised.items():
        tag = "1 kg" if load else "none"
        used = metrics.torque_usage(runs[load].t, u, MOTOR_LIMIT_NM)
        above = [float(v) for v in used["saturation_time"]]
        raised_peak[load] = used["peak_torque"]
        nominal = np.abs(runs[load].u_law[0]).max(axis=0)
        fig3_rows.append([tag] + [f"{v:.2f}" for v in used["peak_torque"]] + [f"{v:.3f}" for v in above]
                         + [f"{v:.2f}" for v in nominal] + [f"{v:.2f}" for v in np.abs(ideal[load]).max(axis=0)]
                         + [f"{1e3 * v:.4f}" for v in _peak(runs[load].e[len(LAWS)])])
        data["chen2003"][f"pd raised gains, load {tag}"] = {
            "kp": KP_RAISED.tolist(), "kv": KV_RAISED.tolist(), "peak_law_torque_Nm": used["peak_torque"].tolist(),
            "time_above_20Nm_s": above, "peak_error_rad": _peak(runs[load].e[len(LAWS)]).tolist(),
            "nominal_gains_peak_law_torque_Nm": nominal.tolist(),
            "inverse_dynamics_peak_Nm": np.abs(ideal[load]).max(axis=0).tolist()}

    omx = _omx_runs(omx_rate_hz, move_s)
    omx_rows = []
    for (name, load), (p, rms, final, used) in omx["figures"].items():
        data["omx_x"][f"{name}, payload {load:g} kg"] = {
            "peak_error_rad": p.tolist(), "rms_error_rad": rms.tolist(), "final_error_rad": final.tolist(),
            "peak_torque_Nm": used["peak_torque"].tolist(), "time_at_limit_s": used["saturation_time"].tolist()}
        omx_rows.append([LAW_LABEL[name], f"{load:g} kg"] + [f"{1e3 * v:.3f}" for v in p]
                        + [f"{1e3 * float(np.abs(final).max()):.3f}", f"{float(used['peak_torque'].max()):.3f}",
                           f"{float(used['saturation_time'].sum()):.3f}"])

    checks = []
    for load in (0.0, LOAD_KG):
        tag = "with the 1 kg load" if load else "without load"
        ff, mod, pd_ = peak["pd_feedforward", load], peak["pd_feedforward_desired", load], peak["pd", load]
        checks.append(Check(f"{tag}: PD+FF has the smallest peak |e|: modified PD+FF minus PD+FF", mod - ff, 0.0,
                            ff < mod, "rad"))
        checks.append(Check(f"{tag}: modified PD+FF next, PD the largest: PD minus modified PD+FF", pd_ - mod, 0.0,
                            mod < pd_, "rad"))
    for name in LAWS:
        ratio = peak[name, LOAD_KG] / peak[name, 0.0]
        checks.append(Check(f"1 kg load raises the peak |e| of {LAW_LABEL[name]} by less than 2x: loaded / unloaded",
                            ratio, LOAD_RATIO_LIMIT, bool(ratio < LOAD_RATIO_LIMIT)))
    for load in (0.0, LOAD_KG):       # the paper does not say which load Fig. 3 had: both are checked
        top = float(raised_peak[load].max())
        checks.append(Check(f"Fig. 3: PD with kp = 3300, kv = 250 ({'1 kg load' if load else 'no load'}) computes "
                            "more than 20 N·m somewhere: peak |tau|", top, MOTOR_LIMIT_NM, top > MOTOR_LIMIT_NM, "N·m"))

    table = "\n\n".join([
        f"seed 002 robot (chen2003, l1 = l2 = 0.6 m assumed): 900 mm line ({LINE_START[0]:g}, {LINE_START[1]:g}) -> "
        f"({LINE_END[0]:g}, {LINE_END[1]:g}) m at {SPEED_M_S:g} m/s, 4-5-6-7 speed ramps of {RAMP_S:g} s "
        f"({line.duration:g} s + {HOLD_S:g} s at rest), kp = (3000, 2000), kv = (230, 210), |tau| <= 20 N·m, "
        f"{rate_hz:g} Hz; errors in mrad (absolute link angles), torques in N·m (law output), time at the limit in s",
        format_table(["law", "load", "peak |e1|", "peak |e2|", "rms e1", "rms e2", "peak |tau1|", "peak |tau2|",
                      "t@20 1", "t@20 2"], track_rows),
        "Fig. 3: PD with kp1 = kp2 = 3300, kv1 = kv2 = 250 against the 20 N·m motor limit",
        format_table(["load", "peak |tau1|", "peak |tau2|", "t>20 1 s", "t>20 2 s", "kp=(3000,2000): |tau1|",
                      "|tau2|", "inv. dyn. |tau1|", "|tau2|", "peak |e1| mrad", "peak |e2| mrad"], fig3_rows),
        f"OM-X (omx_x, |u| <= 4 N·m, Table III {OMX_GAINS.upper()} gains, {omx_rate_hz:g} Hz): seed 000's 4-5-6-7 move "
        f"q 0 -> (pi/4, -pi/4, pi/4, -pi/3) in {move_s:g} s + {OMX_HOLD_S:g} s at rest; payload in the plant only; "
        "errors mrad",
        format_table(["law", "payload", "peak |e1|", "peak |e2|", "peak |e3|", "peak |e4|", "final max |e|",
                      "peak |u| N·m", "t at 4 N·m s"], omx_rows)])
    result = StudyResult(
        "seed 002 §4: PD (eq. 2), PD + feedforward (eq. 5) and modified PD + feedforward (eq. 7) tracking, "
        "Figs. 1-3, and the same laws on the OM-X", table, checks)
    result.data = data
    output_dir.mkdir(parents=True, exist_ok=True)
    result.files.append(_save_csv(output_dir / "tracking_chen2003.csv", runs))
    if plot:
        result.files += _plot_chen(output_dir, runs)
        result.files.append(_plot_omx(output_dir / "tracking_omx.png", omx))
    return result


def _omx_runs(rate_hz, move_s):
    robot = load_robot(OMX)
    move = verification_move(robot, move_s)
    t = np.arange(int(round((move_s + OMX_HOLD_S) * rate_hz)) + 1) / rate_hz
    reference = move.sample(t)
    kp, kd = report.paper_gains(OMX_GAINS)
    from omx_sim_driver.servo import load_servo_params

    servo = load_servo_params("xm430_w350")
    limit = 4.0
    rows = [(name, kp, kd) for name in LAWS]
    runs = {load: simulate(robot, servo, reference, rows, payload_kg=load, rate_hz=rate_hz, substeps=1,
                           torque_limit=limit) for load in (0.0, OMX_PAYLOAD_KG)}
    figures = {}
    for load, r in runs.items():
        for b, name in enumerate(LAWS):
            figures[name, load] = (_peak(r.e[b]), _rms(r.e[b]), r.e[b, -1], metrics.torque_usage(r.t, r.u[b], limit))
    return {"runs": runs, "figures": figures}


def _save_csv(path: Path, runs) -> Path:
    first = next(iter(runs.values()))
    cols, head = [first.t], ["t_s"]
    names = list(LAWS) + ["pd_raised"]
    for load, r in runs.items():
        for b, name in enumerate(names):
            for i in range(r.e.shape[-1]):
                cols += [r.e[b, :, i], r.u_law[b, :, i]]
                head += [f"e{i + 1}_{name}_load{load:g}_rad", f"tau{i + 1}_{name}_load{load:g}_Nm"]
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(head), comments="", fmt="%.10g")
    return path


def _plot_chen(output_dir: Path, runs) -> list[Path]:
    plt = pyplot()
    files = []
    for fig_no, load in ((1, 0.0), (2, LOAD_KG)):
        r = runs[load]
        fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
        for ax, (b, name) in zip(axes, enumerate(LAWS)):
            for i in range(r.e.shape[-1]):
                ax.plot(r.t, 1e3 * r.e[b, :, i], color=f"C{i}", label=f"joint {i + 1}")
            ax.set_title(f"({'abc'[b]}) {LAW_LABEL[name]}", fontsize=9)
            ax.set_ylabel("e = θd − θ (mrad)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        axes[-1].set_xlabel("t (s)")
        fig.suptitle(f"Seed 002 Fig. {fig_no}: joint errors, 900 mm line at 1 m/s, "
                     f"{'1 kg end load' if load else 'no load'}")
        fig.tight_layout()
        path = output_dir / f"tracking_fig{fig_no}_errors.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    r = runs[0.0]
    for i, ax in enumerate(axes):
        ax.plot(r.t, r.u_law[len(LAWS), :, i], color="C3", label="kp = 3300, kv = 250")
        ax.plot(r.t, r.u_law[0, :, i], color="C0", ls="--", lw=0.9, label="kp = (3000, 2000), kv = (230, 210)")
        for sign in (1, -1):
            ax.axhline(sign * MOTOR_LIMIT_NM, color="k", lw=0.6)
        ax.set_title(f"({'ab'[i]}) joint {i + 1}", fontsize=9)
        ax.set_ylabel("PD torque (N·m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Seed 002 Fig. 3: torques PD computes (before the 20 N·m limit), no load")
    fig.tight_layout()
    path = output_dir / "tracking_fig3_torques.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    return files


def _plot_omx(path: Path, omx) -> Path:
    plt = pyplot()
    runs = omx["runs"]
    loads = list(runs)
    fig, axes = plt.subplots(len(LAWS), len(loads), figsize=(10, 8), sharex=True, squeeze=False)
    for col, load in enumerate(loads):
        r = runs[load]
        for b, name in enumerate(LAWS):
            ax = axes[b, col]
            for i in range(r.e.shape[-1]):
                ax.plot(r.t, 1e3 * r.e[b, :, i], color=f"C{i}", label=f"joint {i + 1}")
            ax.set_title(f"{LAW_LABEL[name]}, payload {load:g} kg", fontsize=9)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel("e (mrad)")
        axes[0, col].legend(fontsize=7)
        axes[-1, col].set_xlabel("t (s)")
    fig.suptitle("OM-X along seed 000's 4-5-6-7 move: seed 002's three laws (Table III ISE gains, 4 kHz)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
