"""A node's logger at the cost of rcutils, not of rclpy's Python wrapper (issue 11: the loop's thread).

rclpy's ``node.get_logger().warning(text)`` spends its time in Python before it reaches rcutils: it builds a
`CallerId` with ``inspect.getframeinfo`` (which reads the caller's source lines through linecache), turns the
severity into an enum and looks up its filter context. Measured here (bench/bench_logging.py): ~0.43 ms a call
and ~17 ms for the first one of a process, against ~9 µs for the same line through rcutils directly. The
controller and the driver log from their executor thread, so a state that comes meanwhile waits: after the first
answer (the start-up line), at a gain switch or a stale stop, and for each refused goal (one line a second per
topic and reason). In bench_loop_stress's flood windows the difference was within their scatter: the refusals
were already throttled (`runtime.ThrottledWarnings`).

`NodeLog(node.get_logger())` has the logger's ``info`` / ``warning`` / ``error`` and hands the line to rcutils
(``rclpy_logging_rcutils_log``, the call rclpy's logger ends in) with the caller's function, file and line read
from its frame — the same record, the same console format, the same ``/rosout`` message and the same level
(``ros2 run ... --ros-args --log-level``, ``logger.set_level``). No rclpy filters (``throttle_duration_sec``,
``once``, ``skip_first``): `runtime.ThrottledWarnings` throttles. If this rclpy has no such call (another
release), every line goes through rclpy's logger instead.
"""
from __future__ import annotations

import sys

from rclpy.logging import LoggingSeverity

try:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    _RCUTILS_LOG = _rclpy.rclpy_logging_rcutils_log
    _ENABLED_FOR = _rclpy.rclpy_logging_logger_is_enabled_for
except (ImportError, AttributeError):  # another rclpy: its own logger, slower
    _RCUTILS_LOG = _ENABLED_FOR = None

#: True when lines go to rcutils directly (else through rclpy's logger)
DIRECT = _RCUTILS_LOG is not None

__all__ = ["DIRECT", "NodeLog"]

_INFO, _WARN, _ERROR = int(LoggingSeverity.INFO), int(LoggingSeverity.WARN), int(LoggingSeverity.ERROR)


class NodeLog:
    """``info`` / ``warning`` / ``error`` of an rclpy logger (``node.get_logger()``), ~9 µs a line (see module)."""

    def __init__(self, logger) -> None:
        self.logger = logger
        self.name = logger.name
        self.direct = DIRECT

    def info(self, message: str) -> bool:
        return self._log(_INFO, message)

    def warning(self, message: str) -> bool:
        return self._log(_WARN, message)

    def error(self, message: str) -> bool:
        return self._log(_ERROR, message)

    def _log(self, severity: int, message: str) -> bool:
        """True when the line was logged (the logger is enabled for `severity`)."""
        if not self.direct:                # one call site per severity: rclpy refuses one whose severity changes
            if severity == _INFO:
                return self.logger.info(message)
            if severity == _WARN:
                return self.logger.warning(message)
            return self.logger.error(message)
        if not _ENABLED_FOR(self.name, severity):
            return False
        caller = sys._getframe(2)          # the caller of info / warning / error
        code = caller.f_code
        _RCUTILS_LOG(severity, self.name, str(message), code.co_name, code.co_filename, caller.f_lineno)
        return True
