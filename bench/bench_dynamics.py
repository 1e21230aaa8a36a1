"""Benchmark: batched B, C, G (and G alone, B alone) on 10,000 configurations vs a per-configuration Pinocchio loop
measured in the same run (issue 2 target: B, C and G together ≥ 3× faster per configuration than the loop), and the
forward dynamics the plant integrates: a batch from Python, a population of arms from numba (the GA tuner's
100 arms per RK4 stage), one configuration per call (driver), each against a Pinocchio `aba` loop.

    .venv/bin/python bench/bench_dynamics.py [--batch 10000] [--repeat 5] [--arms 100] [--compile]
Prints µs per configuration (best of --repeat, CPU time of this thread: other developers load the machine) and
the ratios. --compile also measures numba's first compile in a fresh cache directory (a new CI clone) and the
cache load of a second process (CPU time).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numba as nb
import numpy as np
import pinocchio as pin

from omx_control.model import dynamics, load_robot
from omx_control.model.pinocchio_ref import pinocchio_model


def best_of(repeat, fn):
    times = []
    for _ in range(repeat):
        start = time.thread_time()
        fn()
        times.append(time.thread_time() - start)
    return min(times)


@nb.njit(cache=True)
def _population_stages(stages, q, dq, tau, free, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, ddq,
                       ws):
    """`stages` forward-dynamics evaluations of the whole population, as the plant's RK4 stages would call them."""
    for _ in range(stages):
        dynamics.forward_dynamics_many(q, dq, tau, free, kind, joint_xyz, joint_rot, axis, mass, com, inertia,
                                       gravity, ddq, ws)
        q[0, 0] += 1e-12


@nb.njit(cache=True)
def _single_calls(calls, q, dq, tau, free, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity, ddq, ws,
                  b, c, g):
    """`calls` one-configuration forward dynamics from numba, the plant's per-arm RK4 stage today."""
    for _ in range(calls):
        dynamics.forward_dynamics(q, dq, tau, free, kind, joint_xyz, joint_rot, axis, mass, com, inertia, gravity,
                                  ddq, ws, b, c, g)
        q[0] += 1e-12


_COMPILE_PROBE = """
import time, numpy as np
from omx_control.model import load_robot
robot = load_robot("omx_x")
q = np.zeros((3, robot.n))
t0 = time.process_time()
robot.dynamics_terms(q, q); robot.gravity_jacobian(q); robot.forward_dynamics(q, q, q); robot.frame_placement(q)
t1 = time.process_time()
robot.dynamics_terms(q[0], q[0]); robot.gravity_jacobian(q[0]); robot.forward_dynamics(q[0], q[0], q[0])
t2 = time.process_time()
print(f"{t1 - t0:.2f} {t2 - t1:.2f}")
"""


def compile_times():
    """CPU s of numba's first compile of the RobotModel kernels in a fresh NUMBA_CACHE_DIR (batch calls, then
    single-configuration calls), and of loading them from that cache in a second process."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = [[float(x) for x in subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, check=True,
                                                 capture_output=True, text=True).stdout.split()] for _ in range(2)]
    return out[0], sum(out[1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--arms", type=int, default=100)
    parser.add_argument("--compile", action="store_true", help="also time the first numba compile (slow)")
    args = parser.parse_args()
    robot = load_robot("omx_x")
    model, data = pinocchio_model(robot)
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.lower, robot.upper, (args.batch, robot.n))
    dq = rng.uniform(-robot.velocity_limit, robot.velocity_limit, (args.batch, robot.n))
    tau = rng.uniform(-robot.torque_limit, robot.torque_limit, (args.batch, robot.n))
    robot.dynamics_terms(q[:2], dq[:2])          # compile / load the numba cache outside the timing
    robot.mass_matrix(q[:2]), robot.gravity(q[:2]), robot.forward_dynamics(q[:2], dq[:2], tau[:2])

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

    def pin_aba():
        for qi, dqi, ti in zip(q, dq, tau):
            pin.aba(model, data, qi, dqi, ti)

    per = 1e6 / args.batch
    rows = [
        ("B, C, G together", best_of(args.repeat, lambda: robot.dynamics_terms(q, dq)), best_of(args.repeat, pin_bcg)),
        ("B alone", best_of(args.repeat, lambda: robot.mass_matrix(q)), best_of(args.repeat, pin_b)),
        ("G alone", best_of(args.repeat, lambda: robot.gravity(q)), best_of(args.repeat, pin_g)),
    ]
    aba = best_of(args.repeat, pin_aba)
    rows.append(("FD batch", best_of(args.repeat, lambda: robot.forward_dynamics(q, dq, tau)), aba))
    print(f"OM-X, batch of {args.batch} configurations, best of {args.repeat} (thread CPU time); baseline = "
          f"Pinocchio {pin.__version__} called once per configuration from Python; lanes per chunk "
          f"{dynamics.lane_count(args.batch)}")
    print(f"{'quantity':<18} {'omx_control µs/config':>22} {'Pinocchio loop µs/config':>25} {'speed-up':>9}")
    for name, ours, theirs in rows:
        print(f"{name:<18} {ours * per:>22.3f} {theirs * per:>25.3f} {theirs / ours:>8.2f}x")

    # a population of arms, every RK4 stage one call from numba (what the GA tuner's plant needs)
    kernel_args = (*robot._args(), robot.gravity_vector)
    arms, stages = args.arms, 400
    qp, dqp, taup = q[:arms].copy(), dq[:arms].copy(), tau[:arms].copy()
    freep, ddqp = np.ones((arms, robot.n), dtype=np.bool_), np.empty((arms, robot.n))
    ws = dynamics.make_lane_workspace(robot.n, arms)
    _population_stages(1, qp, dqp, taup, freep, *kernel_args, ddqp, ws)
    ours = best_of(args.repeat, lambda: _population_stages(stages, qp, dqp, taup, freep, *kernel_args, ddqp, ws))
    print(f"{'FD population':<18} {ours / (stages * arms) * 1e6:>22.3f} {aba * per:>25.3f} "
          f"{aba * per / (ours / (stages * arms) * 1e6):>8.2f}x   ({arms} arms per call from numba, "
          f"forward_dynamics_many, vs the aba loop)")

    # one configuration per call: from numba (plant RK4 stage) and from Python (RobotModel.forward_dynamics)
    n = robot.n
    q1, dq1, tau1 = q[0].copy(), dq[0].copy(), tau[0].copy()
    free1, ddq1 = np.ones(n, dtype=np.bool_), np.empty(n)
    scratch = (dynamics.make_workspace(n), np.empty((n, n)), np.empty((n, n)), np.empty(n))
    _single_calls(1, q1, dq1, tau1, free1, *kernel_args, ddq1, *scratch)
    calls = 20_000
    ours = best_of(args.repeat, lambda: _single_calls(calls, q1, dq1, tau1, free1, *kernel_args, ddq1, *scratch))
    theirs = best_of(3, lambda: [pin.aba(model, data, q1, dq1, tau1) for _ in range(calls)])
    print(f"{'single FD, numba':<18} {ours / calls * 1e6:>22.3f} {theirs / calls * 1e6:>25.3f} "
          f"{theirs / ours:>8.2f}x   (forward_dynamics kernel, L = 1, called from numba vs pin.aba from Python)")
    ours = best_of(3, lambda: [robot.forward_dynamics(q1, dq1, tau1) for _ in range(calls)])
    print(f"{'single FD, Python':<18} {ours / calls * 1e6:>22.3f} {theirs / calls * 1e6:>25.3f} "
          f"{theirs / ours:>8.2f}x   (one configuration per Python call: RobotModel.forward_dynamics vs pin.aba)")
    target = rows[0][2] / rows[0][1]
    print(f"target B+C+G >= 3x: {'met' if target >= 3 else 'NOT met'} ({target:.2f}x)")
    if args.compile:
        (batch, single), load = compile_times()
        print(f"numba, CPU s: first compile of the RobotModel kernels {batch:.1f} (batch) + {single:.1f} "
              f"(one configuration) in a fresh cache; loading them from the cache {load:.2f}")


if __name__ == "__main__":
    main()
