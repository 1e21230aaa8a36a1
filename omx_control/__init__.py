"""omx_control: PD with gravity compensation for the OpenMANIPULATOR-X (seeds 000, 001, 002).

Floors (imports run downward only; rclpy only in `nodes/`, `bags/`, `cli/`):
  bottom: `model/` (robot description, kinematics, dynamics, gain bounds), `config`
  middle: laws, references, metrics, tuning; `omx_sim_driver.servo`, `omx_sim_driver.plant`
  top:    studies, CLIs, nodes, bags; `omx_sim_driver.node`
"""
__version__ = "0.1.0"
