"""Pinocchio, the independent reference for this package's own dynamics (cross-checks, studies, benchmarks).

Pinocchio reads the same URDF (merging fixed links such as the gripper fingers into their parent, as
`description.read_chain` does) and works in URDF chain angles.
"""
from __future__ import annotations


def pinocchio_model(robot):
    """(pinocchio.Model, pinocchio.Data) of `robot`'s URDF with the robot's gravity vector (m/s²)."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    model.gravity.linear = robot.gravity_vector
    if tuple(model.names[1:]) != robot.joint_names:
        raise ValueError(f"Pinocchio joints {tuple(model.names[1:])} differ from {robot.joint_names}")
    return model, model.createData()
