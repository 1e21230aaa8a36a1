"""Benchmark: batched B, C, G (and G alone, B alone) on 10,000 configurations vs a per-configuration Pinocchio loop
measured in the same run (issue 2 target: B, C and G together ≥ 3× faster per configuration than the loop).

    .venv/bin/python bench/bench_dynamics.py [--batch 10000] [--repeat 5]
Prints µs per configuration (best of --repeat) and the ratios. Also the single-call cost that the driver pays.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from omx_control.model import load_robot
from omx_control.model.pinocchio_ref import pinocchio_model


def best_of(repeat, fn):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    robot = load_robot("omx_x")
    model, data = pinocchio_model(robot)
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.lower, robot.upper, (args.batch, robot.n))
    dq = rng.uniform(-robot.velocity_limit, robot.velocity_limit, (args.batch, robot.n))
    robot.dynamics_terms(q[:2], dq[:2])          # compile / load the numba cache outside the timing
    robot.mass_matrix(q[:2]), robot.gravity(q[:2])

    def pin_bcg():
        for qi, dqi in zip(q, dq):
            pin.crba(model, data, qi)
            pin.computeCoriolisMatrix(model, data, qi, dqi)
            pin.computeGeneralizedGravity(model, data, qi)

    def pin_g():
        for qi in q:
            pin.computeGeneralizedGravity(model, data, qi)

    def pin_b():
        for qi in q:
            pin.crba(model, data, qi)

    per = 1e6 / args.batch
    rows = [
        ("B, C, G together", best_of(args.repeat, lambda: robot.dynamics_terms(q, dq)), best_of(args.repeat, pin_bcg)),
        ("B alone", best_of(args.repeat, lambda: robot.mass_matrix(q)), best_of(args.repeat, pin_b)),
        ("G alone", best_of(args.repeat, lambda: robot.gravity(q)), best_of(args.repeat, pin_g)),
    ]
    print(f"OM-X, batch of {args.batch} configurations, best of {args.repeat}; baseline = Pinocchio "
          f"{pin.__version__} called once per configuration from Python")
    print(f"{'quantity':<18} {'omx_control µs/config':>22} {'Pinocchio loop µs/config':>25} {'speed-up':>9}")
    for name, ours, theirs in rows:
        print(f"{name:<18} {ours * per:>22.3f} {theirs * per:>25.3f} {theirs / ours:>8.2f}x")
    single_q, single_dq = q[0], dq[0]
    calls = 20_000
    ours = best_of(3, lambda: [robot.forward_dynamics(single_q, single_dq, single_dq) for _ in range(calls)])
    theirs = best_of(3, lambda: [pin.aba(model, data, single_q, single_dq, single_dq) for _ in range(calls)])
    print(f"{'single FD call':<18} {ours / calls * 1e6:>22.3f} {theirs / calls * 1e6:>25.3f} "
          f"{theirs / ours:>8.2f}x   (one configuration per Python call: RobotModel.forward_dynamics vs pin.aba)")
    target = rows[0][2] / rows[0][1]
    print(f"target B+C+G >= 3x: {'met' if target >= 3 else 'NOT met'} ({target:.2f}x)")


if __name__ == "__main__":
    main()
