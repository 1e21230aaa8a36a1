"""`omx_study NAME`: reproduce a seed paper's experiment with one command (DESIGN §8).

Each study prints a table, writes its plots and data under --output-dir, and exits 1 when its own check fails
(2 on bad arguments, 130 on Ctrl-C or SIGTERM). Studies in JSON_STUDIES also take --json: the results (the
numbers of the table, keyed by row and column) and the checks as one JSON object on stdout instead of the text
report.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from .args import OneLineParser, sigterm_as_ctrl_c


def _dynamics(args):
    from ..studies import dynamics

    return dynamics.run(args.output_dir, duration_s=args.duration, rate_hz=args.rate, plot=not args.no_plot)


def _table4(args):
    from ..studies import table4

    return table4.run(args.output_dir, duration_s=args.duration, rate_hz=args.rate, gains_dir=args.gains,
                      plot=not args.no_plot)


def _tracking(args):
    from ..studies import tracking

    return tracking.run(args.output_dir, rate_hz=args.rate, omx_rate_hz=args.omx_rate, move_s=args.move_duration,
                        plot=not args.no_plot)


def _closed_loop(args):
    from ..studies import closed_loop

    criteria = closed_loop.CRITERIA if args.criterion == "all" else (args.criterion,)
    return closed_loop.run(args.output_dir, criteria, plot=not args.no_plot)


def _pelican(args):
    from ..studies import pelican

    return pelican.run_pelican(args.output_dir, duration_s=args.duration, rate_hz=args.rate, plot=not args.no_plot)


def _robustness(args):
    from ..studies import pelican

    return pelican.run_robustness(args.output_dir, duration_s=args.duration, rate_hz=args.rate,
                                  plot=not args.no_plot)


STUDIES = {
    "dynamics": (_dynamics, "seed 000 Fig. 3: Euler–Lagrange model vs Pinocchio RNEA along a 4-5-6-7 move"),
    "table4": (_table4, "seed 000 Tables III/IV, Figs. 4-8: the five Table III gain sets on the pi/4 step"),
    "closed_loop": (_closed_loop, "seed 000 Table IV through the processes: lockstep driver + controller + recorder, "
                                  "the bag analysed, beside the tuner's rollout and the paper"),
    "pelican": (_pelican, "seed 001 §5: eq. 23 bounds, k_g, gains (37)/(38) through the DC motors (Figs. 1-2)"),
    "robustness": (_robustness, "seed 001 Prop. 2: final errors with 10 % errors in g(q_d), K_m, R vs eq. 28"),
    "tracking": (_tracking, "seed 002 §4, Figs. 1-3: PD, PD+feedforward, modified PD+feedforward tracking a line "
                            "(and the OM-X along seed 000's 4-5-6-7 move)"),
}

# study -> (default duration s, default rate Hz) of its --duration / --rate
TIMING = {"dynamics": (2.0, 1000.0), "table4": (1.0, 4000.0), "pelican": (5.0, 1000.0), "robustness": (20.0, 1000.0)}
JSON_STUDIES = frozenset({"table4", "closed_loop", "pelican", "robustness", "tracking"})


def _positive(text):
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text}")
    return value


def _extra_arguments(name, p) -> None:
    """Options only one study has."""
    if name == "table4":
        p.add_argument("--gains", type=Path, metavar="DIR",
                       help="add the tuner's tuned_<criterion>.yaml found in DIR as more rows (e.g. config/gains)")
    elif name == "closed_loop":
        p.add_argument("--criterion", choices=("all", "iae", "ise", "itae", "itse", "ptl"), default="all",
                       help="the Table III row to run (default all five, ~15 s each)")
    elif name == "tracking":
        p.add_argument("--rate", type=_positive, default=1000.0,
                       help="control rate of seed 002's robot, Hz (not given by the paper; default 1000)")
        p.add_argument("--omx-rate", type=_positive, default=4000.0, help="control rate of the OM-X runs, Hz "
                       "(default 4000: the Table III gains need > 2 kHz, DESIGN §6)")
        p.add_argument("--move-duration", type=_positive, default=2.0,
                       help="duration of the OM-X's 4-5-6-7 move, s (default 2)")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="omx_study", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="study", required=True, metavar="NAME")
    for name, (_, help_text) in STUDIES.items():
        p = sub.add_parser(name, help=help_text.replace("%", "%%"), description=help_text)   # help is %-formatted
        p.add_argument("--output-dir", type=Path, default=Path("out") / name, help="where plots and data go")
        p.add_argument("--no-plot", action="store_true", help="skip the PNG plots")
        if name in TIMING:
            duration, rate = TIMING[name]
            p.add_argument("--duration", type=_positive, default=duration,
                           help=f"{'move' if name == 'dynamics' else 'simulated'} duration, s (default {duration:g})")
            p.add_argument("--rate", type=_positive, default=rate,
                           help=f"{'sample' if name == 'dynamics' else 'control'} rate, Hz (default {rate:g})")
        _extra_arguments(name, p)
        if name in JSON_STUDIES:
            p.add_argument("--json", action="store_true",
                           help="print the results and checks as JSON on stdout instead of the table")
    return parser


def to_json(name, result) -> str:
    """The study's results (its table's numbers, `result.data`) and checks as a JSON document."""
    return json.dumps({"study": name, "title": result.title, "passed": result.passed,
                       "results": getattr(result, "data", {}),
                       "checks": [dataclasses.asdict(c) for c in result.checks],
                       "files": [str(f) for f in result.files]}, indent=2, ensure_ascii=False,
                      default=lambda o: o.item() if hasattr(o, "item") else str(o))   # numpy scalars


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)   # exits 2 with one usage line on bad arguments
    try:
        with sigterm_as_ctrl_c():      # closed_loop's processes are stopped either way
            result = STUDIES[args.study][0](args)
    except KeyboardInterrupt:
        print("omx_study: interrupted", file=sys.stderr)
        return 130
    except (OSError, ValueError) as exc:
        print(f"omx_study: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:      # a study's processes failed (closed_loop: the stage and why)
        print(f"omx_study: {args.study} failed: {exc}", file=sys.stderr)
        return 1
    print(to_json(args.study, result) if getattr(args, "json", False) else result.report())
    return 0 if result.passed else 1


if __name__ == "__main__":
    sys.exit(main())
