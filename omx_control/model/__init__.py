"""Robot models (bottom floor): description from URDF + YAML, kinematics, dynamics, gain bounds.

    from omx_control.model import load_robot
    robot = load_robot("omx_x")            # or "pelican", "chen2003", or a path to a robot YAML
    B, C, G = robot.mass_matrix(q), robot.coriolis(q, dq), robot.gravity(q)   # seed 000 eq. (44)
    position, pitch = robot.fk(q); q = robot.ik(position, pitch, elbow="up")  # seed 000 §II.A
"""
from .robot import RobotModel, load_robot

__all__ = ["RobotModel", "load_robot"]
