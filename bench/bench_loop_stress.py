"""The realtime loop under stress, repeated (issue 11): malformed floods and start-ups, idle and busy.

    .venv/bin/python bench/bench_loop_stress.py [--trials 5] [--startups 30] [--loads idle busy]
                                                [--scheduling normal default-slice fifo]

The loop as a user starts it (test/helpers/loop_harness.py): `omx_driver --params-file config/driver.yaml`
(realtime 1 kHz), 0.5 s later `omx_controller --params-file config/controller.yaml`; "busy" = one CPU-bound
process beside them. Figures come from the driver's diagnostics (answered samples, unanswered fraction,
missed periods), the controller's (skipped states, gains in use, measured command delay) and the states an
outside subscriber receives (hold deviation, state age).

Floods: per load, one loop; the arm holds a pose; `--trials` times a 1 s window without flood (the baseline,
same run) and a 1 s flood of malformed messages on every input topic (test/helpers/flood.py, 100/s per
topic), each followed by a goal that must be reached within 1e-3 rad in 2 s. Prints each window and the
worst case per column. Start-ups: `--startups` fresh loops per load: first answer latency (the driver's: from the
first answered sample's time to its command's arrival; and the controller's split of it: how old that state was
when the controller read it, and how long after reading it its command was sent), state age p99 over 2 s after
"ready" (at the observer's DDS reader: reception − stamp, split into the driver's write and the transport; the
observer's own Python lag after reception is printed, not counted), error 2 s after a goal, and whether the controller warned about its rate. At normal scheduling each start-up
is followed by the same start-up with bench_controller's echo node in place of the controller (the baseline of the
first answer: a node that computes nothing), whose first answer is printed beside the controller's.
Targets (issue 11): >= 99 % answered, hold within 1e-3 rad, goals reached, state age <= 5 ms, first answer
within one period, no rate warnings.
"""
from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "test"), str(REPO)]

import numpy as np  # noqa: E402

from helpers.loop_harness import GOAL, HOLD, RealtimeLoop, cpu_hog  # noqa: E402  (conftest: ROS domain)


def window(loop, flood, target):
    """One 1 s window (flood or not) while the arm holds `target`: the figures of that window (a flood's window
    ends with its last message, before its node leaves the graph)."""
    start, end = {}, {}

    def begin():
        start["before"] = loop.loop_status()
        loop.reset_statistics()
        start["t0"] = loop.now_ns()

    def finish():
        end["t1"] = loop.now_ns()
        end["bus"] = loop.fresh_bus(end["t1"])
        end["after"] = loop.loop_status()
    if flood:
        summary = loop.flood(duration=1.0, rate=100.0, on_start=begin, on_end=finish)
    else:
        begin()
        time.sleep(1.0)
        finish()
        summary = {"messages": 0}
    before, t0 = start["before"], start["t0"]
    t1, bus, after = end["t1"], end["bus"], end["after"]
    seconds = (int(bus["ticks"]) + int(bus["missed_periods"])) / 1000.0
    return {"messages": summary["messages"],
            "answered %": 100.0 * (1.0 - float(bus["unanswered_fraction"])),
            "skipped": int(after.get("skipped_states", 0)) - int(before.get("skipped_states", 0)),
            "deviation rad": loop.hold_deviation(target, t0, t1),
            "rate Hz": int(bus["answered_samples"]) / seconds if seconds else 0.0,
            "missed": int(bus["missed_periods"]),
            "latency p99 ms": 1e3 * float(bus["answer_latency_p99_s"]),
            "delay": after.get("command_delay_periods", "?"), "gains": after.get("gains", "?")}


EXTRA = {"driver_args": (), "controller_args": ()}     # --driver-param / --controller-param, after the scheduling's


def node_args(scheduling):
    """RealtimeLoop's extra node arguments: none (config/*.yaml: normal scheduling, time_slice 0.5 ms), the
    kernel's default slice (time_slice 0), or the fifo priorities; then the command line's own."""
    args = {"normal": {"driver_args": (), "controller_args": ()},
            "default-slice": {"driver_args": ("-p", "time_slice:=0.0"), "controller_args": ("-p", "time_slice:=0.0")},
            "fifo": {"driver_args": ("-p", "realtime_priority:=40"),
                     "controller_args": ("-p", "realtime_priority:=30")}}[scheduling]
    return {k: v + EXTRA[k] for k, v in args.items()}


def floods(load, trials, workdir, scheduling):
    loop = RealtimeLoop(workdir, observe="sampled", **node_args(scheduling))
    rows = {"baseline": [], "flood": []}
    missed_goals = 0
    try:
        loop.wait_answering()
        target = HOLD
        if not loop.reached(target):
            missed_goals += 1
        for trial in range(trials):
            for kind in ("baseline", "flood"):
                row = window(loop, kind == "flood", target)
                rows[kind].append(row)
                print(f"  {load:4s} {kind:8s} {trial}: " + ", ".join(
                    f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()), flush=True)
                target = GOAL if np.array_equal(target, HOLD) else HOLD
                if not loop.reached(target):
                    missed_goals += 1
                    print(f"  {load:4s} goal {target} NOT reached within 1e-3 rad in 2 s", flush=True)
    finally:
        codes = loop.stop()
    return rows, missed_goals, codes


def echo_first_answer(workdir, scheduling):
    """The baseline of a start-up's first answer: the same start-up (driver, 0.5 s later the answering node) with
    bench_controller's echo node in place of the controller (no law, no model, no warm-up). The driver's
    first_answer_latency, ms."""
    loop = RealtimeLoop(workdir, start_controller=False, observe="sampled", **node_args(scheduling))
    try:
        time.sleep(0.5)
        loop.start_echo()
        assert loop.probe.wait_until(lambda: int(loop.bus().get("answered_samples", 0)) > 0, 60.0), loop.logs()
        return 1e3 * float(loop.bus()["first_answer_latency_s"])
    finally:
        loop.stop()


def startups(load, count, workdir, scheduling):
    worst = {"first answer ms": 0.0, "controller's first answer ms": 0.0, "first state age ms": 0.0,
             "state age p99 ms": 0.0, "observer's read lag p99 ms (not counted)": 0.0,
             "controller's own state age p99 ms": 0.0, "goal error rad": 0.0}
    warned = 0
    firsts, echoes = [], []
    failed = {"first answer > 1 ms": 0, "first answer > 5 ms": 0, "controller's first answer > 1 ms": 0,
              "state age p99 > 5 ms": 0, "goal error > 1e-3": 0}
    for k in range(count):
        loop = RealtimeLoop(Path(workdir) / f"startup{k}", **node_args(scheduling))
        try:
            loop.wait_answering()
            t_ready = loop.now_ns()
            loop.probe.wait_until(lambda: loop.states and loop.states[-1][1] > t_ready + 2_000_000_000, 20.0)
            ages = loop.state_ages_ms(t_ready, t_ready + 2_000_000_000)
            split = loop.state_age_split_ms(t_ready, t_ready + 2_000_000_000)
            first = 1e3 * float(loop.bus()["first_answer_latency_s"])
            # (once, 2026-12-25, the observer had no loop status of the controller 2 s after "ready": printed as nan)
            loop.probe.wait_until(lambda: "first_answer_ms" in loop.loop_status(), 5.0)
            status = loop.loop_status()
            own, first_age = (float(status.get(key, "nan")) for key in ("first_answer_ms", "first_answer_state_age_ms"))
            # the controller's own view (its 1 s diagnostics windows ending in the 2 s): the age of the states it read
            own_ages = [float(v["state_age_p99_ms"]) for v in loop.loop_statuses(t_ready + 900_000_000,
                                                                                 t_ready + 2_100_000_000)
                        if v.get("state_age_p99_ms", "nan") != "nan"]
            own_age = max(own_ages) if own_ages else float("nan")
            t_goal = loop.goal(HOLD)
            loop.probe.wait_until(lambda: loop.states[-1][1] > t_goal + 2_300_000_000, 20.0)
            error = loop.error_after(HOLD, t_goal, 2.0)
            log = loop.controller.stderr
            bad = "UNSTABLE" in log or "commanding stopped" in log or "fallback" in log
            warned += bad
            for target, missed in (("first answer > 1 ms", first > 1.0), ("first answer > 5 ms", first > 5.0),
                                   ("controller's first answer > 1 ms", own > 1.0),
                                   ("state age p99 > 5 ms", np.percentile(ages, 99) > 5.0),
                                   ("goal error > 1e-3", error > 1e-3)):
                failed[target] += bool(missed)
            worst = {"first answer ms": max(worst["first answer ms"], first),
                     "controller's first answer ms": max(worst["controller's first answer ms"], own),
                     "first state age ms": max(worst["first state age ms"], first_age),
                     "state age p99 ms": max(worst["state age p99 ms"], float(np.percentile(ages, 99))),
                     "observer's read lag p99 ms (not counted)": max(
                         worst["observer's read lag p99 ms (not counted)"], split["read"]),
                     "controller's own state age p99 ms": max(worst["controller's own state age p99 ms"], own_age),
                     "goal error rad": max(worst["goal error rad"], error)}
            firsts.append(first)
            print(f"  {load:4s} start-up {k:2d}: first answer {first:.3f} ms (its state {first_age:.3f} ms old "
                  f"when read, its command sent {own:.3f} ms later), state age p99 "
                  f"{np.percentile(ages, 99):.2f} ms (p99 of the driver's write {split['write']:.2f}, transport "
                  f"{split['transport']:.2f}; this observer's Python read lag {split['read']:.2f}, not counted; the controller's own "
                  f"p99 {own_age:.2f}), "
                  f"goal error after 2 s {error:.1e} rad"
                  + (", WARNED" if bad else ""), flush=True)
        finally:
            loop.stop()
        if scheduling == "normal":        # the echo node has no priority parameter: a baseline at normal scheduling
            echoes.append(echo_first_answer(Path(workdir) / f"echo{k}", scheduling))
            print(f"  {load:4s} start-up {k:2d}, echo node instead (baseline): first answer {echoes[-1]:.3f} ms",
                  flush=True)
    if echoes:
        worst["first answer median ms"] = float(np.median(firsts))
        worst["echo's first answer median ms"] = float(np.median(echoes))
        worst["echo's worst first answer ms"] = max(echoes)
        failed["echo's first answer > 1 ms"] = sum(e > 1.0 for e in echoes)
    return worst, warned, failed


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=5, help="flood windows per load (default 5)")
    parser.add_argument("--startups", type=int, default=30, help="start-ups per load (default 30; 0: none)")
    parser.add_argument("--loads", nargs="+", default=["idle", "busy"], choices=["idle", "busy"])
    parser.add_argument("--scheduling", nargs="+", default=["normal"], choices=["normal", "default-slice", "fifo"],
                        help="normal: config/*.yaml as shipped (realtime_priority 0, time_slice 0.5 ms); "
                             "default-slice: time_slice 0 (the kernel's slice); fifo: SCHED_FIFO, driver "
                             "realtime_priority 40, controller 30; several: compared in one run (default normal)")
    parser.add_argument("--driver-param", action="append", default=[], metavar="NAME:=VALUE",
                        help="one more driver parameter for every loop (repeatable), e.g. spin_wait:=0.0")
    parser.add_argument("--controller-param", action="append", default=[], metavar="NAME:=VALUE",
                        help="one more controller parameter for every loop (repeatable)")
    args = parser.parse_args()
    EXTRA["driver_args"] = tuple(a for p in args.driver_param for a in ("-p", p))
    EXTRA["controller_args"] = tuple(a for p in args.controller_param for a in ("-p", p))
    workdir = Path(tempfile.mkdtemp(prefix="bench_loop_stress_"))
    print(f"bench_loop_stress: realtime driver 1 kHz + controller (config/*.yaml); logs in {workdir}")
    summary = []
    for scheduling in args.scheduling:
        summary.append(f" scheduling {scheduling}:")
        run_loads(args, workdir / scheduling, scheduling, summary)
    print("bench_loop_stress summary (targets: answered >= 99 %, deviation <= 1e-3 rad, goals reached, "
          "state age p99 <= 5 ms, first answer <= 1 ms, no warnings):")
    print("\n".join(summary))


def run_loads(args, workdir, scheduling, summary):
    for load in args.loads:
        with cpu_hog() if load == "busy" else contextlib.nullcontext():
            if args.trials:
                rows, missed_goals, codes = floods(load, args.trials, workdir / f"flood_{load}", scheduling)
                for kind in ("baseline", "flood"):
                    r = rows[kind]
                    summary.append(f"  {load:4s} {kind:8s} worst of {len(r)}: answered "
                                   f"{min(x['answered %'] for x in r):.3f} %, skipped {max(x['skipped'] for x in r)}, "
                                   f"hold deviation {max(x['deviation rad'] for x in r):.2e} rad, loop rate "
                                   f"{min(x['rate Hz'] for x in r):.1f} Hz, missed periods "
                                   f"{max(x['missed'] for x in r)}, answer latency p99 "
                                   f"{max(x['latency p99 ms'] for x in r):.2f} ms")
                summary.append(f"  {load:4s} goals missed after the windows: {missed_goals}; exit codes {codes}")
            if args.startups:
                worst, warned, failed = startups(load, args.startups, workdir / f"startups_{load}", scheduling)
                summary.append(f"  {load:4s} {args.startups} start-ups, worst (medians where named): " + ", ".join(
                    f"{k} {v:.3g}" for k, v in worst.items()) + "; start-ups with " + ", ".join(
                    f"{k}: {v}" for k, v in failed.items()) + f"; with a rate / gain warning: {warned}")


if __name__ == "__main__":
    main()
