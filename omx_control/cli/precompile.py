"""`python -m omx_control.cli.precompile`: compile every numba kernel once and store it in numba's cache.

numba compiles the model, plant and servo kernels on first use (about 30 s of CPU on this 2-core machine) and
caches them next to the sources; later processes load them in ~0.4 s. `make` runs this right after installing,
and the test session runs it before any node starts, so no node spends its start-up compiling (two nodes
started together on an empty cache would each compile for half a minute).
"""
from __future__ import annotations

import sys
import time

import numpy as np


def precompile(verbose: bool = True) -> float:
    """Run every kernel entry point once (single configuration and batch, ideal and dc_motor plant, the tuner's
    rollout kernel); returns the wall time in s."""
    from omx_sim_driver.plant import Plant
    from omx_sim_driver.servo import ServoBank, load_servo_params

    from ..laws import SET_POINT_LAWS, SetPointLaw
    from ..model import load_robot

    start = time.perf_counter()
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
    # the GA tuner's rollout kernel (omx_control.tuner.rollout), both integrators, the early-abort path
    from ..tuner.rollout import FastRollout, StepTask
    task = StepTask(duration_s=0.01)
    gains = np.full((2, 4), 10.0), np.full((2, 4), 0.5)
    for integrator in ("verlet", "heun"):
        rollout = FastRollout(task, integrator=integrator)
        rollout(*gains, record=True)
        rollout(*gains, abort_index="ISE", abort_above=np.zeros(2))
    # the controller's command-delay match (omx_control.timing)
    from ..timing import only_match
    only_match(np.full((16, 4), np.inf), np.zeros(4), 1e-9)
    # the JointState codec's layout test and the controller's compiled state reader (omx_control.ros.wire)
    from ..ros.wire import JointStateWire
    wire = JointStateWire(["a", "b"])
    data = wire.encode(0, 0, np.zeros(2), np.zeros(2), np.zeros(2))
    wire.decode(data)
    wire.read_into(data, np.ones(3), np.zeros((3, 2)), np.zeros(2, dtype=np.int64))
    # omx_analyze's MCAP record scanner and bulk decoder (omx_control.bags.mcap_scan)
    from ..bags import mcap_scan
    mcap_scan.warm_up()
    elapsed = time.perf_counter() - start
    if verbose:
        print(f"omx_control: numba kernels ready ({elapsed:.1f} s)", file=sys.stderr)
    return elapsed


def main() -> int:
    try:
        precompile()
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
