"""What every CLI of the package shares on its command line (DESIGN §3: bad arguments → one line on stderr, exit 2)."""
from __future__ import annotations

import argparse
import contextlib
import signal
import sys


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line, ``<executable>: error: <message>``, on stderr and exit 2 (argparse's
    own prints the usage first). Sub-parsers (``add_subparsers(parser_class=OneLineParser)``) name the executable
    too, not ``<executable> <command>``."""

    def error(self, message):
        print(f"{self.prog.split()[0]}: error: {message}", file=sys.stderr, flush=True)
        sys.exit(2)


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


@contextlib.contextmanager
def _handling(signals, handler):
    """Within: `handler` for each of `signals`; the handlers before are restored after."""
    previous = {sig: signal.signal(sig, handler) for sig in signals}
    try:
        yield
    finally:
        for sig, before in previous.items():
            signal.signal(sig, before)


def sigterm_as_ctrl_c():
    """Within: SIGTERM raises KeyboardInterrupt, as Ctrl-C does, so a CLI stopped by `kill` or a supervisor
    cleans up the same way (the tuner writes its best so far; the demo and the studies stop their processes)."""
    return _handling((signal.SIGTERM,), _raise_keyboard_interrupt)


@contextlib.contextmanager
def signals_held(raise_after: bool = True):
    """SIGINT / SIGTERM within the block are held, then raised as KeyboardInterrupt at its end (`raise_after`;
    else only swallowed). omx_demo holds them around starting a child and recording it (a Ctrl-C inside Popen —
    fork, exec, reading its error pipe — left an omx_goal running that no one knew of, so no one stopped it),
    around the clean-up (a second Ctrl-C does not cut the stopping of the processes short), and around rclpy's
    spin (raised inside take_message, a KeyboardInterrupt came out as pybind11's RuntimeError)."""
    held = []
    with _handling((signal.SIGINT, signal.SIGTERM), lambda signum, frame: held.append(signum)):
        yield
    if held and raise_after:
        raise KeyboardInterrupt
