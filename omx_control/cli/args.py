"""What every CLI of the package shares on its command line (DESIGN §3: bad arguments → one line on stderr, exit 2)."""
from __future__ import annotations

import argparse
import sys


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line, ``<executable>: error: <message>``, on stderr and exit 2 (argparse's
    own prints the usage first). Sub-parsers (``add_subparsers(parser_class=OneLineParser)``) name the executable
    too, not ``<executable> <command>``."""

    def error(self, message):
        print(f"{self.prog.split()[0]}: error: {message}", file=sys.stderr, flush=True)
        sys.exit(2)
