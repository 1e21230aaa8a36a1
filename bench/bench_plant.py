"""Plant step cost (no ROS): per simulated second and real-time factor, single arm and a batch of 100.

Baseline, measured in the same run: the same RK4 written in plain Python/numpy around the public
`robot.forward_dynamics` (one call per stage), i.e. what the plant would cost without its numba kernel.
Each figure is the best of --repeats runs (the machine is shared). Prints figures and ratios; never asserts on
time.

    .venv/bin/python bench/bench_plant.py [--seconds 1.0] [--repeats 3]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omx_control.model import load_robot  # noqa: E402
from omx_sim_driver.plant import Plant  # noqa: E402
from omx_sim_driver.servo import ServoBank, load_servo_params  # noqa: E402

Q0 = np.array([0.0, -1.0, 1.0, 0.0])


def numpy_rk4_baseline(robot, q, dq, tau, h, steps):
    """Plain RK4 with robot.forward_dynamics per stage (no stops, no servo): the reference cost."""
    f = robot.forward_dynamics
    for _ in range(steps):
        a1 = f(q, dq, tau)
        a2 = f(q + 0.5 * h * dq, dq + 0.5 * h * a1, tau)
        a3 = f(q + 0.5 * h * (dq + 0.5 * h * a1), dq + 0.5 * h * a2, tau)
        a4 = f(q + h * (dq + 0.5 * h * a2), dq + h * a3, tau)
        q = q + h / 6 * (dq + 2 * (dq + 0.5 * h * a1) + 2 * (dq + 0.5 * h * a2) + (dq + h * a3))
        dq = dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return q, dq


def time_plant(robot, params, shape, rate, substeps, motor_model, seconds, repeats, threads=1):
    """Best of `repeats` runs of `seconds` simulated (the machine is shared: the minimum is the cost)."""
    periods = int(round(seconds * rate))
    best = float("inf")
    for _ in range(repeats):
        plant = Plant(robot, ServoBank(params, shape, motor_model=motor_model), rate_hz=rate, substeps=substeps,
                      q0=Q0, threads=threads)
        goal = np.broadcast_to(robot.gravity(Q0) / 1.78, shape)
        plant.step(goal)                               # warm-up (numba cache load)
        t = time.perf_counter()
        for _ in range(periods):
            plant.step(goal)
        best = min(best, time.perf_counter() - t)
    return best, periods


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0,
                        help="simulated seconds per single-arm case (batch cases: a quarter), default 1")
    parser.add_argument("--repeats", type=int, default=3, help="best of N runs per case (default 3)")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.repeats < 1:
        parser.error("--seconds must be > 0 and --repeats >= 1")
    robot = load_robot("omx_x")
    params = load_servo_params("xm430_w350")
    sim = args.seconds

    # baseline: numpy RK4 around robot.forward_dynamics, single arm, 1 kHz x 4 substeps
    h = 1e-3 / 4
    tau = robot.gravity(Q0)
    steps = int(round(min(sim, 0.25) / h))
    numpy_rk4_baseline(robot, Q0, np.zeros(4), tau, h, 10)
    base_per_substep = float("inf")
    for _ in range(args.repeats):
        t = time.perf_counter()
        numpy_rk4_baseline(robot, Q0, np.zeros(4), tau, h, steps)
        base_per_substep = min(base_per_substep, (time.perf_counter() - t) / steps)
    print(f"baseline (numpy RK4 around robot.forward_dynamics): {base_per_substep * 1e6:.1f} us per substep, "
          f"{base_per_substep * 4000:.3f} s per simulated s at 1 kHz x 4 substeps "
          f"(real-time factor {1 / (base_per_substep * 4000):.1f})")

    print(f"{'case':48s} {'us/period':>10s} {'s per sim s':>12s} {'RTF':>8s} {'vs baseline':>12s}")
    cases = [("1 arm, 1 kHz x 4 substeps, ideal", (4,), 1000.0, 4, "ideal"),
             ("1 arm, 4 kHz x 1 substep, ideal", (4,), 4000.0, 1, "ideal"),
             ("1 arm, 1 kHz x 4 substeps, dc_motor", (4,), 1000.0, 4, "dc_motor"),
             ("batch 100, 4 kHz x 1 substep, ideal", (100, 4), 4000.0, 1, "ideal"),
             ("batch 100, 4 kHz x 1 substep, dc_motor", (100, 4), 4000.0, 1, "dc_motor"),
             ("batch 100, 4 kHz x 1 substep, ideal, 2 threads", (100, 4), 4000.0, 1, "ideal")]
    single_4k = None
    batch_1thread = None
    for label, shape, rate, substeps, model in cases:
        threads = 2 if label.endswith("2 threads") else 1
        wall, periods = time_plant(robot, params, shape, rate, substeps, model, sim if len(shape) == 1 else
                                   sim / 4, args.repeats, threads)
        sim_case = periods / rate
        per_sim_s = wall / sim_case
        arms = shape[0] if len(shape) == 2 else 1
        base = base_per_substep * rate * substeps * arms       # baseline cost of the same work, per sim s
        print(f"{label:48s} {wall / periods * 1e6:10.1f} {per_sim_s:12.4f} {1 / per_sim_s:8.2f} "
              f"{base / per_sim_s:11.1f}x")
        if label.startswith("1 arm, 4 kHz") and model == "ideal":
            single_4k = per_sim_s
        if arms == 100 and model == "ideal" and threads == 1 and single_4k:
            batch_1thread = per_sim_s
            print(f"{'':48s} batch 100 costs {per_sim_s / single_4k:.1f} single-arm runs "
                  f"({per_sim_s / arms * 1e3:.2f} ms per arm per simulated s)")
        if threads == 2 and batch_1thread:
            print(f"{'':48s} 2 threads: {batch_1thread / per_sim_s:.2f}x the 1-thread batch (shared cores!)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
