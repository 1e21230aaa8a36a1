"""`python -m omx_control.cli.precompile`: compile every numba kernel once and store it in numba's cache.

numba compiles the model, plant, servo and tuner kernels on first use and caches them next to the sources; later
processes load them in ~0.4 s. On an empty cache (a fresh clone) that is ~150 s of CPU on this 2-core machine, most
of it in two independent parts: the model, laws and plant (~90 s) and the tuner's rollout kernel (~60 s). With more
than one CPU the second part compiles in a child process beside the first (measured here on a fresh clone: 87 s
wall instead of 153 s). `make` runs this right after installing, and the test session runs it before any node
starts, so no node spends its start-up compiling (two nodes started together on an empty cache would each compile
for half a minute).

    python -m omx_control.cli.precompile [--jobs N] [--part model|tuner]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np


def _compile_model() -> None:
    """Model terms (single configuration and batch), the controller's compiled laws, the plant (ideal and
    dc_motor, single and batch) for the OM-X and the seed 002 robot."""
    from omx_sim_driver.plant import Plant
    from omx_sim_driver.servo import ServoBank, load_servo_params

    from ..laws import SET_POINT_LAWS, SetPointLaw
    from ..model import load_robot

    for name in ("omx_x", "chen2003"):
        robot = load_robot(name)
        one, many = np.zeros(robot.n), np.zeros((16, robot.n))
        for q in (one, many):
            robot.dynamics_terms(q, q)
            robot.mass_matrix(q)
            robot.gravity(q)
            robot.gravity_jacobian(q)
            robot.forward_dynamics(q, q, q)
            robot.frame_placement(q)
        if robot.chain_map is None:
            robot.forward_dynamics(one, one, one, free=np.ones(robot.n, dtype=bool))
        for law in SET_POINT_LAWS:                      # the controller's compiled law (laws.set_point_torque_one)
            SetPointLaw(law, robot, 4.0)(one, one, one, one + 1.0, one + 1.0)
        for motor in ("ideal", "dc_motor"):
            for shape in ((robot.n,), (4, robot.n)):
                servos = ServoBank(load_servo_params("xm430_w350"), shape, motor_model=motor)
                plant = Plant(robot, servos, rate_hz=1000.0, substeps=1)
                plant.warm_up()
                plant.step(np.zeros(shape))


def _compile_tuner() -> None:
    """The GA tuner's rollout kernel (omx_control.tuner.rollout: both integrators, the early-abort path), the
    controller's command-delay match, the timing kernels (DelayHistogram's percentiles, the housekeeping's
    ring_gaps and median_step), the JointState codec and state reader, omx_analyze's MCAP scanner."""
    from ..tuner.rollout import FastRollout, StepTask
    task = StepTask(duration_s=0.01)
    gains = np.full((2, 4), 10.0), np.full((2, 4), 0.5)
    for integrator in ("verlet", "heun"):
        rollout = FastRollout(task, integrator=integrator)
        rollout(*gains, record=True)
        rollout(*gains, abort_index="ISE", abort_above=np.zeros(2))
    from ..timing import DelayHistogram, median_step, only_match, ring_gaps
    only_match(np.full((16, 4), np.inf), np.zeros(4), 1e-9)
    histogram = DelayHistogram()                    # its percentile scan (and the nodes' housekeeping kernels)
    histogram.add(1)
    histogram.percentiles_s(50.0, 99.0)
    stamps = np.arange(256, dtype=np.int64)
    ring_gaps(stamps, 256, 1)
    median_step(stamps, 256, 255, 200_000_000, 16)
    from ..ros.wire import JointStateWire
    wire = JointStateWire(["a", "b"])
    data = wire.encode(0, 0, np.zeros(2), np.zeros(2), np.zeros(2))
    wire.decode(data)
    wire.read_into(data, np.ones(3), np.zeros((3, 2)), np.zeros(2, dtype=np.int64))
    from ..bags import mcap_scan
    mcap_scan.warm_up()


PARTS = {"model": _compile_model, "tuner": _compile_tuner}


def precompile(verbose: bool = True, jobs: int | None = None) -> float:
    """Run every kernel entry point once; returns the wall time in s. jobs: processes to compile in (default
    min(2, CPUs)); with 2 the tuner part compiles in a child process while this one compiles the model part. On a
    filled cache both parts only load (measured here: 2.1 s with the child, 1.8 s with jobs=1)."""
    if jobs is None:
        jobs = min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    start = time.perf_counter()
    child = None
    if jobs > 1:
        child = subprocess.Popen([sys.executable, "-m", "omx_control.cli.precompile", "--part", "tuner"],
                                 stdin=subprocess.DEVNULL)
    try:
        _compile_model()
        if child is None:
            _compile_tuner()
        elif child.wait() != 0:
            raise RuntimeError(f"precompile: the tuner part exited {child.returncode}")
    finally:
        if child is not None and child.poll() is None:
            child.kill()
            child.wait()
    elapsed = time.perf_counter() - start
    if verbose:
        print(f"omx_control: numba kernels ready ({elapsed:.1f} s)", file=sys.stderr)
    return elapsed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m omx_control.cli.precompile",
                                     description="compile every numba kernel into numba's cache")
    parser.add_argument("--jobs", type=int, default=None, help="processes to compile in (default: min(2, CPUs))")
    parser.add_argument("--part", choices=sorted(PARTS), help="compile one part only (what the child runs)")
    args = parser.parse_args(argv)
    try:
        if args.part:
            PARTS[args.part]()
        else:
            precompile(jobs=args.jobs)
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
