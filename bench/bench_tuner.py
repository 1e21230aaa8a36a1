"""Benchmark of the GA tuner (issue 8): `omx_tuner --all` at the paper's settings, against a per-individual loop.

Prints, for the paper's budget (5 criteria × population 100 × 90 generations of 1 s rollouts at 4 kHz):
  * wall time of the five GA runs side by side (`ga.tune_many`, the tuner's fast engine, all cores), rollouts
    run / aborted, rollouts/s, and of the same five one after the other (`ga.tune`), measured in the same run;
  * the per-individual baseline measured in the same run: one gain set at a time through the driver's Plant
    (RK4, 1 substep per period) + the controller's numpy law in a Python loop over the samples — the
    "per-individual RK4 loop" of the issue — timed on a few rollouts and extrapolated to the budget;
  * the speed-up, peak memory (ru_maxrss) and the tuned cost vs the Table III gains' cost per criterion;
  * `--motor-model dc_motor --substeps 5` (converged at 4 kHz): the fast kernel's rollouts/s on one population
    against the plant engine's time per rollout, measured in the same run;
  * `omx_tuner --all` itself as a user runs it (a process: start-up, the five runs, Table III rows, YAMLs, plots),
    wall time against the issue's 30 s target. This host's speed varies by up to ~1.7x from one minute to the
    next (other tenants): compare the speed-up over the baseline measured in the same run, not wall times across
    runs.

    python bench/bench_tuner.py [--population 100] [--generations 90] [--baseline-rollouts 3] [--integrator verlet]
"""
from __future__ import annotations

import argparse
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--generations", type=int, default=90)
    parser.add_argument("--baseline-rollouts", type=int, default=3)
    parser.add_argument("--integrator", choices=("verlet", "heun"), default="verlet")
    parser.add_argument("--no-abort", action="store_true", help="evaluate every offspring to t_f")
    args = parser.parse_args()

    import numba as nb

    from omx_control.tuner import ga, report
    from omx_control.tuner.rollout import FastRollout, StepTask, plant_rollout

    task = StepTask()
    FastRollout(task, integrator=args.integrator)(np.full((2, 4), 10.0), np.full((2, 4), 0.5))   # load the cache

    # per-individual baseline: the driver's and the controller's code, one gain set at a time
    kp, kd = report.paper_gains("ise")
    start = time.perf_counter()
    for _ in range(args.baseline_rollouts):
        plant_rollout(task, kp[None], kd[None], substeps=1)
    per_rollout = (time.perf_counter() - start) / args.baseline_rollouts

    # the fast engine on one population, no GA (kernel throughput)
    rng = np.random.default_rng(0)
    pop_kp = 10 ** rng.uniform(0, 2, (args.population, 4))
    pop_kd = 10 ** rng.uniform(-2, 0.6, (args.population, 4))
    kernel_rate = {}
    for threads in (1, nb.config.NUMBA_NUM_THREADS):
        fast = FastRollout(task, threads=threads, integrator=args.integrator)
        start = time.perf_counter()
        fast(pop_kp, pop_kd)
        kernel_rate[threads] = args.population / (time.perf_counter() - start)

    # dc_motor (seed 001's electrical dynamics) at 5 steps a period, the setting converged at 4 kHz: the fast kernel
    # on the population against the plant engine (Plant RK4 + ServoBank dc_motor + numpy law) one set at a time
    from dataclasses import replace
    dc_task = replace(task, motor_model="dc_motor", substeps=5)
    start = time.perf_counter()
    plant_rollout(dc_task, kp[None], kd[None])
    dc_plant = time.perf_counter() - start
    dc_fast = FastRollout(dc_task, integrator=args.integrator)
    dc_fast(pop_kp[:2], pop_kd[:2])
    start = time.perf_counter()
    dc_fast(pop_kp, pop_kd)
    dc_rate = args.population / (time.perf_counter() - start)

    # the five GA runs side by side (what `omx_tuner --all` does, without the file writing and plots), and the
    # same five one after the other (each generation's offspring of one GA per kernel call), measured here
    every = [ga.TuningSettings(criterion=criterion, population=args.population, generations=args.generations,
                               seed=0, integrator=args.integrator, early_abort=not args.no_abort)
             for criterion in ga.CRITERIA]
    start = time.perf_counter()
    results = ga.tune_many(task, every)
    wall = time.perf_counter() - start
    start = time.perf_counter()
    alone = [ga.tune(task, settings) for settings in every]
    wall_alone = time.perf_counter() - start
    rows, total, aborted = [], 0, 0
    for settings, result, single in zip(every, results, alone):
        total += result.evaluations
        aborted += result.aborted
        pkp, pkd = report.paper_gains(settings.criterion)
        paper = ga.CostFunction(task, settings)(np.concatenate([pkp, pkd])[None])[0]
        rows.append((settings.criterion, result.cost, paper))
        same = "same as alone" if (result.cost == single.cost and np.array_equal(result.kp, single.kp)
                                   and np.array_equal(result.kd, single.kd)) else "DIFFERS from alone"
        print(f"  {settings.criterion:5s} tuned {result.cost:.6g}  Table III {paper:.6g}  ratio "
              f"{result.cost / paper:.4f}  ({same}: {single.elapsed_s:.1f} s alone)", flush=True)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    baseline = per_rollout * total
    print(f"budget: 5 x {args.population} x {args.generations} -> {total} rollouts of {task.duration_s} s at "
          f"{task.rate_hz:g} Hz ({aborted} stopped early: could not survive), integrator {args.integrator}, "
          f"{nb.config.NUMBA_NUM_THREADS} numba threads")
    print(f"wall time, 5 GA runs side by side: {wall:.1f} s   -> {total / wall:.0f} rollouts/s; one after the other: "
          f"{wall_alone:.1f} s -> side by side {wall_alone / wall:.2f}x faster")
    print("kernel alone (one population, no abort): " + ", ".join(
        f"{rate:.0f} rollouts/s on {threads} thread(s)" for threads, rate in kernel_rate.items()))
    print(f"per-individual baseline (Plant RK4 + numpy law, Python loop): {per_rollout * 1e3:.1f} ms/rollout "
          f"-> {baseline:.0f} s for the budget; speed-up {baseline / wall:.0f}x")
    print(f"dc_motor, 5 steps a period: fast kernel {dc_rate:.0f} rollouts/s on the population; plant engine "
          f"{dc_plant * 1e3:.0f} ms/rollout -> speed-up {dc_rate * dc_plant:.0f}x "
          f"(ideal motor, 1 step: {kernel_rate[nb.config.NUMBA_NUM_THREADS]:.0f} rollouts/s)")
    print(f"peak memory (max RSS): {peak_mib:.0f} MiB")
    beaten = sum(1 for _, t, p in rows if t <= p)
    print(f"tuned cost <= Table III cost: {beaten}/5")

    # the CLI as a user runs it (same settings), in its own process
    tuner = Path(sys.executable).with_name("omx_tuner")
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        done = subprocess.run([str(tuner), "--all", "--population", str(args.population), "--generations",
                               str(args.generations), "--output-dir", out], capture_output=True, text=True)
        process_s = time.perf_counter() - start
    own = re.search(r"--all: ([0-9.]+) s wall", done.stdout)
    if done.returncode != 0 or own is None:
        print(f"omx_tuner --all failed (exit {done.returncode}): {done.stderr.strip()[-300:]}")
        return 1
    print(f"omx_tuner --all (CLI): {float(own.group(1)):.1f} s wall by its own clock, {process_s:.1f} s for the "
          f"process (start-up and plots included); issue 8 target <= 30 s: "
          f"{'met' if process_s <= 30.0 else 'not met'} in this run")
    return 0 if beaten == 5 else 1


if __name__ == "__main__":
    sys.exit(main())
