"""`omx_analyze`: a rosbag2 bag → the DESIGN §7 indices of every step in it (table, JSON, plot).

    omx_analyze BAG [--segment auto|T0:T1] [--window S] [--torque-limit NM] [--json] [--plot FILE.png]
                    [--expect FILE.json]

Reads MCAP and sqlite3 bags (rosbags AnyReader, Jazzy typestore): ours from `omx_recorder`, or one from
``ros2 bag record`` on a ROS install. Needed topics: ``joint_states`` (θ, θ̇) and ``reference`` (θd, θ̇d,
commanded torque u after saturation); a sample counts when both have its stamp (the controller stamps
its answer with the state's stamp, DESIGN §4), so times are the driver's sample times (sim time in
lockstep), in s from the first joint_states stamp.

Segments (``--segment auto``, default): one per step — θd starts to move after rest, or jumps (by more than
1 mrad, and 50× the previous tick's change) — each labelled ``goal`` / ``trajectory`` when such a message
was received within 0.5 s before it, else ``reference``; a segment runs to the sample before the next one
starts, or to the end, at most ``--window`` s. ``--segment T0:T1`` analyses [T0, T1] s instead.
t0 is the first sample that carries the new θd (its state is still at rest: the step acts from there).

Per segment (omx_control.metrics, the functions the tuner uses): IAE, ISE, ITAE, ITSE, L, L_de, ONI, J0
with e = θd − θ, ė = θ̇d − θ̇ measured, ë by finite differences; per joint overshoot %, 10–90 % rise time,
2 % settling time, steady-state error (final θd − θ(tf)), peak |u| and time at ±torque limit.
``--expect`` puts predicted indices beside the measured ones: an ``omx_tuner`` JSON (its ``indices``) or a
flat {"ISE": 0.12, ...} object. Exit status: 0; 1 no segment found; 2 bad arguments, an unreadable or
truncated bag, or needed topics missing (the message names them).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from omx_control import metrics
from omx_control.bags import mcap_scan
from omx_control.errors import ConfigError
from omx_control.joint_io import JointInputError, JointOrder
from omx_control.cli.args import OneLineParser

PROGRAM = "omx_analyze"
NEEDED = ("joint_states", "reference")
COMMAND_TOPICS = ("goal", "trajectory", "goal_pose")
INDEX_KEYS = ("IAE", "ISE", "ITAE", "ITSE", "L", "L_de", "ONI", "J0")
JOINT_KEYS = ("overshoot_pct", "rise_time", "settling_time", "steady_state_error", "peak_torque",
              "saturation_time")
JUMP_RAD = 1e-3
JUMP_RATIO = 50.0
REST_EPS = 1e-12
COMMAND_LEAD_S = 0.5
DEFAULT_TORQUE_LIMIT_NM = 4.0


class AnalysisError(Exception):
    """Bad input (unreadable bag, missing topics, bad segment): the message says what, exit 2."""


@dataclass
class BagData:
    """Joined samples of a bag: t (N,) s from ``t_base_ns``; q, dq, qd, dqd, u (N, n) rad, rad/s, N·m."""
    path: str
    names: list
    t_base_ns: int
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    qd: np.ndarray
    dqd: np.ndarray
    u: np.ndarray
    t_log: np.ndarray            # (N,) s, the reference messages' bag (receive) times, same base
    commands: list = field(default_factory=list)   # [(bag time s, topic short name)]
    counts: dict = field(default_factory=dict)


@dataclass
class Segment:
    t0: float
    tf: float
    source: str


def _short(topic: str) -> str:
    return topic.rstrip("/").rsplit("/", 1)[-1]


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


# ------------------------------------------------------------------------------------------ reading
@dataclass
class JointColumns:
    """One JointState topic of a bag as columns, one row per stamp (the last message of a stamp wins), in stamp
    order: `names` (the first message's), stamps and bag (receive) times (int64 ns), position / velocity / effort
    (N, n) in `names` order (NaN rows where a message's field is empty or of another size, or lacks a name)."""
    names: list
    stamp: np.ndarray
    log: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def __len__(self) -> int:
        return int(self.stamp.size)


def _address(array: np.ndarray) -> int:
    return array.__array_interface__["data"][0]


def _fields_of(order, sample_names, arrays, n):
    """The three fields of one message (names `sample_names`, values `arrays`) in the topic's joint order
    (`order`: a joint_io.JointOrder of the first message's names, extra joints ignored by name, or None when those
    names cannot be one); NaN for a field that does not fit (a missing or duplicate name, a wrong length, NaN/inf;
    joints beyond the topic's are ignored). A message without names is taken to be in the topic's order."""
    out = []
    for values in arrays:
        values = np.asarray(values, dtype=float)
        got = None
        if not len(sample_names):
            got = values if values.size == n else None
        elif order is not None:
            try:
                got = order.order_optional(sample_names, values)
            except JointInputError:
                pass
        out.append(np.full(n, np.nan) if got is None else got)
    return out


def decode_joint_states(messages, deserialize) -> JointColumns:
    """The messages of one JointState topic (`mcap_scan.Messages`, or a list [(bag time ns, CDR bytes)]) ->
    JointColumns.

    A recorded loop sends the same names, frame_id and field sizes in every message, so its messages have one
    length and differ only in the stamp and the float64 values: those are read for all of them at once as numpy
    views once every other byte, padding included, is checked equal to the first message's (`mcap_scan.gather`
    lays them out as an (N, L) block). Any other message is parsed alone (omx_control.ros.wire), or by
    `deserialize(bytes)` (rosbags) when it is in another representation. (rosbags' deserializer alone: ~10-40 µs
    a message here.)"""
    from omx_control.ros.wire import FIELDS, WireError, parse

    if not isinstance(messages, mcap_scan.Messages):
        messages = mcap_scan.Messages.from_list(messages)
    count = len(messages)
    log = messages.log
    stamp = np.empty(count, dtype=np.int64)
    data0 = messages.raw(0) if count else b""
    try:
        first = parse(data0) if count else None       # its arrays are views of data0: their offsets in it
    except WireError:
        first = None
    if first is None and count:
        names = list(deserialize(data0).name)
    else:
        names = list(first.name) if first is not None else []
    n = len(names)
    try:
        order = JointOrder(names, ignore_extra=True)
    except ConfigError:
        order = None                                  # no names, or duplicates: only unnamed messages fit
    columns = {f: np.full((count, n), np.nan) for f in FIELDS}
    done = np.zeros(count, dtype=bool)
    if first is not None:
        size = len(data0)
        base = _address(np.frombuffer(data0, np.uint8))
        rows = np.flatnonzero(messages.length == size)
        block = np.empty((rows.size, size), dtype=np.uint8)
        mcap_scan.gather(messages.buffer, messages.offset, rows, size, block)
        fixed = np.ones(size, dtype=bool)
        fixed[4:12] = False                                     # header.stamp: sec, nanosec
        spans = {}
        for f in FIELDS:
            values = getattr(first, f)
            if values.size:
                offset = _address(values) - base
                spans[f] = (offset, values.size)
                fixed[offset:offset + 8 * values.size] = False
        same = mcap_scan.like_first(block, fixed)
        rows, block = rows[same], block[same]
        seconds = np.ascontiguousarray(block[:, 4:8]).view("<i4")[:, 0].astype(np.int64)
        nanos = np.ascontiguousarray(block[:, 8:12]).view("<u4")[:, 0].astype(np.int64)
        stamp[rows] = seconds * 1_000_000_000 + nanos
        for f, (offset, size_f) in spans.items():
            if size_f == n:
                columns[f][rows] = np.ascontiguousarray(block[:, offset:offset + 8 * n]).view("<f8")
        done[rows] = True
    for i in np.flatnonzero(~done):
        data = messages.raw(i)
        try:
            s = parse(data)
            sample_names, arrays, stamp_ns = s.name, (s.position, s.velocity, s.effort), s.stamp_ns
        except WireError:
            msg = deserialize(data)
            sample_names = list(msg.name)
            arrays = (msg.position, msg.velocity, msg.effort)
            stamp_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        stamp[i] = stamp_ns
        for f, values in zip(FIELDS, _fields_of(order, sample_names, arrays, n)):
            columns[f][i] = values
    # one row per stamp, the last message of a stamp, in stamp order
    _, last_first = np.unique(stamp[::-1], return_index=True)
    keep = count - 1 - last_first
    return JointColumns(names, stamp[keep], log[keep], *(columns[f][keep] for f in FIELDS))


def _read_joint_states(reader, connection) -> JointColumns:
    raws = [(log_ns, raw) for _, log_ns, raw in reader.messages(connections=[connection])]
    return decode_joint_states(raws, lambda raw: reader.deserialize(raw, connection.msgtype))


def load_bag(path) -> BagData:
    """Read the samples and command times of a bag (dir of a rosbag2 bag). Raises AnalysisError."""
    from rosbags.highlevel import AnyReader
    from omx_control.bags.writer import typestore

    path = Path(path)
    if not path.exists():
        raise AnalysisError(f"{path}: no such bag")
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            by_name = {}
            for conn in reader.connections:
                by_name.setdefault(_short(conn.topic), conn)
            missing = [n for n in NEEDED if n not in by_name]
            if missing:
                have = ", ".join(sorted({c.topic for c in reader.connections})) or "no topics"
                raise AnalysisError(f"{path} lacks the topic{'s' if len(missing) > 1 else ''} "
                                    f"{', '.join('/' + m for m in missing)} needed for the indices (it has: {have})")
            for n in NEEDED:
                if by_name[n].msgtype != "sensor_msgs/msg/JointState":
                    raise AnalysisError(f"{path}: {by_name[n].topic} is {by_name[n].msgtype}, "
                                        "expected sensor_msgs/msg/JointState")
            wanted = [by_name[n].topic for n in (*NEEDED, *COMMAND_TOPICS) if n in by_name]
            fast = mcap_scan.read_topics(path, wanted)       # one pass over the MCAP chunks; None: use rosbags
            if fast is None:
                states = _read_joint_states(reader, by_name["joint_states"])
                refs = _read_joint_states(reader, by_name["reference"])
            else:
                states, refs = (decode_joint_states(fast[by_name[n].topic], lambda raw, c=by_name[n]:
                                                    reader.deserialize(raw, c.msgtype)) for n in NEEDED)
            commands = []
            for name in COMMAND_TOPICS:
                if name in by_name:
                    logs = (fast[by_name[name].topic].log.tolist() if fast is not None else
                            [log_ns for _, log_ns, _ in reader.messages(connections=[by_name[name]])])
                    commands += [(log_ns, name) for log_ns in logs]
            counts = {c.topic: c.msgcount for c in reader.connections}
    except AnalysisError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds for broken files
        hint = "" if (path / "metadata.yaml").exists() else \
            f" (no metadata.yaml: a bag left by a killed recorder is recovered by 'omx_recorder --reindex {path}')"
        raise AnalysisError(f"{path}: unreadable or truncated bag: {_one_line(exc)}{hint}") from None
    return _join(str(path), states, refs, sorted(commands), counts)


def _join(path, states: JointColumns, refs: JointColumns, commands, counts) -> BagData:
    """Samples whose stamp is on both joint_states and reference, in stamp order; joints in the state's order."""
    if not len(states) or not len(refs):
        empty = [n for n, d in (("/joint_states", states), ("/reference", refs)) if not len(d)]
        raise AnalysisError(f"{path}: no messages on {', '.join(empty)}")
    names = states.names
    _, i_state, i_ref = np.intersect1d(states.stamp, refs.stamp, assume_unique=True, return_indices=True)
    if i_state.size < 3:
        raise AnalysisError(f"{path}: only {i_state.size} samples have both a joint_states and a reference "
                            "message with the same stamp (expected the controller's answers to the driver)")
    ref_fields = [refs.position, refs.velocity, refs.effort]
    if refs.names != names:
        if sorted(refs.names) != sorted(names):
            raise AnalysisError(f"{path}: /reference names {refs.names}, /joint_states names {names}: "
                                "expected the same joints")
        order = [refs.names.index(j) for j in names]
        ref_fields = [f[:, order] for f in ref_fields]
    base = int(states.stamp.min())
    t = (states.stamp[i_state] - base) * 1e-9
    t_log = (refs.log[i_ref] - base) * 1e-9
    return BagData(path=path, names=list(names), t_base_ns=base, t=t,
                   q=states.position[i_state], dq=states.velocity[i_state],
                   qd=ref_fields[0][i_ref], dqd=ref_fields[1][i_ref], u=ref_fields[2][i_ref],
                   t_log=t_log, commands=[((ns - base) * 1e-9, name) for ns, name in commands], counts=counts)


# ------------------------------------------------------------------------------------------ segments
def find_segments(data: BagData, window: Optional[float] = None) -> list:
    """Steps in the reference: θd starts to move after rest, or jumps (module doc)."""
    step = np.abs(np.diff(data.qd, axis=0)).max(axis=1)           # (N-1,) rad per tick
    moving = step > REST_EPS
    previous = np.concatenate([[0.0], step[:-1]])
    starts = moving & ((previous <= REST_EPS) | ((step > JUMP_RAD) & (step > JUMP_RATIO * previous)))
    start_index = np.flatnonzero(starts) + 1                       # first sample with the new θd
    segments = []
    for k, i in enumerate(start_index):
        end = start_index[k + 1] - 1 if k + 1 < len(start_index) else data.t.size - 1
        t0, tf = float(data.t[i]), float(data.t[end])
        if window is not None:
            tf = min(tf, t0 + window + 1e-9)   # a sample at t0 + window is in (float stamps)
        if np.count_nonzero((data.t >= t0) & (data.t <= tf)) < 3:
            continue
        source = "reference"
        for t_cmd, name in data.commands:       # bag times: when the goal reached the recorder
            if data.t_log[i] - COMMAND_LEAD_S <= t_cmd <= data.t_log[i] + 0.05:
                source = name
        segments.append(Segment(t0, tf, source))
    return segments


def parse_segment(text: str) -> Optional[Segment]:
    """'auto' → None; 'T0:T1' (s from the first sample) → Segment. Raises AnalysisError."""
    if text == "auto":
        return None
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise AnalysisError(f"--segment {text!r}: expected 'auto' or T0:T1 in seconds, e.g. 1.0:2.0") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise AnalysisError(f"--segment {text!r}: expected T0 < T1")
    return Segment(lo, hi, "manual")


# ------------------------------------------------------------------------------------------ indices
def analyse_segment(data: BagData, segment: Segment, torque_limit: float) -> dict:
    """DESIGN §7 indices and per-joint figures of one segment (numbers: float, nan where undefined)."""
    t, keep = data.t, (data.t >= segment.t0) & (data.t <= segment.tf)
    if np.count_nonzero(keep) < 3:
        raise AnalysisError(f"segment {segment.t0:g}:{segment.tf:g} s holds {np.count_nonzero(keep)} samples "
                            f"(the bag's samples span 0:{t[-1]:g} s)")
    inside = np.flatnonzero(keep)
    first, last = int(inside[0]), int(inside[-1])
    t0, tf = float(t[first]), float(t[last])
    # the segment and two samples either side: the finite differences of the window's samples (ë from ė, and ė
    # from e where it is not measured) are those of the whole record, to the bit, at a segment's cost
    span = slice(max(first - 2, 0), min(last + 3, t.size))
    ts, q, qd, u = t[span], data.q[span], data.qd[span], data.u[span]
    indices = metrics.performance_indices(ts, qd - q, de=data.dqd[span] - data.dq[span], t0=t0, tf=tf)
    response = metrics.step_response(ts, q, data.qd[last], q_initial=data.q[first], t0=t0, tf=tf)
    torque = metrics.torque_usage(ts, u, torque_limit, t0=t0, tf=tf)
    per_joint = {**response, **torque}
    return {
        "t0": t0, "tf": tf, "source": segment.source, "samples": int(np.count_nonzero(keep)),
        "goal": [float(x) for x in data.qd[last]],
        "indices": {k: float(indices[k]) for k in INDEX_KEYS},
        "joints": {name: {k: float(per_joint[k][j]) for k in JOINT_KEYS} for j, name in enumerate(data.names)},
    }


def load_expected(path) -> dict:
    """Predicted indices from an omx_tuner JSON (key ``indices``) or a flat {index: number} object."""
    try:
        content = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise AnalysisError(f"--expect {path}: {_one_line(exc)} (expected a JSON file)") from None
    table = content.get("indices", content) if isinstance(content, dict) else None
    if not isinstance(table, dict):
        raise AnalysisError(f"--expect {path}: expected a JSON object with the indices (e.g. omx_tuner's output)")
    expected = {k: float(v) for k, v in table.items() if k in INDEX_KEYS and isinstance(v, (int, float))}
    if not expected:
        raise AnalysisError(f"--expect {path}: no indices among {', '.join(INDEX_KEYS)}")
    return expected


def analyse(path, segment: str = "auto", window: Optional[float] = None,
            torque_limit: float = DEFAULT_TORQUE_LIMIT_NM, expected: Optional[dict] = None) -> dict:
    """Everything `omx_analyze` prints, as a JSON-ready dict (NaN kept as float nan)."""
    data = load_bag(path)
    manual = parse_segment(segment)
    segments = [manual] if manual is not None else find_segments(data, window)
    result = {
        "bag": str(path), "joints": data.names, "torque_limit": torque_limit,
        "stamp_base_ns": data.t_base_ns, "samples": int(data.t.size), "span_s": float(data.t[-1]),
        "topics": data.counts, "segments": [analyse_segment(data, s, torque_limit) for s in segments],
    }
    if expected:
        result["expected"] = expected
    result["_data"] = data
    return result


# ------------------------------------------------------------------------------------------ output
def _num(x: float) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.6g}"


def format_table(result: dict) -> str:
    """The aligned text table of `analyse`'s result."""
    topics = ", ".join(f"{t} {n}" for t, n in result["topics"].items())
    lines = [f"bag {result['bag']}: {result['samples']} samples over {result['span_s']:.4f} s ({topics})"]
    expected = result.get("expected") or {}
    for k, seg in enumerate(result["segments"], 1):
        lines.append("")
        lines.append(f"segment {k}: t = {seg['t0']:.4f} .. {seg['tf']:.4f} s ({seg['tf'] - seg['t0']:.4f} s, "
                     f"{seg['samples']} samples, from {seg['source']}); goal "
                     + " ".join(f"{x:.4f}" for x in seg["goal"]) + " rad")
        head = f"  {'index':<6} {'measured':>12}"
        if expected:
            head += f" {'expected':>12} {'diff %':>8}"
        lines.append(head)
        for key in INDEX_KEYS:
            value = seg["indices"][key]
            row = f"  {key:<6} {_num(value):>12}"
            if expected:
                want = expected.get(key)
                diff = 100.0 * (value - want) / want if want not in (None, 0.0) else float("nan")
                row += f" {_num(want):>12} {_num(diff) if not math.isfinite(diff) else f'{diff:+.2f}':>8}"
            lines.append(row)
        names = list(seg["joints"])
        width = max(6, *(len(n) for n in names))
        cols = (("overshoot_pct", "overshoot %"), ("rise_time", "rise s"), ("settling_time", "settling s"),
                ("steady_state_error", "ss error rad"), ("peak_torque", "peak N·m"), ("saturation_time", "at limit s"))
        lines.append(f"  {'joint':<{width}} " + " ".join(f"{title:>12}" for _, title in cols))
        for name in names:
            lines.append(f"  {name:<{width}} " + " ".join(f"{_num(seg['joints'][name][key]):>12}" for key, _ in cols))
    if not result["segments"]:
        lines.append("no step found: θd never starts to move (give --segment T0:T1)")
    return "\n".join(lines)


def _json_safe(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items() if not k.startswith("_")}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def plot(result: dict, path) -> None:
    """Seed 000 Figs. 4–8 style: one panel per joint, θ and θd (rad) against t, commanded torque u (N·m) on
    a second axis; the analysed segments shaded. matplotlib's Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data: BagData = result["_data"]
    segs = result["segments"]
    lo = min((s["t0"] for s in segs), default=float(data.t[0]))
    hi = max((s["tf"] for s in segs), default=float(data.t[-1]))
    margin = 0.05 * (hi - lo)
    show = (data.t >= lo - margin) & (data.t <= hi + margin)
    t = data.t[show]
    n = len(data.names)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(8.0, 2.2 * n + 0.6), squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(t, data.qd[show, j], "--", color="tab:gray", label="θd (reference)")
        ax.plot(t, data.q[show, j], color="tab:blue", label="θ (measured)")
        ax.set_ylabel(f"{data.names[j]}, rad")
        ax.grid(True, alpha=0.3)
        twin = ax.twinx()
        twin.plot(t, data.u[show, j], color="tab:red", alpha=0.6, linewidth=0.9, label="u (commanded)")
        twin.set_ylabel("u, N·m", color="tab:red")
        for s in segs:
            ax.axvspan(s["t0"], s["tf"], color="tab:green", alpha=0.06)
        if j == 0:
            handles = ax.get_legend_handles_labels()
            extra = twin.get_legend_handles_labels()
            ax.legend(handles[0] + extra[0], handles[1] + extra[1], loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t, s (from the first joint_states stamp)")
    fig.suptitle(f"{Path(result['bag']).name}: joint positions and commanded torques")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------ CLI
def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROGRAM, formatter_class=argparse.RawDescriptionHelpFormatter,
                     description="Indices of every step in a rosbag2 bag (DESIGN §7).",
                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("bag", metavar="BAG", help="rosbag2 bag directory (MCAP or sqlite3)")
    parser.add_argument("--segment", default="auto", metavar="auto|T0:T1",
                        help="auto: one segment per step; T0:T1: that window, s from the first sample")
    parser.add_argument("--window", type=float, default=None, metavar="S",
                        help="auto segments last at most S s (e.g. 1.0 for seed 000's t in [0, 1])")
    parser.add_argument("--torque-limit", type=float, default=DEFAULT_TORQUE_LIMIT_NM, metavar="NM",
                        help="the controller's torque_limit, N·m, for the time at the limit (default 4.0)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON instead of the table")
    parser.add_argument("--plot", metavar="FILE.png", help="write the positions/torques plot")
    parser.add_argument("--expect", metavar="FILE.json", help="predicted indices to show beside the measured")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    try:
        if args.window is not None and not args.window > 0:
            raise AnalysisError("--window must be > 0 (seconds)")
        if not args.torque_limit > 0:
            raise AnalysisError("--torque-limit must be > 0 (N·m)")
        expected = load_expected(args.expect) if args.expect else None
        result = analyse(args.bag, args.segment, args.window, args.torque_limit, expected)
    except AnalysisError as exc:
        print(f"{PROGRAM}: error: {_one_line(exc)}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        return 130
    if args.plot:
        try:
            plot(result, args.plot)
        except (OSError, ValueError) as exc:
            print(f"{PROGRAM}: error: cannot write the plot {args.plot}: {_one_line(exc)}", file=sys.stderr)
            return 2
    print(json.dumps(_json_safe(result), indent=2) if args.json else format_table(result), flush=True)
    return 0 if result["segments"] else 1


if __name__ == "__main__":
    sys.exit(main())
