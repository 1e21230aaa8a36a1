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
def sigterm_as_ctrl_c():
    """Within: SIGTERM raises KeyboardInterrupt, as Ctrl-C does, so a CLI stopped by `kill` or a supervisor
    cleans up the same way (the tuner writes its best so far; the demo and the studies stop their processes)."""
    previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
