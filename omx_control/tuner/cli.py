"""`omx_tuner`: seed 000's GA tuning of the PD gains (issue 8) -> a gain YAML `omx_controller` loads.

    omx_tuner --criterion ise [--population 100] [--generations 90] [--seed 0] [--output FILE]
    omx_tuner --all [--output-dir DIR]            # all five, Table IV-like table, plots

Exit codes: 0 done, 2 bad arguments or files (one line on stderr), 130 interrupted (Ctrl-C / SIGTERM: the best
gains so far are written, marked interrupted, with their generation).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..cli.args import sigterm_as_ctrl_c

EXIT_USAGE, EXIT_INTERRUPTED = 2, 130


class UsageError(Exception):
    """Bad arguments or input: one line on stderr, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):   # one line, not argparse's usage block
        raise UsageError(message)


def _positive_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def _nonneg_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def _count(minimum):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
        return value
    return parse


def build_parser() -> argparse.ArgumentParser:
    from .ga import ALGORITHMS, CRITERIA, DEFAULT_BOUNDS_KD, DEFAULT_BOUNDS_KP
    p = _Parser(prog="omx_tuner", description="GA tuning of the OM-X PD gains on seed 000's π/4 step (issue 8): "
                "minimises criterion + rho·Σe²(tf) over closed-loop rollouts of the simulated driver's plant.")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--criterion", choices=sorted(CRITERIA), help="index to minimise with J0 (Table III row)")
    what.add_argument("--all", action="store_true", help="tune all five, print the Table IV-like comparison "
                      "with the Table III gains and plot the step responses")
    p.add_argument("--population", type=_count(4), default=100, help="GA population (default 100, the paper's)")
    p.add_argument("--generations", type=_count(1), default=90, help="generations (default 90, the paper's)")
    p.add_argument("--seed", type=_count(0), default=0, help="random seed (same seed, same gains; default 0)")
    p.add_argument("--duration", type=_positive_float, default=1.0, help="t_f in s (default 1.0)")
    p.add_argument("--step", type=float, default=math.pi / 4,
                   help="step in rad on every joint in DH angles (default π/4: URDF goal (s, −s, −s, −s))")
    p.add_argument("--rho", type=_nonneg_float, default=1.0e6, help="weight of Σe²(tf) (default 1e6)")
    p.add_argument("--rate", type=_positive_float, default=4000.0,
                   help="control rate in Hz, zero-order hold (default 4000; 1000 for the realtime driver)")
    p.add_argument("--law", default="pdgc", help="control law (pdgc | pd_desired_gravity | pd; default pdgc)")
    p.add_argument("--robot", default="omx_x", help="robot config name or YAML path (default omx_x)")
    p.add_argument("--torque-limit", type=_positive_float, default=4.0, help="|u| bound in N·m (default 4.0)")
    p.add_argument("--delay", type=_count(0), default=0, metavar="PERIODS",
                   help="whole periods between a sample and the period its command acts in (default 0: the "
                        "lockstep driver; 1: ros2_control's read/update/write at --rate, e.g. ROBOTIS' 100 Hz)")
    p.add_argument("--bounds-kp", type=_positive_float, nargs=2, metavar=("LO", "HI"),
                   default=DEFAULT_BOUNDS_KP, help=f"kp search range N·m/rad (default {DEFAULT_BOUNDS_KP})")
    p.add_argument("--bounds-kd", type=_positive_float, nargs=2, metavar=("LO", "HI"),
                   default=DEFAULT_BOUNDS_KD, help=f"kd search range N·m·s/rad (default {DEFAULT_BOUNDS_KD})")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="ga", help="pymoo optimiser (default ga)")
    p.add_argument("--payload", type=_nonneg_float, nargs="+", default=[0.0], metavar="KG",
                   help="plant payload(s) in kg at the end effector; several: minimise the worst cost "
                        "(the controller keeps the nominal model; default 0)")
    p.add_argument("--motor-model", choices=("ideal", "dc_motor"), default="ideal",
                   help="servo motor model (default ideal, seed 000's; dc_motor: seed 001's electrical dynamics)")
    p.add_argument("--substeps", type=_count(0), default=0, metavar="N",
                   help="integration steps per control period (default 0 = auto: 1 for the ideal motor, steps of at "
                        "most 50 us for dc_motor, 5 at 4 kHz, as the lockstep driver's auto)")
    p.add_argument("--quantize", action="store_true", help="the driver's quantize: reports in 4096 pulses/rev and 0.229 rpm, goal current in 2.69 mA")
    p.add_argument("--integrator", choices=("verlet", "heun"), default="verlet",
                   help="fast engine's integrator, --substeps steps per control period (default verlet: one "
                        "model evaluation per step; heun: two)")
    p.add_argument("--threads", type=_count(1), default=None, help="numba threads (default: all cores)")
    p.add_argument("--cluster", metavar="ADDRESS", default=None,
                   help="roll the population out on a Dask distributed cluster: a scheduler address "
                        "(tcp://host:8786) or local:N (N worker processes here); same gains as a local run "
                        "for the same seed; needs pip install '.[cluster]'")
    p.add_argument("--stable-everywhere", action="store_true",
                   help="the sample-rate constraint (with --delay) at every pose of a 9^3 grid over the joint limits, "
                        "not only along the step: for gains that run a whole arm (e.g. the real one at 100 Hz)")
    p.add_argument("--no-stability-check", action="store_true",
                   help="do not refuse gain sets that fail the controller's sample-rate check at --rate")
    p.add_argument("--output", type=Path, help="gain YAML (default tuned_<criterion>.yaml); sidecar FILE.json")
    p.add_argument("--output-dir", type=Path, default=Path("tuned"), help="--all: directory (default ./tuned)")
    p.add_argument("--no-plot", action="store_true", help="--all: skip the plots")
    p.add_argument("--apply", nargs="?", const="pdgc_controller", default=None, metavar="NODE",
                   help="load the result into a running controller (default node pdgc_controller) through its "
                        "parameter service, after the sample-rate check at --rate")
    p.add_argument("--force", action="store_true", help="--apply even if the sample-rate check fails")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def _progress(label, quiet):
    def show(g):
        if quiet:
            return
        print(f"[{label}] gen {g.generation:3d}/{g.generations}  best {g.best:.6g}  median {g.median:.4g}  "
              f"elapsed {g.elapsed_s:6.1f} s  ETA {g.eta_s:6.1f} s", file=sys.stderr, flush=True)
    return show


def stability_record(task, kp, kd) -> dict:
    """The controller's sample-rate check (omx_control.stability) at the step's start, middle and goal."""
    from omx_control import stability
    from omx_control.model import load_robot
    robot = load_robot(task.robot)
    q0 = np.asarray(task.q0, dtype=float)
    poses = {"start": q0, "mid": 0.5 * (q0 + task.goal), "goal": task.goal}
    checks = {name: stability.check_sample_rate(robot, q, kp, kd, task.rate_hz, law=task.law,
                                                delay=task.delay_periods)
              for name, q in poses.items()}
    from .constraints import workspace_poses
    grid = stability.loop_spectral_radius(robot, workspace_poses(robot), kp, kd, 1.0 / task.rate_hz, law=task.law,
                                          delay=task.delay_periods)
    return {"stable": all(c.stable for c in checks.values()),
            "max_spectral_radius": max(c.spectral_radius for c in checks.values()),
            "poses": {name: {"stable": c.stable, "spectral_radius": c.spectral_radius,
                             "message": c.message(robot.joint_names)} for name, c in checks.items()},
            "workspace": {"poses": int(grid.size), "unstable_poses": int(np.count_nonzero(grid >= 1.0)),
                          "max_spectral_radius": float(grid.max())}}


def evaluate_gains(cost_fn, kp, kd, record=False):
    """(cost, per-scenario costs dict, nominal-scenario indices dict, Rollouts of the first scenario)."""
    cost, per, results = cost_fn.evaluate(np.atleast_2d(kp), np.atleast_2d(kd), record=record)
    indices = {k: float(v[0]) for k, v in results[0].indices.items()}
    scenarios = {f"{p:g}": float(per[i, 0]) for i, p in enumerate(cost_fn.settings.payloads)}
    return float(cost[0]), scenarios, indices, results[0]


def tune_criteria(task, settings: list, quiet: bool) -> list:
    """The GAs of `settings` (one, or the five of --all side by side: `ga.tune_many`), with progress lines."""
    from . import ga
    from .cluster import ClusterError
    try:
        return ga.tune_many(task, settings, progress=[_progress(s.criterion, quiet) for s in settings])
    except ClusterError as err:
        raise UsageError(str(err)) from None


def write_result(task, settings, result, output: Path, record: bool = False):
    """A tuned result's YAML + sidecar; returns (record dict, rollouts of tuned and paper)."""
    from . import ga, report
    # the YAML holds 7 significant digits: the figures reported are those of the gains as written
    result.kp, result.kd = (np.array([float(f"{v:.7g}") for v in g]) for g in (result.kp, result.kd))
    cost_fn = ga.CostFunction(task, replace(settings, cluster=None))     # a few recorded rollouts: here
    result.cost, scenarios, indices, tuned_run = evaluate_gains(cost_fn, result.kp, result.kd, record=record)
    indices["cost"] = result.cost
    paper = None
    paper_run = None
    try:
        pkp, pkd = report.paper_gains(settings.criterion)
        pcost, pscen, pind, paper_run = evaluate_gains(cost_fn, pkp, pkd, record=record)
        paper = {"kp": pkp.tolist(), "kd": pkd.tolist(), "cost": pcost, "scenarios": pscen,
                 "indices": {**pind, "cost": pcost}}
    except ValueError:
        pass
    rec = report.summary(result, task, indices, scenarios, stability_record(task, result.kp, result.kd), paper)
    report.write_gain_yaml(output, rec)
    return rec, tuned_run, paper_run


def apply_gains(node: str, kp, kd, task, force: bool) -> str:
    """Set kp, kd on a running controller through its parameter service; refuses an unstable set."""
    try:
        from .apply import apply_to_node
    except ImportError as err:       # no rclpy in this environment
        raise RuntimeError(f"needs rclpy ({err})") from None
    return apply_to_node(node, kp, kd, task, force=force)


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as err:
        print(f"omx_tuner: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    try:
        with sigterm_as_ctrl_c():      # SIGTERM behaves like Ctrl-C: the GA stops with the best so far
            return _run(args)
    except UsageError as err:
        print(f"omx_tuner: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as err:          # an output path that cannot be written
        print(f"omx_tuner: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("omx_tuner: interrupted before a result was written", file=sys.stderr)
        return EXIT_INTERRUPTED


def _run(args) -> int:
    from omx_control.errors import ConfigError

    from . import ga, report
    from .rollout import StepTask, auto_substeps, check_task

    task = StepTask(robot=args.robot, rate_hz=args.rate, duration_s=args.duration, step_rad=args.step,
                    torque_limit_nm=args.torque_limit, law=args.law, motor_model=args.motor_model,
                    quantize=args.quantize, delay_periods=args.delay,
                    substeps=args.substeps or auto_substeps(args.motor_model, args.rate))
    try:
        check_task(task)
    except (ValueError, ConfigError) as err:
        raise UsageError(str(err)) from None
    settings = ga.TuningSettings(population=args.population, generations=args.generations, seed=args.seed,
                                 rho=args.rho, bounds_kp=tuple(args.bounds_kp), bounds_kd=tuple(args.bounds_kd),
                                 algorithm=args.algorithm, payloads=tuple(args.payload),
                                 integrator=args.integrator, threads=args.threads,
                                 stability_constraint=not args.no_stability_check, cluster=args.cluster,
                                 stable_everywhere=args.stable_everywhere)
    try:
        ga.check_settings(replace(settings, criterion=args.criterion or "ise"))
    except ValueError as err:
        raise UsageError(str(err)) from None
    if args.all and args.apply:
        raise UsageError("--apply takes one result: use it with --criterion")
    target = args.output_dir if args.all else (args.output or Path(f"tuned_{args.criterion}.yaml")).parent
    try:                             # fail now, not after the GA
        Path(target or ".").mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"cannot create the output directory {target}: {err.strerror}") from None
    if not os.access(Path(target or "."), os.W_OK):
        raise UsageError(f"output directory {target} is not writable")
    if not args.all:
        s = replace(settings, criterion=args.criterion)
        output = args.output or Path(f"tuned_{args.criterion}.yaml")
        result, = tune_criteria(task, [s], args.quiet)
        rec, _, _ = write_result(task, s, result, output)
        _print_result(rec, output)
        if result.interrupted:
            print(f"omx_tuner: interrupted after generation {result.generation}: best so far written to {output}",
                  file=sys.stderr)
            return EXIT_INTERRUPTED
        if args.apply:
            try:
                print(apply_gains(args.apply, result.kp, result.kd, task, args.force))
            except RuntimeError as err:
                print(f"omx_tuner: --apply: {err}", file=sys.stderr)
                return 1
        return 0
    # --all: the five criteria side by side, then the table and the plots
    out_dir = args.output_dir
    rows, runs, start = [], [], time.perf_counter()
    every = [replace(settings, criterion=criterion) for criterion in ga.CRITERIA]
    results = tune_criteria(task, every, args.quiet)
    interrupted = []
    for s, result in zip(every, results):
        criterion = s.criterion
        output = out_dir / f"tuned_{criterion}.yaml"
        rec, tuned_run, paper_run = write_result(task, s, result, output, record=not args.no_plot)
        _print_result(rec, output)
        if result.interrupted:
            interrupted.append(f"{criterion} after generation {result.generation}")
            continue
        if rec["paper_table3"]:
            rows.append({"criterion": criterion, "tuned": rec["indices"], "paper": rec["paper_table3"]["indices"]})
        if not args.no_plot and paper_run is not None:
            runs.append({"criterion": criterion, "q_tuned": tuned_run.q[0], "u_tuned": tuned_run.u[0],
                         "q_paper": paper_run.q[0], "u_paper": paper_run.u[0], "goal": task.goal, "t": tuned_run.t})
    if interrupted:
        print(f"omx_tuner: interrupted ({', '.join(interrupted)}): best so far written to {out_dir}",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    wall = time.perf_counter() - start
    table = report.comparison_table(rows)
    print(table)
    (out_dir / "table4.txt").write_text(table + "\n")
    if runs:
        findings = _findings(runs, task)
        print(findings)
        with open(out_dir / "table4.txt", "a") as stream:
            stream.write(findings + "\n")
        path = out_dir / "step_responses.png"
        report.plot_responses(path, runs[0]["t"], runs, task.torque_limit_nm)
        print(f"plots: {path}")
    worse = [r["criterion"] for r in rows if r["tuned"]["cost"] > r["paper"]["cost"]]
    print(f"--all: {wall:.1f} s wall; tuned cost <= Table III cost for "
          f"{len(rows) - len(worse)}/{len(rows)} criteria" + (f" (not for {', '.join(worse)})" if worse else ""))
    return 0


def _findings(runs, task) -> str:
    """Seed 000's qualitative findings, per criterion: max overshoot over the joints (% of the step, in the
    step's direction), the slowest joint's 2 % settling time, tuned and Table III."""
    from . import report
    t = runs[0]["t"]
    lines = ["step figures (max over joints): overshoot %, 2 % settling s — tuned | Table III"]
    for run in runs:
        cells = []
        for key in ("q_tuned", "q_paper"):
            overshoot, settle = report.step_summary(t, run[key], task.goal, task.q0)
            cells.append(f"{overshoot:6.2f} %  {settle:6.3f} s")
        lines.append(f"  {run['criterion']:<5} {cells[0]}  |  {cells[1]}")
    return "\n".join(lines)


def _print_result(rec, output):
    ix = rec["indices"]
    kp = ", ".join(f"{v:.4f}" for v in rec["kp"])
    kd = ", ".join(f"{v:.4f}" for v in rec["kd"])
    line = (f"{rec['criterion']}: cost {rec['cost']:.6g}  kp [{kp}]  kd [{kd}]  "
            f"IAE {ix['IAE']:.4f} ISE {ix['ISE']:.4f} ITAE {ix['ITAE']:.5f} ITSE {ix['ITSE']:.5f} L {ix['L']:.4g} "
            f"J0 {ix['J0']:.3g}")
    if rec.get("paper_table3"):
        paper = rec["paper_table3"]["cost"]
        line += f"  (Table III gains: {paper:.6g}, ratio {rec['cost'] / paper:.4f})"
    print(line + f" -> {output}")


if __name__ == "__main__":
    sys.exit(main())
