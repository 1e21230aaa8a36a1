"""Seed 001 on the Pelican (§5, Figs. 1–2) and its Proposition 2 (robustness): `omx_study pelican | robustness`.

The robot is config/robots/pelican (g = 9.8 gives eq. 36: 11.4961 sin q1 + 0.4591 sin(q1 + q2)); the motors are
config/servos/pelican_motors (Baldor MT-4060, K_m = N K_a = (8.595, 5.73) N·m/A, R_a = (2.3, 1.2) Ω, L assumed
(9.6, 4.6) mH, K_b = K_m) simulated by `omx_sim_driver.servo` with motor_model dc_motor: the armature circuit of
seed 001 eqs. (1)–(2) behind the current amplifier u = β(I* − I) of eq. (33), β = r_a = 698 Ω. Initial state
zero, as in the paper.

How gains (37) and (38) reach this package's laws. They are the voltage-level gains K̄p (V/rad), K̄d (V·s/rad)
of controller (11), u = −r_a I + K̄p q̃ − K̄d q̇ + R K_m⁻¹ g(q_d), R = R_a + r_a. The servo's amplifier already
applies u = β I* − β I, so with β = r_a (11) is obtained exactly by the goal current I* = v / β with
v = K̄p q̃ − K̄d q̇ + R K_m⁻¹ g(q_d) (`laws.pd_desired_gravity_voltage`). That law is R K_m⁻¹ times the
torque-level `laws.pd_desired_gravity` with K_p = K_m R⁻¹ K̄p, K_d = K_m R⁻¹ K̄d (seed 001 Comment 3): once the
electrical transient is over (İ ≈ 0), eq. (1) gives (R_a + β) I = β I* − K_b q̇, so τ = K_m I = K_p q̃ − (K_d + K_m R⁻¹ K_b) q̇ + g(q_d),
which is the closed loop (16) with the paper's K_p: (37) gives K_p = (14.1143, 3.2780) N·m/rad as printed,
K_d = (6.750, 0.738) N·m·s/rad; (38) gives K_p = (30.05, 30.08), K_d = (7.02, 3.03) (the paper: 30 and (7, 3), converted "with a 10 %
uncertainty in R_a"; neither the exact nor a 10 % larger R_a gives 2448 / 3670 V/rad exactly: gaps of 0.15 /
0.25 % in K_p, 0.3 / 1.1 % in K_d).
The back-EMF adds K_m R⁻¹ K_b = (0.105, 0.047) N·m·s/rad of damping; the electrical time constants
L/(R_a + β) = (13.7, 6.6) µs make the current follow I* at once. The *commanded* torque K_m I* = (R/β)·τ_law is
(0.33, 0.17) % above the law's: a user who converts a torque command with I* = K_m⁻¹ τ* (eq. 34, the "torque
control" of §4.3) gets ε = β R⁻¹ = (0.9967, 0.9983) and a steady-state error; the robustness study has that row.

Desired positions: q_d = (π/10, π/30) with (38), as in Kelly et al. (2005); with (37) the text reads
q_d1 = 1.6·π/10 and q_d2 = 8·π/30 (the denominators are illegible in the print; these are chosen so that both
runs reach the same peak torques, which is the paper's claim and a check here). Peaks are taken from the
samples at the control rate (one period after the step); the table also gives τ(0+) = K_p q_d + g(q_d).

Robustness (Proposition 2): with estimates g_e(q_d), K_me, R_e in (11) the equilibria satisfy eq. (28),
K_p q̃* = g(q*) − ε g_e(q_d), q* = q_d − q̃*, ε = K_m R⁻¹ R_e K_me⁻¹; they are unique when (23) holds.
`equilibria` looks for all solutions: every solution has |K_pi q̃*_i| ≤ max|g_i| + |ε g_e,i| (max over the 2π
period of revolute-joint gravity), and a damped-Newton multistart (41 starts per axis) covers that box; each is classified by the Hessian (30),
∂g/∂q + K_p (positive definite = a minimum of P_e, stable).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..laws import pd_desired_gravity_voltage
from ..model import load_robot
from ..model.gain_bounds import gravity_bounds
from .common import Check, StudyResult, format_table, pyplot

ROBOT = "pelican"
MOTORS = "pelican_motors"

# seed 001 §5, as printed
PAPER_BOUNDS_NM_RAD = np.array([12.4143, 0.9182])            # eq. (23) with (36)
PAPER_KELLY_KG = 23.94                                       # eq. (4), Kelly et al. (2005)
PAPER_KP_37 = np.array([14.1143, 3.2780])                    # K_m R⁻¹ K̄p of (37)
PAPER_KP_38 = np.array([30.0, 30.0])                         # Kelly et al.'s K_p, equivalent to (38)
PAPER_KD_38 = np.array([7.0, 3.0])                           # K_m R⁻¹ K̄d of (38)
TORQUE_LIMIT_NM = np.array([15.0, 4.0])                      # Campa et al. (2004)


@dataclass(frozen=True)
class GainSet:
    """A voltage-level gain set of controller (11) and the desired position it is run with."""

    name: str
    kp_v: np.ndarray     # K̄p, V/rad
    kd_v: np.ndarray     # K̄d, V·s/rad
    qd: np.ndarray       # rad


GAINS_37 = GainSet("(37)", np.array([1150.0, 400.0]), np.array([550.0, 90.0]),
                   np.array([1.6 * np.pi / 10.0, 8.0 * np.pi / 30.0]))
GAINS_38 = GainSet("(38)", np.array([2448.0, 3670.0]), np.array([572.0, 370.0]),
                   np.array([np.pi / 10.0, np.pi / 30.0]))

FINAL_ERROR_RAD = 1e-3          # "asymptotic convergence" check of `pelican`
EQUAL_PEAKS_REL = 0.10          # both gain sets reach the same peak torques (Fig. 2)
BOUND_TOL_NM_RAD = 1e-3         # eq. (23) bounds vs the paper's 4 decimals
KG_TOL_REL = 0.002              # k_g: the model's g = 9.8 vs Kelly's 9.81 is 0.1 %
EQUILIBRIUM_TOL_RAD = 1e-4      # `robustness`: simulated final error vs the solved q̃* of eq. (28)


# ------------------------------------------------------------------------------------------------- motors
@dataclass(frozen=True)
class Motors:
    """The joint-level constants of the DC motors + current amplifier (config/servos/pelican_motors.yaml)."""

    torque_constant: np.ndarray   # K_m = N K_a, N·m/A
    armature_ohm: np.ndarray      # R_a, Ω
    loop_gain_ohm: np.ndarray     # β = r_a, Ω
    inductance_h: np.ndarray      # L, H (assumed, see the YAML)
    back_emf: np.ndarray          # K_b, V·s/rad

    @property
    def resistance_ohm(self) -> np.ndarray:
        """R = R_a + r_a of seed 001 eq. (11), Ω."""
        return self.armature_ohm + self.loop_gain_ohm

    def torque_gain(self, gain_v):
        """K_m R⁻¹ · (V/rad or V·s/rad) -> N·m/rad or N·m·s/rad (seed 001 Comment 3)."""
        return self.torque_constant / self.resistance_ohm * np.asarray(gain_v, dtype=float)


def load_motors(servo_params) -> Motors:
    d = servo_params.dc_motor
    n = len(np.atleast_1d(servo_params.torque_constant_nm_per_a))
    full = lambda x: np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()   # noqa: E731
    return Motors(full(servo_params.torque_constant_nm_per_a), full(d.resistance_ohm), full(d.current_loop_gain_ohm),
                  full(d.inductance_h), full(d.back_emf_v_s_per_rad))


def load_pelican():
    """(robot, servo params, Motors) of both Pelican studies: config/robots/pelican and config/servos/pelican_motors."""
    from omx_sim_driver.servo import load_servo_params

    params = load_servo_params(MOTORS)
    return load_robot(ROBOT), params, load_motors(params)


@dataclass(frozen=True)
class Estimate:
    """What the controller believes (Proposition 2): g_e = gravity_scale·g, K_me, R_e = R_ae + r_ae."""

    name: str
    gravity_scale: float = 1.0
    torque_constant_scale: float = 1.0
    resistance_scale: float = 1.0       # on R = R_a + r_a
    armature_scale: float = 1.0         # on R_a only
    ignore_armature: bool = False       # R_e = r_a: a torque command converted with I* = K_m⁻¹ τ* (§4.3)

    def torque_constant(self, motors: Motors) -> np.ndarray:
        return self.torque_constant_scale * motors.torque_constant

    def resistance(self, motors: Motors) -> np.ndarray:
        armature = 0.0 if self.ignore_armature else self.armature_scale * motors.armature_ohm
        return self.resistance_scale * (armature + motors.loop_gain_ohm)

    def epsilon(self, motors: Motors) -> np.ndarray:
        """ε = K_m R⁻¹ R_e K_me⁻¹ of seed 001 eq. (27) (per joint)."""
        return motors.torque_constant / motors.resistance_ohm * self.resistance(motors) / self.torque_constant(motors)

    def robot(self, robot):
        """The controller's model: the plant's with gravity scaled (g_e = gravity_scale · g)."""
        if self.gravity_scale == 1.0:
            return robot
        return dataclasses.replace(robot, gravity_vector=self.gravity_scale * np.asarray(robot.gravity_vector))


EXACT = Estimate("exact")


# ------------------------------------------------------------------------------------------------ simulation
@dataclass
class Run:
    """A batch of B closed-loop runs sampled at the control rate: t (N,), q, dq, tau (B, N, n)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray          # K_m I, the torque the motors produce (what Fig. 2 shows), N·m
    goal_current: np.ndarray  # I*, A


def simulate(robot, servo_params, qd, kp_v, kd_v, estimates, *, duration_s, rate_hz=1000.0, substeps=4,
             q0=None) -> Run:
    """Controller (11) (`laws.pd_desired_gravity_voltage`, goal current I* = v/β, eq. 33) on the DC-motor plant.

    qd, kp_v, kd_v: (B, n); estimates: B `Estimate`s. Returns the samples t = 0, T, …, duration.
    """
    from omx_sim_driver.plant import Plant
    from omx_sim_driver.servo import ServoBank

    qd, kp_v, kd_v = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (qd, kp_v, kd_v))
    batch, n = qd.shape
    motors = load_motors(servo_params)
    servos = ServoBank(servo_params, (batch, n), motor_model="dc_motor")
    plant = Plant(robot, servos, rate_hz=rate_hz, substeps=substeps, q0=q0)
    plant.warm_up()
    groups = {}                       # one controller model per gravity estimate
    for row, est in enumerate(estimates):
        groups.setdefault(est.gravity_scale, (est.robot(robot), []))[1].append(row)
    groups = [(model, np.array(rows)) for model, rows in groups.values()]
    k_me = np.array([e.torque_constant(motors) for e in estimates])
    r_e = np.array([e.resistance(motors) for e in estimates])
    beta = motors.loop_gain_ohm
    steps = int(round(duration_s * rate_hz))
    q = np.empty((batch, steps + 1, n))
    dq, tau, goal = np.empty_like(q), np.zeros_like(q), np.zeros_like(q)
    q[:, 0], dq[:, 0] = plant.q, plant.dq
    volts = np.empty((batch, n))
    for k in range(steps):
        qk, dqk = plant.q, plant.dq
        for model, rows in groups:
            volts[rows] = pd_desired_gravity_voltage(model, qk[rows], dqk[rows], qd[rows], 0.0, 0.0, kp_v[rows],
                                                     kd_v[rows], k_me[rows], r_e[rows])
        goal[:, k] = volts / beta                                 # eq. (33): u = β(I* − I) = v − r_a I
        plant.step(goal[:, k])
        q[:, k + 1], dq[:, k + 1] = plant.q, plant.dq
        tau[:, k + 1] = plant.report()[3]
    goal[:, steps] = goal[:, steps - 1]
    return Run(np.arange(steps + 1) / rate_hz, q, dq, tau, goal)


def settling_time(t, error, band):
    """First time after which max_i |e_i| stays ≤ band (s); inf if it never does."""
    inside = np.abs(error).max(axis=-1) <= band
    outside = np.flatnonzero(~inside)
    if len(outside) == 0:
        return float(t[0])
    return float(t[outside[-1] + 1]) if outside[-1] + 1 < len(t) else float("inf")


# ------------------------------------------------------------------------------------------------ equilibria
def equilibria(robot, kp, qd, offset, grid: int = 41, tol: float = 1e-10) -> np.ndarray:
    """All solutions q̃* (m, n) of seed 001 eq. (28): K_p q̃ − g(q_d − q̃) + ε g_e(q_d) = 0, `offset` = ε g_e(q_d).

    Every solution lies in the box |q̃_i| ≤ (max|g_i| + |offset_i|) / K_pi; Newton from a grid^n multistart over
    it, roots kept when |residual| < tol and merged within 1e-7 rad. Sorted by |q̃*|.
    """
    kp, qd, offset = (np.asarray(x, dtype=float) for x in (kp, qd, offset))
    n = len(kp)
    axes = [np.linspace(-np.pi, np.pi, 73)] * n
    torus = np.stack(np.meshgrid(*axes), -1).reshape(-1, n)   # gravity of revolute joints is 2π-periodic
    g_max = np.abs(robot.gravity(torus)).max(axis=0)
    half = (g_max + np.abs(offset)) / kp * 1.02 + 1e-9
    starts = np.stack(np.meshgrid(*[np.linspace(-h, h, grid) for h in half]), -1).reshape(-1, n)

    def residual(e):
        return kp * e - robot.gravity(qd - e) + offset

    e = starts.copy()
    for _ in range(60):
        jac = np.diag(kp) + robot.gravity_jacobian(qd - e)        # ∂F/∂q̃ = K_p + ∂g/∂q (eq. 30)
        step = np.linalg.solve(jac, residual(e)[..., None])[..., 0]
        limit = np.maximum(1.0, np.abs(step).max(axis=-1, keepdims=True) / 0.5)   # damped: ≤ 0.5 rad a step
        e = np.clip(e - step / limit, -2 * half, 2 * half)
    ok = np.abs(residual(e)).max(axis=-1) < tol
    roots = []
    for r in e[ok]:
        if not any(np.abs(r - s).max() < 1e-7 for s in roots):
            roots.append(r)
    roots = np.array(sorted(roots, key=lambda r: float(np.abs(r).sum()))).reshape(-1, n)
    return roots


def hessian_min_eig(robot, kp, qd, error):
    """Smallest eigenvalue of seed 001 eq. (30), ∂g/∂q(q_d − q̃) + K_p, N·m/rad (> 0: a stable minimum)."""
    return float(np.linalg.eigvalsh(robot.gravity_jacobian(np.asarray(qd) - error) + np.diag(kp)).min())


# ------------------------------------------------------------------------------------------------ helpers
def _fmt(v, digits=4):
    return "(" + ", ".join(f"{x:.{digits}f}" for x in np.atleast_1d(v)) + ")"


def _floats(v):
    return [float(x) for x in np.atleast_1d(v)]


def _jsonable(result: StudyResult, data: dict) -> StudyResult:
    result.data = data          # the table's numbers keyed by row and column (omx_study --json)
    return result


def _save_csv(path: Path, run: Run, labels, qd) -> Path:
    cols = [run.t]
    head = ["t_s"]
    for b, label in enumerate(labels):
        tag = label.strip("()").replace(" ", "_")
        for i in range(run.q.shape[-1]):
            cols += [qd[b][i] - run.q[b, :, i], run.tau[b, :, i]]
            head += [f"err{i + 1}_{tag}_rad", f"tau{i + 1}_{tag}_Nm"]
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(head), comments="", fmt="%.10g")
    return path


# ------------------------------------------------------------------------------------------------ pelican
def run_pelican(output_dir: Path, duration_s: float = 5.0, rate_hz: float = 1000.0, substeps: int = 4,
                plot: bool = True) -> StudyResult:
    """Seed 001 §5: bounds (23) and k_g (4) from the model; (37) and (38) through the DC motors (Figs. 1–2)."""
    robot, params, motors = load_pelican()
    bounds = gravity_bounds(robot)

    sets = [GAINS_37, GAINS_38]
    kp = {s.name: motors.torque_gain(s.kp_v) for s in sets}
    kd = {s.name: motors.torque_gain(s.kd_v) for s in sets}
    # eq. (13): K_d = L⁻¹ K̄d − R⁻¹ K̄p must be positive (L assumed: seed 001's exponent is lost)
    kd13 = {s.name: s.kd_v / motors.inductance_h - s.kp_v / motors.resistance_ohm for s in sets}
    run = simulate(robot, params, [s.qd for s in sets], [s.kp_v for s in sets], [s.kd_v for s in sets],
                   [EXACT, EXACT], duration_s=duration_s, rate_hz=rate_hz, substeps=substeps)
    errors = np.array([s.qd for s in sets])[:, None, :] - run.q           # (B, N, n)
    final = np.abs(errors[:, -1]).max(axis=-1)
    peaks = np.abs(run.tau).max(axis=1)                                    # (B, n)
    settle = [settling_time(run.t, errors[b], FINAL_ERROR_RAD) for b in range(len(sets))]
    peak_gap = np.abs(peaks[0] - peaks[1]) / peaks[1]
    # τ(0+) = K_p q̃(0) + g(q_d): the torque the current reaches within L/(R_a + β) ≈ 14 µs of the step (q = 0);
    # the sampled peaks (control rate) are taken one period later, after −K_d q̇ has started to act
    tau0 = {s.name: kp[s.name] * s.qd + robot.gravity(s.qd) for s in sets}

    bound_values = [(f"joint{i + 1}", float(bounds.proportional[i]), float(PAPER_BOUNDS_NM_RAD[i]))
                    for i in range(robot.n)] + [("k_g (eq. 4)", bounds.kelly_kg, PAPER_KELLY_KG)]
    bound_rows = [[name, f"{model:.4f}", f"{paper:.4f}", f"{model - paper:+.1e}"]
                  for name, model, paper in bound_values]
    gain_rows, run_rows = [], []
    for b, s in enumerate(sets):
        gain_rows.append([s.name, _fmt(s.kp_v, 0), _fmt(s.kd_v, 0), _fmt(kp[s.name]), _fmt(kd[s.name]),
                          "yes" if np.all(kp[s.name] > bounds.proportional) else "no",
                          "yes" if kp[s.name].min() > bounds.kelly_kg else "no"])
        run_rows.append([s.name, _fmt(s.qd), _fmt(peaks[b], 3), _fmt(tau0[s.name], 3), f"{final[b]:.1e}",
                         f"{settle[b]:.3f}"])
    table = "\n\n".join([
        format_table(["", "eq. 23 bound, model N·m/rad", "paper", "model - paper"], bound_rows),
        format_table(["gains", "Kp_bar V/rad", "Kd_bar V·s/rad", "Kp = Km R^-1 Kp_bar", "Kd = Km R^-1 Kd_bar",
                      "eq. 23", "min Kp > k_g"], gain_rows),
        format_table(["gains", "q_d rad", "peak |tau| N·m (sampled)", "tau(0+) = Kp q_d + g(q_d)",
                      f"final |e| rad ({duration_s:g} s)",
                      f"t to |e| <= {FINAL_ERROR_RAD:g} rad, s"], run_rows)])

    checks = [Check(f"eq. 23 bound joint{i + 1} vs paper {PAPER_BOUNDS_NM_RAD[i]}",
                    float(abs(bounds.proportional[i] - PAPER_BOUNDS_NM_RAD[i])), BOUND_TOL_NM_RAD,
                    bool(abs(bounds.proportional[i] - PAPER_BOUNDS_NM_RAD[i]) <= BOUND_TOL_NM_RAD), "N·m/rad")
              for i in range(robot.n)]
    kg_rel = abs(bounds.kelly_kg - PAPER_KELLY_KG) / PAPER_KELLY_KG
    checks.append(Check("k_g (eq. 4) vs paper 23.94, relative", kg_rel, KG_TOL_REL, bool(kg_rel <= KG_TOL_REL)))
    kp_rel = float(np.abs(kp["(37)"] / PAPER_KP_37 - 1).max())
    checks.append(Check("K_m R^-1 Kp_bar of (37) vs paper (14.1143, 3.2780), relative", kp_rel, 1e-4,
                        bool(kp_rel <= 1e-4)))
    kd_rel = float(np.abs(kd["(38)"] / PAPER_KD_38 - 1).max())
    checks.append(Check("K_m R^-1 Kd_bar of (38) vs paper (7, 3), relative", kd_rel, 0.02, bool(kd_rel <= 0.02)))
    margin37 = float((kp["(37)"] - bounds.proportional).min())
    checks.append(Check("(37) satisfies eq. 23: min_i (Kp_i - bound_i)", margin37, 0.0, margin37 > 0, "N·m/rad"))
    below_kg = float(kp["(37)"].max() - bounds.kelly_kg)
    checks.append(Check("(37) does not satisfy min Kp > k_g: max Kp - k_g", below_kg, 0.0, below_kg < 0, "N·m/rad"))
    kd13_min = float(min(v.min() for v in kd13.values()))
    checks.append(Check("eq. 13 K_d = L^-1 Kd_bar - R^-1 Kp_bar > 0 (both sets)", kd13_min, 0.0, kd13_min > 0,
                        "A/rad"))
    for b, s in enumerate(sets):
        checks.append(Check(f"{s.name} final error max_i |q~_i|", float(final[b]), FINAL_ERROR_RAD,
                            bool(final[b] <= FINAL_ERROR_RAD), "rad"))
        for i in range(robot.n):
            checks.append(Check(f"{s.name} peak |tau{i + 1}|", float(peaks[b, i]), float(TORQUE_LIMIT_NM[i]),
                                bool(peaks[b, i] <= TORQUE_LIMIT_NM[i]), "N·m"))
    for i in range(robot.n):
        checks.append(Check(f"equal peaks joint{i + 1}: |peak(37) - peak(38)| / peak(38)", float(peak_gap[i]),
                            EQUAL_PEAKS_REL, bool(peak_gap[i] <= EQUAL_PEAKS_REL)))
    checks.append(Check("(38) settles faster than (37): t(38) - t(37)", settle[1] - settle[0], 0.0,
                        settle[1] < settle[0], "s"))

    result = StudyResult(
        f"seed 001 §5: PD with desired gravity compensation (11) on the Pelican through the DC motors "
        f"(eqs. 1-2, current loop eq. 33, beta = r_a = 698 ohm), {duration_s:g} s at {rate_hz:g} Hz",
        table, checks)
    data = {
        "bounds": {name: {"model": model, "paper": paper} for name, model, paper in bound_values},
        "gains": {s.name: {"Kp_bar_V_rad": _floats(s.kp_v), "Kd_bar_V_s_rad": _floats(s.kd_v),
                           "Kp_Nm_rad": _floats(kp[s.name]), "Kd_Nm_s_rad": _floats(kd[s.name]),
                           "Kd_eq13": _floats(kd13[s.name]),
                           "eq23_holds": bool(np.all(kp[s.name] > bounds.proportional)),
                           "kg_criterion_holds": bool(kp[s.name].min() > bounds.kelly_kg)} for s in sets},
        "runs": {s.name: {"qd_rad": _floats(s.qd), "peak_torque_Nm": _floats(peaks[b]),
                          "initial_torque_Nm": _floats(tau0[s.name]),
                          "final_error_rad": float(final[b]), "settling_time_s": settle[b]}
                 for b, s in enumerate(sets)},
    }
    output_dir.mkdir(parents=True, exist_ok=True)
    result.files.append(_save_csv(output_dir / "pelican_figs1_2.csv", run, [s.name for s in sets],
                                  [s.qd for s in sets]))
    if plot:
        result.files += _plot_pelican(output_dir, run, errors, sets)
    return _jsonable(result, data)


def _plot_pelican(output_dir, run, errors, sets):
    plt = pyplot()
    files = []
    styles = {"(37)": "--", "(38)": "-"}
    for fig_name, series, ylabel, title in (
            ("pelican_fig1_errors.png", errors, "position error q~ (rad)", "Fig. 1: position errors"),
            ("pelican_fig2_torques.png", run.tau, "torque K_m I (N·m)", "Fig. 2: torques produced")):
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        for i, ax in enumerate(axes):
            for b, s in enumerate(sets):
                ax.plot(run.t, series[b, :, i], styles[s.name], color=f"C{i}", label=f"gains {s.name}")
            ax.set_ylabel(f"joint {i + 1}: {ylabel}")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        axes[0].set_title(f"Seed 001 {title} (dashed: (37), solid: (38))")
        axes[-1].set_xlabel("time (s)")
        fig.tight_layout()
        path = output_dir / fig_name
        fig.savefig(path, dpi=120)
        plt.close(fig)
        files.append(path)
    return files


# ------------------------------------------------------------------------------------------------ robustness
@dataclass(frozen=True)
class RobustCase:
    name: str
    kp_nm: np.ndarray         # torque-level K_p (N·m/rad); K̄p = R K_m⁻¹ K_p
    kd_v: np.ndarray          # K̄d, V·s/rad
    qd: np.ndarray
    estimate: Estimate
    expect_unique: bool = True


QD_UPPER = np.array([0.8 * np.pi, 0.0])      # joint 1 above the horizontal: gravity destabilising there
BELOW_BOUND_KP = np.array([6.0, 3.2780])     # joint 1 below its eq. 23 bound 12.4143, joint 2 as in (37)


def robustness_cases(motors: Motors) -> list[RobustCase]:
    """Prop. 2 with 10 % errors in g(q_d), K_m and R, one at a time and together; runs below the bound.

    At q_d = (0.8π, 0) the over-compensating errors put the unique q* beyond the ±π joint stop of the model
    (config/robots/pelican.yaml), so that pair uses the under-compensating signs (−10 % g, +10 % K_m, −10 % R).
    """
    kp37, kp38 = motors.torque_gain(GAINS_37.kp_v), motors.torque_gain(GAINS_38.kp_v)
    over = Estimate("g_e 1.1 g, K_me 0.9 K_m, R_e 1.1 R", gravity_scale=1.1, torque_constant_scale=0.9,
                    resistance_scale=1.1)
    under = Estimate("g_e 0.9 g, K_me 1.1 K_m, R_e 0.9 R", gravity_scale=0.9, torque_constant_scale=1.1,
                     resistance_scale=0.9)
    rows = [(EXACT, GAINS_37), (Estimate("g_e = 1.1 g(q_d)", gravity_scale=1.1), GAINS_37),
            (Estimate("K_me = 1.1 K_m", torque_constant_scale=1.1), GAINS_37),
            (Estimate("R_e = 1.1 R", resistance_scale=1.1), GAINS_37),
            (Estimate("R_ae = 1.1 R_a (Comment 5)", armature_scale=1.1), GAINS_37),
            (Estimate("R_e = r_a: I* = K_m^-1 tau* (§4.3)", ignore_armature=True), GAINS_37),
            (over, GAINS_37), (under, GAINS_37), (over, GAINS_38), (under, GAINS_38)]
    cases = [RobustCase(f"{g.name} {e.name}", kp37 if g is GAINS_37 else kp38, g.kd_v, g.qd, e) for e, g in rows]
    cases.append(RobustCase(f"(37) at q_d = (0.8 pi, 0), {under.name}", kp37, GAINS_37.kd_v, QD_UPPER, under))
    for est in (EXACT, under):
        cases.append(RobustCase(f"below bound: Kp = (6, 3.278), q_d = (0.8 pi, 0), {est.name}", BELOW_BOUND_KP,
                                GAINS_37.kd_v, QD_UPPER, est, expect_unique=False))
    return cases


def run_robustness(output_dir: Path, duration_s: float = 20.0, rate_hz: float = 1000.0, substeps: int = 2,
                   plot: bool = True) -> StudyResult:
    """Seed 001 Proposition 2: simulated final errors against the solutions of eq. (28)."""
    robot, params, motors = load_pelican()
    bounds = gravity_bounds(robot).proportional
    cases = robustness_cases(motors)
    kp_v = [c.kp_nm * motors.resistance_ohm / motors.torque_constant for c in cases]   # K̄p = R K_m⁻¹ K_p
    run = simulate(robot, params, [c.qd for c in cases], kp_v, [c.kd_v for c in cases],
                   [c.estimate for c in cases], duration_s=duration_s, rate_hz=rate_hz, substeps=substeps)
    rows, data, checks = [], {}, []
    solved_lines = []
    for b, c in enumerate(cases):
        eps = c.estimate.epsilon(motors)
        offset = eps * c.estimate.robot(robot).gravity(c.qd)            # ε g_e(q_d)
        roots = equilibria(robot, c.kp_nm, c.qd, offset)
        sim_err = c.qd - run.q[b, -1]
        nearest = roots[np.argmin(np.abs(roots - sim_err).max(axis=-1))] if len(roots) else np.full(robot.n, np.nan)
        gap = float(np.abs(sim_err - nearest).max())
        holds = bool(np.all(c.kp_nm > bounds))
        stable = [hessian_min_eig(robot, c.kp_nm, c.qd, r) > 0 for r in roots]
        inside = [bool(robot.within_limits(c.qd - r)) for r in roots]
        residual_speed = float(np.abs(run.dq[b, -1]).max())
        rows.append([str(b), c.name, _fmt(eps, 5), "yes" if holds else "NO", f"{len(roots)} ({sum(inside)})", _fmt(nearest, 5),
                     _fmt(sim_err, 5), f"{gap:.1e}"])
        solved_lines.append((c, roots, stable, inside))
        data[c.name] = {"epsilon": _floats(eps), "eps_ge_qd_Nm": _floats(offset), "Kp_Nm_rad": _floats(c.kp_nm),
                        "qd_rad": _floats(c.qd), "eq23_holds": holds,
                        "equilibria_rad": [_floats(r) for r in roots], "equilibria_stable": stable,
                        "equilibria_within_limits": inside,
                        "solved_error_rad": _floats(nearest), "simulated_error_rad": _floats(sim_err),
                        "sim_minus_solved_rad": gap, "final_speed_rad_s": residual_speed}
        if c.expect_unique:
            checks.append(Check(f"{c.name}: |q~ sim - q~* eq. 28|", gap, EQUILIBRIUM_TOL_RAD,
                                bool(gap <= EQUILIBRIUM_TOL_RAD), "rad"))
            checks.append(Check(f"{c.name}: number of equilibria (bound holds: {holds})", float(len(roots)), 1.0,
                                holds and len(roots) == 1))
        else:
            settled = float(np.abs(sim_err).max())
            checks.append(Check(f"{c.name}: number of equilibria > 1 (bound fails)", float(len(roots)), 1.0,
                                (not holds) and len(roots) > 1))
            checks.append(Check(f"{c.name}: settles at a solved equilibrium, |q~ sim - q~*|", gap,
                                EQUILIBRIUM_TOL_RAD, bool(gap <= EQUILIBRIUM_TOL_RAD), "rad"))
            checks.append(Check(f"{c.name}: what goes wrong: final |q~| far from q_d", settled, 0.1,
                                settled > 0.1, "rad"))
    table = format_table(["#", "case", "epsilon", "eq. 23", "#eq. (in limits)", "q~* solved (eq. 28) rad",
                          "q~ simulated rad", "|sim - solved|"], rows)
    notes = []
    for c, roots, stable, inside in solved_lines:
        if c.expect_unique:
            continue
        notes.append(f"{c.name}: equilibria of eq. 28 (q~*, Hessian eq. 30):")
        notes += [f"    q~* = {_fmt(r, 4)} rad  {'stable (PD)' if s else 'saddle (not PD)'}"
                  f"{'' if ok else ', beyond the joint stops'}" for r, s, ok in zip(roots, stable, inside)]
    result = StudyResult(
        f"seed 001 Proposition 2: PD with desired gravity compensation (11) with estimates g_e, K_me, R_e on the "
        f"Pelican's DC-motor plant, {duration_s:g} s at {rate_hz:g} Hz; bounds eq. 23 = {_fmt(bounds)} N·m/rad",
        table + ("\n\n" + "\n".join(notes) if notes else ""), checks)
    output_dir.mkdir(parents=True, exist_ok=True)
    errors = np.array([c.qd for c in cases])[:, None, :] - run.q
    path = output_dir / "robustness.csv"            # errors at 100 Hz (every case numbered as in the plot)
    keep = np.unique(np.r_[np.arange(0, len(run.t), max(1, int(round(rate_hz / 100.0)))), len(run.t) - 1])
    cols, head = [run.t[keep]], ["t_s"]
    for b in range(len(cases)):
        for i in range(robot.n):
            cols.append(errors[b, keep, i])
            head.append(f"err{i + 1}_case{b}_rad")
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(head), comments="", fmt="%.12g")
    result.files.append(path)
    if plot:
        result.files.append(_plot_robustness(output_dir / "robustness_errors.png", run, errors, cases,
                                             [data[c.name]["solved_error_rad"] for c in cases]))
    return _jsonable(result, {"cases": data, "bounds_Nm_rad": _floats(bounds)})


def _plot_robustness(path, run, errors, cases, solved):
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for i, ax in enumerate(axes):
        for b, c in enumerate(cases):
            line, = ax.plot(run.t, errors[b, :, i], "-" if b < 10 else "--", lw=1.0, label=f"{b}: {c.name}")
            ax.axhline(solved[b][i], color=line.get_color(), ls=":", lw=0.8)
        ax.set_ylabel(f"q~{i + 1} (rad)")
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.grid(alpha=0.3)
    axes[0].set_title("Seed 001 Prop. 2: errors (solid) and solved equilibria of eq. 28 (dotted)")
    axes[0].legend(fontsize=6, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
