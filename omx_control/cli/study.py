"""`omx_study NAME`: reproduce a seed paper's experiment with one command (DESIGN §8).

Each study prints a table, writes its plots and data under --output-dir, and exits 1 when its own check fails
(2 on bad arguments, 130 on Ctrl-C).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _dynamics(args):
    from ..studies import dynamics

    return dynamics.run(args.output_dir, duration_s=args.duration, rate_hz=args.rate, plot=not args.no_plot)


STUDIES = {
    "dynamics": (_dynamics, "seed 000 Fig. 3: Euler–Lagrange model vs Pinocchio RNEA along a 4-5-6-7 move"),
}


def _positive(text):
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="omx_study", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="study", required=True, metavar="NAME")
    for name, (_, help_text) in STUDIES.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--output-dir", type=Path, default=Path("out") / name, help="where plots and data go")
        p.add_argument("--no-plot", action="store_true", help="skip the PNG plots")
        if name == "dynamics":
            p.add_argument("--duration", type=_positive, default=2.0, help="move duration, s (default 2)")
            p.add_argument("--rate", type=_positive, default=1000.0, help="sample rate, Hz (default 1000)")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)   # exits 2 with one usage line on bad arguments
    try:
        result = STUDIES[args.study][0](args)
    except KeyboardInterrupt:
        print("omx_study: interrupted", file=sys.stderr)
        return 130
    except (OSError, ValueError) as exc:
        print(f"omx_study: error: {exc}", file=sys.stderr)
        return 2
    print(result.report())
    return 0 if result.passed else 1


if __name__ == "__main__":
    sys.exit(main())
