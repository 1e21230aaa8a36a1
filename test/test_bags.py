"""Recording and analysing rosbag2 bags (issue 9: `omx_recorder`, `omx_analyze`; DESIGN §3, §7).

The recorder runs as a process (``python -m omx_control.bags.recorder``) against a separate publisher process
(test/helpers/bag_publisher.py: a synthetic loop at 1 kHz whose published arrays are saved), or against the
lockstep driver + controller of test_controller_driver.py. Bags are checked with both readers: rosbags'
AnyReader and the ``mcap`` reader with CRC validation.
"""
import errno
import json
import os
import shutil
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from omx_control import metrics
from omx_control.bags import analyze
from omx_control.bags.writer import BagError, BagWriter, reindex, typestore

RECORDER = ("-m", "omx_control.bags.recorder")
ANALYZE = ("-m", "omx_control.bags.analyze")
PUBLISHER = "test/helpers/bag_publisher.py"
RATE = 1000
SECONDS = 10.0
STEP_AT = 2.0
STALL_S = 0.25            # s the recorder is stopped inside the lockstep step


# ------------------------------------------------------------------------------------------ helpers
def mcap_messages(bag: Path) -> dict:
    """{topic: [log_time ns]} read with the mcap reader, CRCs validated (raises on a bad file)."""
    from mcap.reader import make_reader
    out: dict = {}
    (file,) = bag.glob("*.mcap")
    with open(file, "rb") as stream:
        for _, channel, message in make_reader(stream, validate_crcs=True).iter_messages():
            out.setdefault(channel.topic, []).append(message.log_time)
    return out


def rosbags_stamps(bag: Path, topic: str) -> np.ndarray:
    """header.stamp (ns) of every message on ``topic``, read with rosbags' AnyReader."""
    from rosbags.highlevel import AnyReader
    stamps = []
    with AnyReader([bag], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    return np.array(stamps, dtype=np.int64)


def published_counts(text: str) -> dict:
    line = next(l for l in text.splitlines() if l.startswith("bag_publisher: published"))
    words = line.split()[2:8]
    return {f"/{words[i]}": int(words[i + 1]) for i in range(0, 6, 2)}


def expected_indices(arrays, t0, tf, torque_limit=4.0):
    """The DESIGN §7 figures computed directly on published arrays (t from the first stamp)."""
    t = (arrays["stamps_ns"] - arrays["stamps_ns"][0]) * 1e-9
    e, de = arrays["qd"] - arrays["q"], arrays["dqd"] - arrays["dq"]
    keep = (t >= t0) & (t <= tf)
    first, last = np.flatnonzero(keep)[[0, -1]]
    return (metrics.performance_indices(t, e, de=de, t0=t0, tf=tf),
            {**metrics.step_response(t, arrays["q"], arrays["qd"][last], q_initial=arrays["q"][first], t0=t0, tf=tf),
             **metrics.torque_usage(t, arrays["u"], torque_limit, t0=t0, tf=tf)})


def assert_matches(segment, indices, per_joint, rel=1e-9):
    for key in analyze.INDEX_KEYS:
        assert segment["indices"][key] == pytest.approx(float(indices[key]), rel=rel, abs=1e-12), key
    for j, name in enumerate(segment["joints"]):
        for key in analyze.JOINT_KEYS:
            want = float(per_joint[key][j])
            got = segment["joints"][name][key]
            assert (np.isnan(got) and np.isnan(want)) or got == pytest.approx(want, rel=rel, abs=1e-12), (name, key)


def write_sqlite3_bag(path: Path, arrays) -> None:
    """joint_states + reference from arrays, serialized with rosbags' typestore (as a foreign tool would)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = typestore()
    JointState = store.types["sensor_msgs/msg/JointState"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    names = ["joint1", "joint2", "joint3", "joint4"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {t: writer.add_connection(t, "sensor_msgs/msg/JointState", typestore=store)
                 for t in ("/joint_states", "/reference")}
        for k, stamp in enumerate(arrays["stamps_ns"]):
            header = Header(stamp=Time(sec=int(stamp // 1_000_000_000), nanosec=int(stamp % 1_000_000_000)),
                            frame_id="")
            for topic, fields in (("/joint_states", ("q", "dq", "effort")), ("/reference", ("qd", "dqd", "u"))):
                msg = JointState(header=header, name=names, position=arrays[fields[0]][k],
                                 velocity=arrays[fields[1]][k], effort=arrays[fields[2]][k])
                writer.write(conns[topic], int(stamp), store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def synthetic_arrays(seconds=3.0, step_at=1.0):
    sys.path.insert(0, str(REPO / "test"))
    from helpers.bag_publisher import signals
    keys = ("stamps_ns", "q", "dq", "effort", "qd", "dqd", "u")
    return dict(zip(keys, signals(RATE, seconds, step_at)))


def run(*args, timeout=60):
    import subprocess
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=timeout, cwd=REPO,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))


# ------------------------------------------------------------------------------------------ 1 kHz recording
@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Recorder + a 1 kHz publisher process for 10 s (reliable QoS), recorder stopped with SIGTERM."""
    from conftest import Proc
    work = tmp_path_factory.mktemp("recorded")
    bag = work / "bag"
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=os.pathsep.join([str(REPO), str(REPO / "test")]))
    recorder = Proc([sys.executable, *RECORDER, "-o", str(bag)], work, env, "recorder")
    publisher = Proc([sys.executable, PUBLISHER, "--out", str(work / "published.npz"), "--rate", str(RATE),
                      "--duration", str(SECONDS), "--step-at", str(STEP_AT)], work, env, "publisher")
    try:
        assert publisher.wait(90) == 0, publisher.stdout + publisher.stderr + recorder.stderr
    finally:
        code = recorder.stop(timeout=20, sig=signal.SIGTERM)
        publisher.stop()
    assert code == 0, recorder.stderr
    arrays = dict(np.load(work / "published.npz"))
    return {"bag": bag, "arrays": arrays, "counts": published_counts(publisher.stdout),
            "recorder": recorder, "publisher": publisher}


def test_recorder_keeps_every_message_of_a_1khz_publisher(recorded):
    """1 kHz for 10 s from a separate process (reliable QoS): after SIGTERM (exit 0) the bag's metadata.yaml and
    both readers (rosbags; mcap with CRC validation) hold exactly the 10,000 joint_states + 10,000 reference + 1
    goal messages the publisher counted, with the published stamps in order."""
    from rosbags.highlevel import AnyReader
    bag, counts = recorded["bag"], recorded["counts"]
    assert counts == {"/joint_states": 10000, "/reference": 10000, "/goal": 1}
    assert (bag / "metadata.yaml").exists()
    with AnyReader([bag], default_typestore=typestore()) as reader:
        in_bag = {c.topic: c.msgcount for c in reader.connections}
    assert in_bag == counts
    assert {t: len(v) for t, v in mcap_messages(bag).items()} == counts
    stamps = rosbags_stamps(bag, "/joint_states")
    assert np.array_equal(np.sort(stamps), recorded["arrays"]["stamps_ns"])
    with AnyReader([bag], default_typestore=typestore()) as reader:   # the publishers' QoS, as offered
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert qos["/joint_states"].reliability.name == "RELIABLE"   # (DDS discovery carries no depth: 0, as ros2 bag)
    assert qos["/goal"].durability.name == "TRANSIENT_LOCAL"
    print("recorder kept", in_bag, "of", counts, ";", recorded["publisher"].stdout.strip().splitlines()[-1])


def test_indices_from_the_bag_equal_those_of_the_published_arrays(recorded):
    """omx_analyze on the recorded bag finds the one step (at 2 s, labelled by its goal message) and its indices
    (IAE … J0) and per-joint figures equal metrics.* computed on the arrays the publisher sent, to 1e-9."""
    result = analyze.analyse(recorded["bag"])
    (segment,) = result["segments"]
    assert segment["t0"] == pytest.approx(STEP_AT, abs=1e-12)
    assert segment["tf"] == pytest.approx(SECONDS - 1.0 / RATE, abs=1e-12)
    assert segment["source"] == "goal"
    assert_matches(segment, *expected_indices(recorded["arrays"], segment["t0"], segment["tf"]))
    assert segment["indices"]["ISE"] > 0.01          # a real step, not zeros


def test_analyze_cli_table_json_plot_and_expect(recorded, tmp_path):
    """The CLI: aligned table (exit 0), --json equal to the library result, --plot writes a PNG,
    --expect puts a tuner JSON's ISE beside the measured one with its difference in %, --segment T0:T1."""
    expect = tmp_path / "tuned.json"
    expect.write_text(json.dumps({"indices": {"ISE": 0.1, "IAE": 0.2}}))
    png = tmp_path / "plot.png"
    out = run(*ANALYZE, str(recorded["bag"]), "--plot", str(png), "--expect", str(expect), "--window", "1.0")
    assert out.returncode == 0, out.stderr
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ise_row = next(l for l in out.stdout.splitlines() if l.strip().startswith("ISE "))
    measured = analyze.analyse(recorded["bag"], window=1.0)["segments"][0]["indices"]["ISE"]
    assert ise_row.split()[1:3] == [f"{measured:.6g}", "0.1"]
    assert float(ise_row.split()[3]) == pytest.approx(100 * (measured - 0.1) / 0.1, abs=0.01)
    out = run(*ANALYZE, str(recorded["bag"]), "--json", "--segment", "1.5:4.0")
    assert out.returncode == 0, out.stderr
    (segment,) = json.loads(out.stdout)["segments"]
    assert (segment["t0"], segment["tf"], segment["source"]) == (pytest.approx(1.5), pytest.approx(4.0), "manual")
    assert_matches(segment, *expected_indices(recorded["arrays"], 1.5, 4.0))


# ------------------------------------------------------------------------------------------ failures
def test_existing_output_directory_exits_2_and_is_left_alone(tmp_path):
    """-o DIR that exists → exit 2, one stderr line naming it; DIR's contents untouched (never overwritten)."""
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "keep.txt").write_text("mine")
    out = run(*RECORDER, "-o", str(bag))
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and str(bag) in out.stderr and "exists" in out.stderr
    assert sorted(p.name for p in bag.iterdir()) == ["keep.txt"]


def test_recorder_duration_exits_0_with_a_complete_bag_and_bad_arguments_exit_2(tmp_path):
    """--duration 1 with nobody publishing: exit 0 after 1-10 s, a complete (empty) bag both readers open;
    no -o, a bad --ros-args, a negative --duration: exit 2 with one stderr line and no bag left behind."""
    bag = tmp_path / "bag"
    started = time.monotonic()
    out = run(*RECORDER, "-o", str(bag), "--duration", "1")
    elapsed = time.monotonic() - started
    assert out.returncode == 0, out.stderr
    assert 1.0 <= elapsed < 10.0
    assert (bag / "metadata.yaml").exists() and mcap_messages(bag) == {}
    for args in ((), ("-o", str(tmp_path / "b2"), "--ros-args", "-p"), ("-o", str(tmp_path / "b3"), "--duration", "-1")):
        out = run(*RECORDER, *args)
        assert out.returncode == 2 and out.stderr.count("\n") == 1 and "omx_recorder: error:" in out.stderr, \
            (args, out.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]
    assert run(*RECORDER, "--help").returncode == 0


def test_write_error_raises_a_clear_message_and_written_chunks_stay_recoverable(tmp_path, monkeypatch):
    """A disk-full error while a chunk goes to disk: BagError names the file, the OS reason and the way to
    recover; the chunks written before it are recovered by reindex (1000 of them here)."""
    bag = BagWriter(tmp_path / "bag", chunk_period=3600.0)
    bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    data = bytes(write_probe_message())
    for k in range(1000):
        bag.write("/joint_states", data, 1_000_000 * k)
    bag.flush()
    for k in range(1000, 1500):
        bag.write("/joint_states", data, 1_000_000 * k)
    storage = bag._writer.storage

    def full(_data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(storage.bio, "write", full)
    with pytest.raises(BagError) as err:
        bag.flush()
    text = str(err.value)
    assert "bag.mcap" in text and "No space left on device" in text and "--reindex" in text
    with pytest.raises(BagError):
        bag.write("/joint_states", data, 0)
    with pytest.raises(BagError):
        bag.close()
    monkeypatch.undo()
    report = reindex(tmp_path / "bag")
    assert report.counts == {"/joint_states": 1000}
    assert {t: len(v) for t, v in mcap_messages(tmp_path / "bag").items()} == {"/joint_states": 1000}


def write_probe_message():
    store = typestore()
    msg = store.types["sensor_msgs/msg/JointState"](
        header=store.types["std_msgs/msg/Header"](stamp=store.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0),
                                                  frame_id=""),
        name=["joint1"], position=np.zeros(1), velocity=np.zeros(1), effort=np.zeros(1))
    return store.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def test_killed_recorder_bag_is_recovered_by_reindex_losing_under_1s(tmp_path):
    """SIGKILL the recorder 2.75 s into a 1 kHz stream: the bag has no metadata.yaml and omx_analyze says it is
    unreadable (exit 2); `--reindex` (exit 0) makes it complete for both readers, keeping a gap-free prefix of the
    published joint_states that ends less than 1 s before the kill."""
    from conftest import Proc
    bag = tmp_path / "bag"
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=os.pathsep.join([str(REPO), str(REPO / "test")]))
    recorder = Proc([sys.executable, *RECORDER, "-o", str(bag), "--topics", "joint_states", "reference"],
                    tmp_path, env, "recorder")
    publisher = Proc([sys.executable, PUBLISHER, "--out", str(tmp_path / "p.npz"), "--duration", "5",
                      "--step-at", "1"], tmp_path, env, "publisher")
    try:
        assert publisher.wait_for_output("bag_publisher: publishing", 60), publisher.stdout + publisher.stderr
        time.sleep(2.75)  # between two chunk closes (every 0.5 s): a typical loss
        killed_ns = time.time_ns()
        recorder.kill()
    finally:
        publisher.stop()
        recorder.stop()
    assert not (bag / "metadata.yaml").exists()
    out = run(*ANALYZE, str(bag))
    assert out.returncode == 2 and "unreadable or truncated" in out.stderr and "--reindex" in out.stderr, out.stderr
    out = run(*RECORDER, "--reindex", str(bag))
    assert out.returncode == 0, out.stderr
    assert (bag / "metadata.yaml").exists() and not (bag / ".reindex").exists()
    log_times = mcap_messages(bag)
    stamps = rosbags_stamps(bag, "/joint_states")
    published = synthetic_arrays(5.0, 1.0)["stamps_ns"]
    assert np.array_equal(stamps, published[:stamps.size])          # a prefix, no gaps
    lost_s = (killed_ns - max(log_times["/joint_states"])) * 1e-9
    print(f"reindex: kept {stamps.size} joint_states of ~2750 sent before the kill; last one {lost_s:.3f} s "
          f"before it; {out.stdout.strip()}")
    assert 0.0 <= lost_s < 1.0
    assert stamps.size >= 1500
    assert len(log_times["/reference"]) >= 1500


def test_reindex_keeps_every_complete_chunk_of_a_torn_file(tmp_path):
    """A file cut inside its last chunk (a recorder killed while writing it), metadata.yaml gone: reindex keeps
    the 3 complete chunks (3 × 500 messages, a gap-free prefix), reports the dropped bytes; both readers open it."""
    path = tmp_path / "bag"
    bag = BagWriter(path, chunk_period=3600.0)
    bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    data = bytes(write_probe_message())
    for k in range(2000):
        bag.write("/joint_states", data, 1_000_000 * k)
        if k % 500 == 499 and k < 1999:
            bag.flush()
    file = path / "bag.mcap"
    size_before_last = file.stat().st_size
    bag.close()
    (path / "metadata.yaml").unlink()
    file.write_bytes(file.read_bytes()[: size_before_last + 5000])    # into the 4th chunk
    report = reindex(path)
    assert report.counts == {"/joint_states": 1500} and report.dropped_bytes > 0
    log_times = mcap_messages(path)["/joint_states"]
    assert log_times == [1_000_000 * k for k in range(1500)]
    from rosbags.highlevel import AnyReader
    with AnyReader([path], default_typestore=typestore()) as reader:
        assert reader.message_count == 1500


def test_bag_without_the_needed_topics_exits_2_naming_them(tmp_path):
    """A bag with joint_states but no reference: exit 2, the message names /reference and what the bag has."""
    bag = BagWriter(tmp_path / "bag")
    bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    bag.write("/joint_states", bytes(write_probe_message()), 1)
    bag.close()
    out = run(*ANALYZE, str(tmp_path / "bag"))
    assert out.returncode == 2
    assert "/reference" in out.stderr and "has: /joint_states" in out.stderr and out.stderr.count("\n") == 1


def test_truncated_bag_exits_2_saying_so(tmp_path):
    """A complete MCAP bag cut in half (metadata.yaml kept): exit 2 with 'unreadable or truncated', one line."""
    arrays = synthetic_arrays(1.0, 0.5)
    path = tmp_path / "bag"
    bag = BagWriter(path)
    bag.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    data = bytes(write_probe_message())
    for k in range(arrays["stamps_ns"].size):
        bag.write("/joint_states", data, int(arrays["stamps_ns"][k]))
    bag.close()
    file = path / "bag.mcap"
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    out = run(*ANALYZE, str(path))
    assert out.returncode == 2 and "unreadable or truncated" in out.stderr and out.stderr.count("\n") == 1


def test_sqlite3_bag_written_with_rosbags_analyses(tmp_path):
    """A bag from another tool (rosbags' sqlite3 storage, e.g. `ros2 bag record -s sqlite3`) analyses: one step at
    1 s, indices equal metrics.* on the written arrays to 1e-9."""
    arrays = synthetic_arrays(3.0, 1.0)
    write_sqlite3_bag(tmp_path / "bag", arrays)
    assert (tmp_path / "bag" / "bag.db3").exists()
    (segment,) = analyze.analyse(tmp_path / "bag")["segments"]
    assert segment["t0"] == pytest.approx(1.0, abs=1e-12) and segment["source"] == "reference"
    assert_matches(segment, *expected_indices(arrays, segment["t0"], segment["tf"]))


# ------------------------------------------------------------------------------------------ the real loop
def test_lockstep_pi4_step_recorded_and_analysed_matches_the_probe(tmp_path):
    """Driver (lockstep 4 kHz) + controller with seed 000's ISE gains, recorder on joint_states/reference/goal,
    the π/4 step: omx_analyze finds the step (from the goal message), its ISE over [t0, t0 + 1 s] equals
    metrics.performance_indices on the probe's arrays (rel 1e-6) and Table IV's ISE row 0.1280 within 10 %,
    and the bag holds every joint_states sample the probe saw between t0 and tf, and every sample of the window on
    both topics although the recorder was stopped (SIGSTOP) for STALL_S inside it."""
    from conftest import Proc
    from test_controller_driver import GAINS, RATE as LOOP_RATE, STEP, Loop
    from omx_control.ros.runtime import stamp_to_ns
    loop = Loop(tmp_path / "loop", ("--params-file", GAINS / "paper_ise.yaml"))
    bag = tmp_path / "bag"
    try:
        env = dict(loop.env, PYTHONUNBUFFERED="1", PYTHONPATH=str(REPO))
        recorder = Proc([sys.executable, *RECORDER, "-o", str(bag), "--topics", "joint_states", "reference", "goal"],
                        tmp_path, env, "recorder")
        # subscribed is not matched: the step must come after the recorder's first states and references
        for topic in ("joint_states", "reference"):
            assert recorder.wait_for_output(f"receiving /{topic}", 60), recorder.stderr
        # and the goal must reach the recorder when it is sent (the step is labelled by the goal's bag time): a
        # reader matched later gets the latched goal late (seen in CI: labelled "reference")
        assert loop.probe.wait_for_subscribers(loop.goal_pub, count=2, timeout=60), "recorder never matched goal"
        loop.goal(STEP)
        loop.run_for(0.1)
        # a recorder stalled inside the window (GC, a chunk write, a busy host: CI lost 140 references once) must
        # lose nothing: the writers keep runtime.SAMPLE_HISTORY_S of samples (a 100-deep reference writer lost
        # 301 of them to a 0.5 s stop here), and the 0.25 s stop is a few hundred lockstep samples on this host
        recorder.send_signal(signal.SIGSTOP)
        time.sleep(STALL_S)
        recorder.send_signal(signal.SIGCONT)
        loop.run_for(1.2)
        assert recorder.stop(timeout=20) == 0, recorder.stderr
    finally:
        assert loop.close() == [0, 0]
    result = analyze.analyse(bag, window=1.0)
    steps = [s for s in result["segments"] if s["source"] == "goal"]
    assert len(steps) == 1, (result["segments"], result["topics"], result["samples"], recorder.stdout, recorder.stderr)
    segment = steps[0]
    assert segment["goal"] == pytest.approx(list(STEP), abs=1e-12)
    assert segment["tf"] - segment["t0"] == pytest.approx(1.0, abs=1.0 / LOOP_RATE)
    base = result["stamp_base_ns"]
    by_stamp = {stamp_to_ns(m.header.stamp): m for m in list(loop.states)}       # the probe's samples
    ns = np.array(sorted(by_stamp), dtype=np.int64)
    q = np.array([by_stamp[k].position for k in ns])
    dq = np.array([by_stamp[k].velocity for k in ns])
    t = (ns - base) * 1e-9
    window = (t >= segment["t0"]) & (t <= segment["tf"])
    print("lockstep step from the bag:", {k: round(v, 5) for k, v in segment["indices"].items()},
          f"probe {np.count_nonzero(window)} samples, bag {segment['samples']}")
    assert segment["indices"]["ISE"] == pytest.approx(0.1280, rel=0.10)
    assert segment["samples"] == pytest.approx(LOOP_RATE * 1.0 + 1, abs=1)
    assert segment["samples"] >= np.count_nonzero(window)
    # the probe (a light observer) can drop samples on a busy machine; the recorder must not: compare when whole
    if np.count_nonzero(window) == segment["samples"]:
        want = metrics.performance_indices(t, STEP - q, de=-dq, t0=segment["t0"], tf=segment["tf"])
        for key in ("IAE", "ISE", "ITAE", "ITSE", "J0"):
            assert segment["indices"][key] == pytest.approx(float(want[key]), rel=1e-9), key


# ------------------------------------------------------------------------------------------ the bulk decoder
def test_bulk_joint_state_decoder_equals_rosbags_message_by_message():
    """analyze.decode_joint_states (numpy views over messages of one layout, issue 9's soak: a 10-minute 1 kHz bag
    in seconds) gives, row for row, what rosbags' deserializer reads from the same bytes: stamps exactly, values
    bit for bit, the last message of a duplicate stamp, names reordered by name, NaN where a field does not fit.
    The mix: 200 messages of one layout, one with other padding bytes, one in another joint order, one with a
    gripper joint (another length), one with an empty velocity, one big-endian CDR (rosbags' path), one without
    joint4, and a stamp sent twice."""
    from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Time as Time
    from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__JointState as JointState
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as Header
    store = typestore()
    names = ["joint1", "joint2", "joint3", "joint4"]
    rng = np.random.default_rng(7)

    def message(k, order=names, velocity=True, extra=()):
        values = {n: rng.normal(size=3) for n in [*order, *extra]}
        keys = [*order, *extra]
        pick = lambda i: np.array([values[n][i] for n in keys])     # noqa: E731
        msg = JointState(header=Header(stamp=Time(sec=1_700_000_000 + k // 1000, nanosec=(k % 1000) * 1_000_000),
                                       frame_id=""), name=keys, position=pick(0),
                         velocity=pick(1) if velocity else np.empty(0), effort=pick(2))
        return msg, {n: values[n] for n in names if n in values}

    raws, truth = [], {}
    for k in range(200):
        msg, values = message(k)
        raws.append((k, bytes(store.serialize_cdr(msg, JointState.__msgtype__))))
        truth[k] = values
    data = bytearray(raws[6][1])
    pad = data.index(b"joint4") + len("joint4") + 1             # the NUL; the padding follows, up to the count
    data[pad] = 0xAB
    raws[6] = (6, bytes(data))
    for k, kwargs in ((200, {"order": ["joint3", "joint1", "joint4", "joint2"]}),
                      (201, {"extra": ("gripper_left_joint",)}), (202, {"velocity": False})):
        msg, values = message(k, **kwargs)
        raws.append((k, bytes(store.serialize_cdr(msg, JointState.__msgtype__))))
        truth[k] = values if kwargs.get("velocity", True) else {n: v.copy() for n, v in values.items()}
        if not kwargs.get("velocity", True):
            for n in names:
                truth[k][n][1] = np.nan
    msg, values = message(203)
    raws.append((203, bytes(store.serialize_cdr(msg, JointState.__msgtype__, little_endian=False))))
    truth[203] = values
    msg, _ = message(204, order=names[:3], extra=("gripper_left_joint",))   # joint4 missing: no field fits
    raws.append((204, bytes(store.serialize_cdr(msg, JointState.__msgtype__))))
    truth[204] = {n: np.full(3, np.nan) for n in names}
    msg, values = message(10)                                    # stamp of message 10 again: this one wins
    raws.append((205, bytes(store.serialize_cdr(msg, JointState.__msgtype__))))
    truth[10] = values

    cols = analyze.decode_joint_states(raws, lambda raw: store.deserialize_cdr(raw, JointState.__msgtype__))
    assert cols.names == names and len(cols) == 205
    k = (cols.stamp - 1_700_000_000 * 1_000_000_000) // 1_000_000
    assert np.array_equal(k, np.arange(205))
    assert cols.log[10] == 205 and cols.log[6] == 6
    for row, key in enumerate(k):
        want = np.array([truth[int(key)][n] for n in names])        # (4 joints, 3 fields)
        got = np.stack([cols.position[row], cols.velocity[row], cols.effort[row]], axis=1)
        assert np.array_equal(got, want, equal_nan=True), key


def _rechunk(source: Path, target: Path, compression: str) -> None:
    """A copy of a bag whose MCAP chunks are compressed (as `ros2 bag record --storage-preset-profile zstd_fast`
    writes them), by the mcap package's writer; metadata.yaml kept."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer
    target.mkdir()
    shutil.copy(source / "metadata.yaml", target / "metadata.yaml")
    (mcap_file,) = source.glob("*.mcap")
    with open(mcap_file, "rb") as src, open(target / mcap_file.name, "wb") as dst:
        writer = Writer(dst, compression=getattr(CompressionType, compression.upper()), chunk_size=64 * 1024)
        writer.start(profile="ros2", library="omx_control test")
        schemas, channels = {}, {}
        for schema, channel, message in make_reader(src).iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas[schema.id], channel.metadata)
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time,
                               message.sequence)
        writer.finish()


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_fast_mcap_reader_gives_the_rosbags_readers_analysis(tmp_path, monkeypatch, compression):
    """omx_analyze's one-pass MCAP reader (bags/mcap_scan.py: compiled record scan, the messages left in the file's
    buffer) gives exactly the analysis of rosbags' reader on the same bag — a recorder-style bag (uncompressed
    chunks) and copies with zstd and lz4 chunks — and really runs on them (not the fallback)."""
    from omx_control.bags import mcap_scan
    arrays = synthetic_arrays(3.0, 1.0)
    bag = tmp_path / "bag"
    writer = BagWriter(bag)
    for topic in ("/joint_states", "/reference", "/goal_current"):
        writer.add_topic(topic, "sensor_msgs/msg/JointState")
    from omx_control.ros.wire import JointStateWire
    wire = JointStateWire(["joint1", "joint2", "joint3", "joint4"])
    for k, stamp in enumerate(arrays["stamps_ns"]):
        sec, nanosec = divmod(int(stamp), 1_000_000_000)
        writer.write("/joint_states", wire.encode(sec, nanosec, arrays["q"][k], arrays["dq"][k], arrays["effort"][k]),
                     int(stamp) + 100_000)
        writer.write("/goal_current", wire.encode(sec, nanosec, arrays["u"][k], arrays["u"][k], arrays["u"][k]),
                     int(stamp) + 200_000)
        writer.write("/reference", wire.encode(sec, nanosec, arrays["qd"][k], arrays["dqd"][k], arrays["u"][k]),
                     int(stamp) + 300_000)
    writer.close()
    if compression != "none":
        _rechunk(bag, tmp_path / compression, compression)
        bag = tmp_path / compression
    fast = mcap_scan.read_topics(bag, ["/joint_states", "/reference"])
    assert fast is not None and len(fast["/joint_states"]) == len(fast["/reference"]) == arrays["stamps_ns"].size
    assert np.array_equal(np.sort(fast["/reference"].log), arrays["stamps_ns"] + 300_000)
    got = analyze.analyse(bag)
    monkeypatch.setattr(mcap_scan, "read_topics", lambda *args: None)
    want = analyze.analyse(bag)
    assert json.dumps(got, sort_keys=True, default=str) == json.dumps(want, sort_keys=True, default=str)
    assert len(got["segments"]) == 1
    assert_matches(got["segments"][0], *expected_indices(arrays, got["segments"][0]["t0"], got["segments"][0]["tf"]))
