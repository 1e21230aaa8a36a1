"""Seed 000 §IV.A, Fig. 3: verification of the dynamic model along a 4-5-6-7 pick-and-place move.

θ_init = (0, atan(128/24), −atan(128/24), 0) and θ_final = θ_init + (π/4, π/4, −π/4, π/3) in the paper's DH
angles (URDF q from 0 to (π/4, −π/4, π/4, −π/3)). The paper gives no duration: this study takes 2 s, sampled
at 1 kHz. The torques τ = B θ̈ + C θ̇ + G of this package's Euler–Lagrange model (seed 000 eq. 44) are compared
with Pinocchio's RNEA on the same URDF (the paper compared with Simscape). Check: max |Δτ| ≤ 1e-9 N·m.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..model import load_robot
from ..model.pinocchio_ref import pinocchio_model
from ..references import PolynomialMove
from .common import Check, StudyResult, format_table

DH_DISPLACEMENT = np.array([np.pi / 4, np.pi / 4, -np.pi / 4, np.pi / 3])   # rad, seed 000 §IV.A
TOLERANCE_NM = 1e-9


def verification_move(robot, duration_s: float) -> PolynomialMove:
    """The Fig. 3 move in URDF angles."""
    kin = robot.kinematics
    return PolynomialMove(kin.from_dh(kin.theta_offset), kin.from_dh(kin.theta_offset + DH_DISPLACEMENT), duration_s)


def run(output_dir: Path, duration_s: float = 2.0, rate_hz: float = 1000.0, plot: bool = True) -> StudyResult:
    import pinocchio as pin

    robot = load_robot("omx_x")
    move = verification_move(robot, duration_s)
    t = np.arange(int(round(duration_s * rate_hz)) + 1) / rate_hz
    q, dq, ddq = move.sample(t)
    tau = robot.inverse_dynamics(q, dq, ddq)
    model, data = pinocchio_model(robot)
    tau_ref = np.array([pin.rnea(model, data, a, b, c) for a, b, c in zip(q, dq, ddq)])
    diff = np.abs(tau - tau_ref)

    rows = [[name, float(np.abs(tau[:, i]).max()), float(tau[0, i]), float(tau[-1, i]), f"{diff[:, i].max():.2e}"]
            for i, name in enumerate(robot.joint_names)]
    table = format_table(["joint", "peak |tau| N·m", "tau(0) N·m", "tau(T) N·m", "max |model - RNEA| N·m"], rows)
    result = StudyResult(
        f"seed 000 Fig. 3: inverse dynamics along the 4-5-6-7 move, T = {duration_s:g} s, {len(t)} samples "
        f"({rate_hz:g} Hz), model vs Pinocchio RNEA",
        table,
        [Check("max |B q̈ + C q̇ + G − RNEA|", float(diff.max()), TOLERANCE_NM, bool(diff.max() <= TOLERANCE_NM),
               "N·m")])
    output_dir.mkdir(parents=True, exist_ok=True)
    data_path = output_dir / "dynamics_fig3.csv"
    np.savetxt(data_path, np.column_stack([t, q, tau, tau_ref]), delimiter=",",
               header="t_s," + ",".join(f"q{i + 1}_rad" for i in range(4)) + ","
               + ",".join(f"tau{i + 1}_model_Nm" for i in range(4)) + ","
               + ",".join(f"tau{i + 1}_rnea_Nm" for i in range(4)), comments="")
    result.files.append(data_path)
    if plot:
        result.files.append(_plot(output_dir / "dynamics_fig3.png", t, tau, tau_ref, robot.joint_names))
    return result


def _plot(path: Path, t, tau, tau_ref, names) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True, height_ratios=[2, 1])
    for i, name in enumerate(names):
        line, = top.plot(t, tau[:, i], label=f"{name} model")
        top.plot(t[::50], tau_ref[::50, i], "o", ms=3, color=line.get_color(), label=f"{name} RNEA")
        bottom.semilogy(t, np.maximum(np.abs(tau[:, i] - tau_ref[:, i]), 1e-18), color=line.get_color())
    top.set_ylabel("joint torque (N·m)")
    top.set_title("Seed 000 Fig. 3: torques along the 4-5-6-7 move (model vs Pinocchio RNEA)")
    top.legend(ncol=2, fontsize=7)
    top.grid(alpha=0.3)
    bottom.axhline(TOLERANCE_NM, color="k", ls="--", lw=0.8, label="1e-9 N·m")
    bottom.set_ylabel("|difference| (N·m)")
    bottom.set_xlabel("time (s)")
    bottom.legend(fontsize=7)
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
