"""The ROS plumbing every node of omx_control and omx_sim_driver shares (issue 9's layout): `runtime` (signal
handling, the spin loop, parameter helpers, QoS profiles, the JointState fast paths) and `wire` (JointState and
Float64MultiArray CDR bytes). The nodes live in `omx_control.nodes` (controller, goal CLI), `omx_control.bags`
(recorder) and `omx_sim_driver.node`.

Importing this package installs the *start-up* SIGINT/SIGTERM handlers (cheap, no rclpy), so a
Ctrl-C while a node module is still importing rclpy/numpy ends the process quietly:
the handler raises `StartupInterrupt` (a KeyboardInterrupt subclass, so pytest and scripts stop as
usual), and if nothing catches it a sys.excepthook wrapper exits with status 0, no traceback (a sys.unraisablehook
wrapper too, for one raised where Python cannot propagate it: a weakref callback during an import).
`runtime.run_node` switches the handlers to "set a flag" while the node spins; the third signal
after that ends the process at once with status 130 (for a callback that never returns).
Every node module imports `omx_control.ros.runtime` (so this package) before rclpy to get that cover.
"""
from __future__ import annotations

# Only builtin-cheap modules before the handlers are installed (every ms counts at start-up);
# typing is avoided on purpose (it costs 2-6 ms to import).
import os
import signal
import sys

__all__ = ["StartupInterrupt", "install_startup_handlers"]


class StartupInterrupt(KeyboardInterrupt):
    """SIGINT/SIGTERM received outside the spin loop (imports, rclpy.init, the node factory)."""


_STARTING, _SPINNING, _STOPPING = "starting", "spinning", "stopping"


class _RunState:
    """Process-wide run state (one `run_node` at a time per process)."""

    def __init__(self) -> None:
        self.phase = _STARTING
        self.stop_requested = False
        self.exit_code = 0
        self.signal_name = None  # str once a signal arrived
        self.signals = 0         # signals received while spinning / stopping
        self.allocator = "not set (not run by run_node)"   # scheduling.keep_large_allocations' status


_state = _RunState()


#: signals while spinning/stopping after which the process ends at once (a callback that hangs)
FORCE_EXIT_AFTER = 3


def _on_signal(signum: int, frame: object) -> None:
    _state.signal_name = signal.Signals(signum).name
    _state.stop_requested = True
    if _state.phase == _STARTING:
        raise StartupInterrupt(_state.signal_name)
    _state.signals += 1
    if _state.signals >= FORCE_EXIT_AFTER:   # third Ctrl-C: a callback is stuck; no traceback
        os._exit(130)


def _interrupted(exc) -> bool:
    """True when `exc` is a StartupInterrupt or was caused by one: a signal that lands while a C extension
    initialises (rclpy's pybind11 module) comes out of the import as ImportError("initialization failed") with the
    StartupInterrupt as its cause (seen in CI)."""
    seen = 0
    while exc is not None and seen < 16:
        if isinstance(exc, StartupInterrupt):
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


def _exit_quietly() -> None:
    try:
        sys.stderr.flush()
        sys.stdout.flush()
    finally:
        os._exit(0)


def _quiet_excepthook(previous):  # noqa: ANN001, ANN202
    def hook(exc_type, exc, tb):  # noqa: ANN001
        if exc_type is not None and (issubclass(exc_type, StartupInterrupt) or _interrupted(exc)):
            _exit_quietly()
        previous(exc_type, exc, tb)
    return hook


def _quiet_unraisablehook(previous):  # noqa: ANN001, ANN202
    """A signal that lands while Python runs a callback it cannot propagate from (a weakref callback, e.g.
    importlib's module-lock cleanup `_get_module_lock.<locals>.cb`; a __del__) raises StartupInterrupt there, and
    Python swallows it, printing "Exception ignored in ..." with a traceback (seen in CI): the interrupt is
    honoured here the same way, exit 0, quiet."""
    def hook(unraisable):  # noqa: ANN001
        if _interrupted(unraisable.exc_value):
            _exit_quietly()
        previous(unraisable)
    return hook


def install_startup_handlers() -> None:
    """Install the start-up SIGINT/SIGTERM handlers (idempotent; main thread only, else no-op)."""
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) is not _on_signal:
                signal.signal(sig, _on_signal)
    except ValueError:      # not the main thread: leave the handlers alone
        return
    for name, wrap in (("excepthook", _quiet_excepthook), ("unraisablehook", _quiet_unraisablehook)):
        if not getattr(getattr(sys, name), "_omx_quiet", False):
            hook = wrap(getattr(sys, name))
            hook._omx_quiet = True  # type: ignore[attr-defined]
            setattr(sys, name, hook)


install_startup_handlers()

