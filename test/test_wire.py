"""JointState CDR codec (omx_control.ros.wire) against rclpy.serialization, the reference for the bytes
rmw_fastrtps_cpp sends (XCDR1 little endian): what the nodes publish must read back as the same message
with rclpy, and every JointState rclpy writes must decode to the same values."""
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from omx_control.ros.wire import FIELDS, JointStateWire, WireError, parse

NAMES = ["joint1", "joint2", "joint3", "joint4"]
RNG = np.random.default_rng(3)


def message(names, stamp=(1_765_000_000, 987_654_321), frame_id="", **fields):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame_id
    msg.name = list(names)
    for key, value in fields.items():
        setattr(msg, key, [float(v) for v in value])
    return msg


@pytest.mark.parametrize("fields", [FIELDS, ("effort",), ("position",), ("position", "velocity")])
@pytest.mark.parametrize("names", [NAMES, ["a", "bb", "ccc", "dddd", "eeeee"], ["shoulder_pan_joint"]])
def test_encode_reads_back_with_rclpy_exactly(names, fields):
    wire = JointStateWire(names, fields)
    assert wire.verify() is None
    values = [RNG.standard_normal(len(names)) for _ in wire.fields]
    msg = deserialize_message(wire.encode(12, 345_678_901, *values), JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (12, 345_678_901, "")
    assert list(msg.name) == names
    for field in FIELDS:
        expected = values[wire.fields.index(field)] if field in wire.fields else []
        assert np.array_equal(np.asarray(getattr(msg, field), dtype=float), expected), field   # bit-exact


def test_decode_of_the_expected_layout_uses_fixed_offsets_and_matches_rclpy():
    wire = JointStateWire(NAMES)
    q, dq, tau = (RNG.standard_normal(4) for _ in range(3))
    sample = wire.decode(serialize_message(message(NAMES, position=q, velocity=dq, effort=tau)))
    assert sample.name is wire.names                      # the fast path hands back the expected list itself
    assert sample.stamp_ns == 1_765_000_000_987_654_321 and sample.frame_id == ""
    assert np.array_equal(sample.position, q) and np.array_equal(sample.velocity, dq)
    assert np.array_equal(sample.effort, tau)


@pytest.mark.parametrize("case", ["reordered", "frame_id", "fewer fields", "other names", "empty"])
def test_decode_of_any_other_joint_state_parses_it_in_full(case):
    names, kw = NAMES, dict(position=[0.1, 0.2, 0.3, 0.4], velocity=[1, 2, 3, 4], effort=[5, 6, 7, 8])
    frame_id = ""
    if case == "reordered":
        names = NAMES[::-1]
    elif case == "frame_id":
        frame_id = "base_link"
    elif case == "fewer fields":
        kw = dict(position=[0.1, 0.2, 0.3, 0.4])
    elif case == "other names":
        names = ["j1", "j2", "j3", "j4"]
    else:
        names, kw = [], {}
    data = serialize_message(message(names, frame_id=frame_id, **kw))
    sample = JointStateWire(NAMES).decode(data)
    assert sample.name == names and sample.frame_id == frame_id
    for field in FIELDS:
        assert np.array_equal(getattr(sample, field), np.asarray(kw.get(field, []), dtype=float)), field
    full = parse(data)
    assert full[:4] == sample[:4] and all(np.array_equal(a, b) for a, b in zip(full[4:], sample[4:]))


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x00\x00", b"\x00\x00\x00\x00" + bytes(40),
                                  b"\x00\x01\x00\x00" + b"\xff" * 40])
def test_bytes_that_are_no_joint_state_raise_wire_error(data):
    with pytest.raises(WireError):
        JointStateWire(NAMES).decode(data)


def test_encode_refuses_a_value_count_other_than_the_joint_count():
    wire = JointStateWire(NAMES, ("effort",))
    with pytest.raises(ValueError, match="3 values for 4 joints"):
        wire.encode(0, 0, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="fields"):
        JointStateWire(NAMES, ("torque",))


def test_without_a_verified_codec_the_nodes_fall_back_to_ordinary_messages(probe, monkeypatch):
    """runtime.JointStatePublisher / subscribe_joint_states when the codec failed its start-up check (e.g. an
    rmw with another data representation): JointState messages with the same content, same callback API."""
    from omx_control.ros import runtime
    names = ["fa", "fb"]
    monkeypatch.setitem(runtime._WIRE_CHECKS, (tuple(names), ("effort",)), "forced failure")
    monkeypatch.setitem(runtime._WIRE_CHECKS, (tuple(names), FIELDS), "forced failure")
    pub = runtime.JointStatePublisher(probe.node, "wire_fallback", names, ("effort",), runtime.COMMAND_QOS)
    assert pub.wire is None
    msg = pub.serialize(3, 4, np.array([1.5, -2.5]))
    assert isinstance(msg, JointState) and list(msg.name) == names and list(msg.effort) == [1.5, -2.5]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 4)
    got = []
    sub = runtime.subscribe_joint_states(probe.node, "wire_fallback", got.append, runtime.COMMAND_QOS, names)
    assert sub.wire is None and sub.subscription.raw        # bytes, read by rclpy's reader
    assert probe.wait_for_subscribers(pub.publisher, timeout=10.0)
    pub.publish(3, 4, np.array([1.5, -2.5]))
    assert probe.wait_until(lambda: got, 5.0)
    assert got[0].name == names and got[0].stamp_ns == 3_000_000_004 and np.array_equal(got[0].effort, [1.5, -2.5])
    assert got[0].position.size == 0


# ------------------------------------------------------------------------- bad input costs nothing (issue 11)
def _oversized_cases():
    many = message([f"j{i}" for i in range(1000)], position=np.zeros(1000))
    long_name = message(["x" * 5000] + NAMES[1:], position=np.zeros(4))
    long_frame = message(NAMES, frame_id="f" * 5000, position=np.zeros(4))
    huge_count = bytearray(serialize_message(message(NAMES, position=np.zeros(4))))
    huge_count[20:24] = (2**31 - 1).to_bytes(4, "little")                 # the names count
    return {"1000 joints": serialize_message(many), "5000-character name": serialize_message(long_name),
            "5000-character frame_id": serialize_message(long_frame), "huge names count": bytes(huge_count),
            "65 joints": serialize_message(message([f"j{i}" for i in range(65)], position=np.zeros(65)))}


@pytest.mark.parametrize("case", sorted(_oversized_cases()))
def test_messages_beyond_the_wire_limits_are_refused_before_they_are_parsed(case):
    """Issue 11: more than MAX_JOINTS (64) joints, a name or frame_id over MAX_NAME_BYTES (256), or a sequence
    count past the limit: WireError naming the limit, at a cost that does not grow with the message (the
    parse stops at the first count or length beyond the limits)."""
    import time as _time
    from omx_control.ros.wire import MAX_MESSAGE_BYTES
    data = _oversized_cases()[case]
    with pytest.raises(WireError, match="at most"):
        JointStateWire(NAMES).decode(data)
    start = _time.perf_counter()
    for _ in range(200):
        with pytest.raises(WireError):
            parse(data)
    assert (_time.perf_counter() - start) / 200 < 2e-4          # generous: ~5-20 µs here, also for 1000 joints
    assert MAX_MESSAGE_BYTES < 20_000


def test_a_64_joint_message_with_256_byte_names_is_still_read():
    names = [f"{i:03d}" + "n" * 253 for i in range(64)]
    data = serialize_message(message(names, position=np.arange(64.0), velocity=np.ones(64), effort=np.zeros(64)))
    from omx_control.ros.wire import MAX_MESSAGE_BYTES
    assert len(data) <= MAX_MESSAGE_BYTES
    sample = parse(data)
    assert sample.name == names and np.array_equal(sample.position, np.arange(64.0))


class _FakeHandle:
    """Stands in for an rclpy subscription handle: take_message pops the queued bytes."""

    def __init__(self, queue):
        self.queue = list(queue)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def take_message(self, _type, _raw):
        return (self.queue.pop(0), None) if self.queue else None


def _subscription(callback, newest_only, queue, fast=None):
    from types import SimpleNamespace

    from omx_control.ros import runtime
    sub = object.__new__(runtime.JointStateSubscription)
    sub.wire, sub.callback, sub.newest_only, sub.skipped, sub.taken = JointStateWire(NAMES), callback, newest_only, 0, 0
    sub.fast = fast
    sub.subscription = SimpleNamespace(handle=_FakeHandle(queue))
    return sub


def _state_bytes(k):
    return JointStateWire(NAMES).encode(k, 0, np.full(4, float(k)), np.zeros(4), np.zeros(4))


def test_newest_only_delivers_the_newest_waiting_state_and_counts_the_skipped():
    """Issue 11: of five states waiting, only the newest is answered; four are counted as skipped."""
    got = []
    sub = _subscription(lambda s: got.append(s.sec) or True, True, [_state_bytes(k) for k in (2, 3, 4, 5)])
    sub._on_bytes(_state_bytes(1))
    assert got == [5] and sub.skipped == 4 and sub.taken == 5


def test_newest_only_falls_back_to_an_older_state_when_the_newer_ones_are_bad_input():
    """Bad input waiting after a valid state does not cost that state its answer: the callback returns False
    for each bad one and the next older one is offered."""
    got = []

    def callback(sample):
        got.append(sample.sec if sample.name is not None else "bad")
        return sample.name is not None
    sub = _subscription(callback, True, [_state_bytes(3), b"\x00\x01\x00\x00" + b"\xff" * 40, b""])
    sub._on_bytes(_state_bytes(2))
    assert got == ["bad", "bad", 3] and sub.skipped == 1


def test_in_order_mode_delivers_every_waiting_message():
    got = []
    sub = _subscription(lambda s: got.append(s.sec), False, [_state_bytes(k) for k in (2, 3)])
    sub._on_bytes(_state_bytes(1))
    assert got == [1, 2, 3] and sub.skipped == 0


def test_a_fast_reader_answers_first_and_hands_what_it_returns_none_for_to_the_general_path():
    """subscribe_joint_states(fast=...): its True / False counts as the callback's (newest first, a False one
    passes to the next older state); None hands that message to read + callback."""
    got = []
    wire = JointStateWire(NAMES)

    def fast(data):
        sec = wire.decode(data).sec
        if sec == 5:
            return None                          # e.g. not the driver's layout: the general path's
        got.append(("fast", sec))
        return sec != 4                          # 4: bad input
    sub = _subscription(lambda s: got.append(("general", s.sec)) or s.sec != 5, True,
                        [_state_bytes(k) for k in (2, 3, 4, 5)], fast)
    sub._on_bytes(_state_bytes(1))
    assert got == [("general", 5), ("fast", 4), ("fast", 3)] and sub.skipped == 2


@pytest.mark.parametrize("tail", [0, 1, 3])
def test_read_into_reads_the_fixed_layout_as_decode_does_within_the_limits(tail):
    """JointStateWire.read_into (the controller's compiled state reader): a message of the layout (padded by up to
    3 bytes at the end, as a writer may) gives decode's values and stamp, negative seconds too; a value beyond its
    field's limit, NaN or inf gives False and writes nothing; a negative limit leaves the field unchecked; any other
    layout gives False."""
    wire = JointStateWire(NAMES)
    p, v, e = RNG.standard_normal((3, 4))
    limits = np.array([10.0, 10.0, -1.0])
    out, stamp = np.zeros((3, 4)), np.zeros(2, dtype=np.int64)
    for sec, nanosec in ((1_765_000_000, 123_456_789), (-5, 999_999_999)):
        data = wire.encode(sec, nanosec, p, v, e) + bytes(tail)
        assert wire.read_into(data, limits, out, stamp)
        sample = wire.decode(data)
        assert np.array_equal(out, np.stack([sample.position, sample.velocity, sample.effort]))
        assert stamp.tolist() == [sample.sec, sample.nanosec] == [sec, nanosec]
    out[:] = 7.0
    for bad in (np.nan, np.inf, -np.inf, 10.5):
        for field in range(2):
            values = [p.copy(), v.copy(), e]
            values[field][2] = bad
            assert not wire.read_into(wire.encode(1, 2, *values) + bytes(tail), limits, out, stamp)
    assert (out == 7.0).all()
    assert wire.read_into(wire.encode(1, 2, p, v, np.array([np.nan, 1e300, 0, 0])), limits, out, stamp)
    assert np.isnan(out[2, 0]) and out[2, 1] == 1e300
    data = wire.encode(1, 2, p, v, e)
    for other in (data + bytes(4), data[:-1], JointStateWire(NAMES[::-1]).encode(1, 2, p, v, e),
                  JointStateWire(NAMES, ("position", "velocity")).encode(1, 2, p, v), bytearray(data)):
        assert not wire.read_into(other, limits, out, stamp)


# ----------------------------------------------------------------------------------- std_msgs/Float64MultiArray
@pytest.mark.parametrize("n", [1, 4, 5])
def test_float64_array_encode_reads_back_with_rclpy_exactly(n):
    """Issue 13: the controller's forward_effort command is the bytes rclpy.serialization writes for the same
    Float64MultiArray (empty layout, data_offset 0, the values bit-exact)."""
    from std_msgs.msg import Float64MultiArray
    from omx_control.ros.wire import Float64ArrayWire
    wire = Float64ArrayWire(n)
    assert wire.verify() is None
    values = RNG.standard_normal(n)
    ours, theirs = wire.encode(values), serialize_message(Float64MultiArray(data=values.tolist()))
    assert len(ours) == len(theirs) == 20 + 8 * n
    assert ours[:16] == theirs[:16] and ours[20:] == theirs[20:]      # bytes 16-19: padding, never compared
    msg = deserialize_message(ours, Float64MultiArray)
    assert list(msg.layout.dim) == [] and msg.layout.data_offset == 0
    assert np.array_equal(np.asarray(msg.data), values)


@pytest.mark.parametrize("case", ["plain", "dimensions", "other count", "empty"])
def test_float64_array_decode_of_any_message_matches_rclpy(case):
    """Whatever layout a publisher sets (ros2 topic pub, another controller), decode reads the same data as
    rclpy: the fixed-offset path for the layout we send, a full parse for dimensions with labels or another count."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from omx_control.ros.wire import Float64ArrayWire
    values = {"plain": [0.1, -0.2, 0.3, 4.0], "dimensions": [1.0, 2.0, 3.0, 4.0], "other count": [1.0] * 5,
              "empty": []}[case]
    msg = Float64MultiArray(data=values)
    if case == "dimensions":
        msg.layout.dim = [MultiArrayDimension(label="joints", size=4, stride=4),
                          MultiArrayDimension(label="x", size=1, stride=1)]
        msg.layout.data_offset = 2
    decoded = Float64ArrayWire(4).decode(serialize_message(msg))
    assert np.array_equal(decoded, np.asarray(deserialize_message(serialize_message(msg), Float64MultiArray).data))
    assert not decoded.flags.writeable


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x09",
                                  b"\x00\x01\x00\x00" + (1000).to_bytes(4, "little") + bytes(8),
                                  b"\x00\x01\x00\x00" + bytes(8) + (4).to_bytes(4, "little") + bytes(8)],
                         ids=["empty", "header only", "truncated count", "1000 dimensions", "values past the end"])
def test_float64_array_bytes_that_are_none_raise_wire_error(data):
    """Bytes that are no Float64MultiArray, or one beyond the limits, are refused (WireError), not misread."""
    from omx_control.ros.wire import Float64ArrayWire
    with pytest.raises(WireError):
        Float64ArrayWire(4).decode(data)


def test_float64_array_beyond_the_value_limit_is_refused_before_it_is_read():
    from std_msgs.msg import Float64MultiArray
    from omx_control.ros.wire import MAX_JOINTS, Float64ArrayWire
    with pytest.raises(WireError, match="values: at most"):
        Float64ArrayWire(4).decode(serialize_message(Float64MultiArray(data=[0.0] * (MAX_JOINTS + 1))))


def test_float64_array_reader_reads_any_representation_and_names_what_it_refuses():
    """runtime.Float64ArrayReader (the ros2_control stand-in driver's command reader, issue 13): our codec for the
    little-endian bytes a controller sends, rclpy's reader for big-endian CDR (same values), and a reason, not an
    exception, for bytes nothing reads or beyond the limits (MAX_JOINTS values)."""
    import struct
    from std_msgs.msg import Float64MultiArray
    from omx_control.ros.runtime import Float64ArrayReader
    from omx_control.ros.wire import MAX_JOINTS
    reader = Float64ArrayReader(4)
    assert reader.wire is not None                      # the codec passed its check against rclpy here
    values = [0.5, -1.0, 2.0, 3.25]
    got, reason = reader.read(serialize_message(Float64MultiArray(data=values)))
    assert reason is None and got.tolist() == values
    big_endian = b"\x00\x00\x00\x00" + struct.pack(">III", 0, 0, 4) + bytes(4) + struct.pack(">4d", *values)
    got, reason = reader.read(big_endian)
    assert reason is None and got.tolist() == values
    for data, expected in ((b"\x00\x01\x00\x00", "not a serialized Float64MultiArray"),
                           (bytes(range(7, 40)), "33 bytes starting 0708090a: not a serialized Float64MultiArray"),
                           (serialize_message(Float64MultiArray(data=[0.0] * (MAX_JOINTS + 1))), "values: at most")):
        got, reason = reader.read(data)
        assert got is None and expected in reason, (data[:8], reason)


def test_float64_array_publisher_sends_the_bytes_the_reader_reads_back():
    """runtime.Float64ArrayPublisher.serialize (the controller's forward_effort command, issue 13) -> the same
    values through rclpy and through Float64ArrayReader, bit-exact."""
    import rclpy
    from std_msgs.msg import Float64MultiArray
    from omx_control.ros import runtime
    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("float64_array_publisher_test")
        pub = runtime.Float64ArrayPublisher(node, "commands", 4, runtime.COMMAND_QOS)
        u = RNG.standard_normal(4)
        data = pub.serialize(u)
        assert isinstance(data, bytes) and pub.topic_name == "/commands"
        assert np.array_equal(np.asarray(deserialize_message(data, Float64MultiArray).data), u)
        got, reason = runtime.Float64ArrayReader(4).read(data)
        assert reason is None and np.array_equal(got, u)
        node.destroy_node()
    finally:
        rclpy.shutdown()
