"""Errors shared by the whole package (bottom floor: no rclpy, no numpy).

`ConfigError` is what every loader, node and CLI raises for a bad parameter, argument or file.
The runtime (`omx_control.ros.runtime.run_node`) and the CLIs turn it into exactly one
stderr line ``<program>: error: <message>`` and exit status 2, so the message must stand on
its own: say what was wrong *and* what was expected, e.g.

    raise ConfigError(f"parameter 'rate' = {rate} Hz: expected a value > 0")
"""
from __future__ import annotations

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """A bad parameter, argument or configuration file (message: what was wrong, what was expected).

    Subclass of ValueError so code that validates with ``except ValueError`` keeps working.
    The message should fit on one line; newlines are folded by the runner.
    """
