"""The nodes of omx_control: `controller` (`omx_controller`, node pdgc_controller) and `goal` (`omx_goal`).

Their ROS plumbing (signal handling, spin loop, parameters, the CDR fast paths) is `omx_control.ros`, shared with
the recorder and the simulated driver; importing it first installs the start-up signal cover.
"""
import omx_control.ros  # noqa: F401  (start-up SIGINT/SIGTERM cover before anything heavy)
