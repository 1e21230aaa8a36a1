"""sensor_msgs/JointState on the wire: the serialized (CDR) form, read and written without rclpy's message
conversion, for the 1-4 kHz paths (joint_states, goal_current / goal_effort, reference); and
std_msgs/Float64MultiArray, the command of ros2_controllers' forward_command_controller (issue 13:
`Float64ArrayWire`).

Why: rclpy turns every received message into a Python object (~9 µs for a 4-joint JointState here) and every
published one back into C (~4 µs, plus ~4-7 µs to build it), and in the loop a process that slept between
samples runs that code 3-5x slower than in a hot benchmark (caches and predictors are cold after each wake-up).
A subscription with ``raw=True`` hands over the serialized bytes, and ``Publisher.publish(bytes)`` sends bytes
as they are, so `JointStateWire` reads and writes the CDR itself: ~1 µs per message, on the same topics, with
the same bytes as rclpy would send (other nodes see ordinary JointState messages).

The format (OMG XCDR version 1, little endian, as rmw_fastrtps_cpp writes it): a 4-byte encapsulation header
``00 01 00 00``, then, aligned relative to the byte after it: header.stamp.sec (int32), .nanosec (uint32),
header.frame_id (uint32 length incl. NUL, bytes, NUL), name (uint32 count, then per name a uint32 length,
bytes, NUL, each length 4-aligned), position, velocity, effort (uint32 count, then the float64 values 8-aligned).
Padding bytes are not specified (rmw leaves them as they were): never compared.

Bad input costs next to nothing (issue 11): a message larger than `MAX_MESSAGE_BYTES`, with more than
`MAX_JOINTS` names or values per field, or a name / frame_id longer than `MAX_NAME_BYTES` is refused before it is
parsed further (`WireError`), so no work grows with a bad message's size.

std_msgs/Float64MultiArray: layout.dim (uint32 count, then per dimension label (string), size, stride (uint32)),
layout.data_offset (uint32), data (uint32 count, then the float64 values 8-aligned). A command has no dimensions:
20 bytes of header and counts, then 8 per value.

`verify()` checks the codec against rclpy.serialization once (the nodes call it at start-up and fall back to
ordinary messages if it fails, e.g. under an rmw with another data representation).
"""
from __future__ import annotations

import struct
import sys
from typing import NamedTuple, Optional, Sequence

import numba as nb
import numpy as np

__all__ = ["FIELDS", "Float64ArrayWire", "header_sequence_count", "known_representation", "MAX_JOINTS", "MAX_MESSAGE_BYTES", "MAX_NAME_BYTES", "JointStateWire", "OtherRepresentation",
           "WireError", "Sample", "parse"]

FIELDS = ("position", "velocity", "effort")
ENCAPSULATION = b"\x00\x01\x00\x00"          # CDR_LE (PLAIN_CDR, little endian), options 0
_ORIGIN = len(ENCAPSULATION)                  # alignment is relative to the byte after the header
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_EMPTY = np.empty(0)
_EMPTY.flags.writeable = False
_TAIL = (0, 1, 2, 3)                          # a writer may pad the end of a message to 4 bytes
#: Encapsulation ids of the other DDS data representations (CDR big endian, PL_CDR, XCDR2 variants): bytes
#: starting with one of them go to rclpy's reader; any other start is not a message.
_OTHER_REPRESENTATIONS = frozenset(bytes((0, k)) for k in (0, 2, 3, 6, 7, 8, 9, 10, 11))
#: Largest JointState a node reads (joints per message, bytes per name or frame_id): an arm has a few joints,
#: a whole robot tens; anything larger is refused as bad input before it is parsed.
MAX_JOINTS = 64
MAX_NAME_BYTES = 256
#: Bytes of the largest message within those limits (header, frame_id, MAX_JOINTS names, three full fields).
MAX_MESSAGE_BYTES = (4 + 8 + 4 + MAX_NAME_BYTES + 4 + 4 + MAX_JOINTS * (4 + MAX_NAME_BYTES + 4)
                     + len(FIELDS) * (8 + 8 * MAX_JOINTS))


class WireError(ValueError):
    """Bytes that are not a JointState in the expected representation, or one beyond the size limits."""


class OtherRepresentation(WireError):
    """Bytes in another data representation than CDR little endian (rclpy may still read them)."""


class Sample(NamedTuple):
    """A decoded JointState: stamp (sec, nanosec), the names (list of str), and read-only float64 views of the
    message's bytes for position (rad), velocity (rad/s), effort (N·m, or A on goal_current); empty fields are
    size-0 arrays."""
    sec: int
    nanosec: int
    frame_id: str
    name: list
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    @property
    def stamp_ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nanosec


def _align(offset: int, size: int) -> int:
    return offset + (-(offset - _ORIGIN)) % size


def _check_envelope(data, what: str) -> None:
    """The size limit and the encapsulation header of a message: WireError (oversized, or not CDR at all) or
    OtherRepresentation (CDR in another representation, which rclpy may still read)."""
    size = len(data)
    if size > MAX_MESSAGE_BYTES:
        raise WireError(f"oversized message: {size} bytes, at most {MAX_MESSAGE_BYTES} read")
    if data[:2] != ENCAPSULATION[:2]:
        head = bytes(data[:4]).hex()
        if bytes(data[:2]) in _OTHER_REPRESENTATIONS and size > 4:
            raise OtherRepresentation(f"encapsulation {head}: expected CDR little endian ({ENCAPSULATION.hex()})")
        raise WireError(f"{size} bytes starting {head or '(none)'}: not a serialized {what}")


def parse(data) -> Sample:
    """Any serialized JointState within the size limits (names, frame_id and fields of any length up to them) ->
    Sample. WireError if the bytes are not one (wrong header, truncated, counts past the end) or exceed a limit
    (checked before the part beyond it is read); OtherRepresentation for another encapsulation."""
    _check_envelope(data, "JointState")
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        (length,) = _U32.unpack_from(data, 12)
        _check_string(length, "frame_id")
        frame_id = bytes(data[16:16 + length - 1]).decode()
        offset = _align(16 + length, 4)
        (count,) = _U32.unpack_from(data, offset)
        _check_count(count, "names")
        offset += 4
        names = []
        for _ in range(count):
            offset = _align(offset, 4)
            (length,) = _U32.unpack_from(data, offset)
            _check_string(length, "a joint name")
            offset += 4
            names.append(bytes(data[offset:offset + length - 1]).decode())
            offset += length
        arrays = []
        for field in FIELDS:
            offset = _align(offset, 4)
            (count,) = _U32.unpack_from(data, offset)
            _check_count(count, field)
            offset += 4
            if count:
                offset = _align(offset, 8)
                arrays.append(np.frombuffer(data, "<f8", count, offset))
                offset += 8 * count
            else:
                arrays.append(_EMPTY)
    except (struct.error, ValueError, UnicodeDecodeError) as exc:
        if isinstance(exc, WireError):
            raise
        raise WireError(f"not a serialized JointState ({exc})") from None
    return Sample(sec, nanosec, frame_id, names, *arrays)


def header_sequence_count(data) -> Optional[int]:
    """The element count of the first sequence after a std_msgs/Header (JointState.name,
    JointTrajectory.joint_names) in CDR little-endian bytes, read without parsing the rest; None if the bytes
    are too short or in another representation. Lets a reader refuse a 1000-joint message before converting it."""
    if len(data) < 20 or data[:2] != ENCAPSULATION[:2]:
        return None
    (length,) = _U32.unpack_from(data, 12)
    offset = _align(16 + length, 4)
    if length == 0 or offset + 4 > len(data):
        return None
    return _U32.unpack_from(data, offset)[0]


def known_representation(data) -> bool:
    """True when the bytes start with a DDS encapsulation id (CDR / PL_CDR / XCDR2, either endianness) and
    carry more than the header: anything else is not a serialized message (checked before rclpy reads it,
    whose C reader prints a line for every malformed message)."""
    return len(data) > 4 and (data[:2] == ENCAPSULATION[:2] or bytes(data[:2]) in _OTHER_REPRESENTATIONS)


def _check_count(count: int, what: str) -> None:
    if count > MAX_JOINTS:
        raise WireError(f"{count} {what}: at most {MAX_JOINTS} read")


def _check_string(length: int, what: str) -> None:
    """`length` = the CDR string length, NUL included."""
    if length > MAX_NAME_BYTES + 1:
        raise WireError(f"{what} of {length - 1} bytes: at most {MAX_NAME_BYTES} read")
    if length == 0:
        raise WireError(f"{what} without its NUL terminator")


def check_limits(sample: Sample) -> Optional[str]:
    """Why a Sample read by another reader (rclpy, for another representation) exceeds the limits, or None."""
    if len(sample.name) > MAX_JOINTS or max(len(sample.position), len(sample.velocity), len(sample.effort)) > MAX_JOINTS:
        return f"more than {MAX_JOINTS} joints"
    if len(sample.frame_id) > MAX_NAME_BYTES or any(len(name) > MAX_NAME_BYTES for name in sample.name):
        return f"a name longer than {MAX_NAME_BYTES} characters"
    return None


_NATIVE_LE = sys.byteorder == "little"       # _read_fixed reads the CDR_LE doubles in the machine's byte order


@nb.njit(cache=True, nogil=True)
def _same_layout(data, expect, mask):
    """The layout test of `JointStateWire`: `expect`'s size up to 3 bytes more (a writer may pad the end to 4
    bytes), and every byte where `mask` is set equal to `expect`'s."""
    size = expect.shape[0]
    extra = len(data) - size
    if extra < 0 or extra > 3:
        return False
    for i in range(size):
        if mask[i] and data[i] != expect[i]:
            return False
    return True


@nb.njit(cache=True, nogil=True)
def _read_fixed(data, expect, mask, offsets, limits, out, stamp, scratch):
    """`JointStateWire.read_into`: the layout test, then each field's n float64 (little endian, as this machine)
    copied at its offset (read in the machine's byte order: little endian, `_NATIVE_LE`) and checked against its
    limit (NaN fails the comparison), then the stamp."""
    if not _same_layout(data, expect, mask):
        return False
    n = out.shape[1]
    for f in range(3):                        # the fields' bytes side by side in scratch (3 n float64)
        offset = offsets[f]
        if offset >= 0:
            for i in range(8 * n):
                scratch[8 * n * f + i] = data[offset + i]
    values = scratch.view(np.float64)
    for f in range(3):
        limit = limits[f]
        if offsets[f] >= 0 and limit >= 0.0:
            for i in range(n):
                if not -limit <= values[n * f + i] <= limit:
                    return False
    for f in range(3):
        if offsets[f] >= 0:
            for i in range(n):
                out[f, i] = values[n * f + i]
    sec = np.int64(data[4]) | (np.int64(data[5]) << 8) | (np.int64(data[6]) << 16) | (np.int64(data[7]) << 24)
    stamp[0] = sec - (np.int64(1) << 32) if sec >= (np.int64(1) << 31) else sec       # int32
    stamp[1] = np.int64(data[8]) | (np.int64(data[9]) << 8) | (np.int64(data[10]) << 16) | (np.int64(data[11]) << 24)
    return True


class JointStateWire:
    """Serialized JointStates with the joint names `names` (in this order), frame_id "" and the fields
    `fields` filled (one value per joint), the others empty.

    encode(stamp, ...) -> bytes for Publisher.publish; decode(data) -> Sample for a raw subscription: a message
    of exactly this layout is read at fixed offsets (the names list returned is `names` itself), any other
    JointState through `parse`.
    """

    def __init__(self, names: Sequence[str], fields: Sequence[str] = FIELDS):
        unknown = set(fields) - set(FIELDS)
        if unknown:
            raise ValueError(f"fields {sorted(unknown)}: expected some of {FIELDS}")
        self.names = list(names)
        self.fields = tuple(f for f in FIELDS if f in fields)
        n = len(self.names)
        buf = bytearray(ENCAPSULATION)
        buf += bytes(8)                                           # stamp
        buf += _U32.pack(1) + b"\x00"                             # frame_id ""
        # the byte ranges that identify the layout: the encapsulation header, frame_id "", the counts and names
        # (padding and values are never compared)
        spans = [(0, 2), (12, 17)]
        buf += bytes(_align(len(buf), 4) - len(buf))
        spans.append((len(buf), len(buf) + 4))
        buf += _U32.pack(n)
        for name in self.names:
            buf += bytes(_align(len(buf), 4) - len(buf))
            raw = name.encode()
            span = _U32.pack(len(raw) + 1) + raw + b"\x00"
            spans.append((len(buf), len(buf) + len(span)))
            buf += span
        self.offsets = {}
        for field in FIELDS:
            buf += bytes(_align(len(buf), 4) - len(buf))
            count = n if field in self.fields else 0
            spans.append((len(buf), len(buf) + 4))
            buf += _U32.pack(count)
            if count:
                buf += bytes(_align(len(buf), 8) - len(buf))
                self.offsets[field] = len(buf)
                buf += bytes(8 * count)
        self.size = len(buf)
        self._template = buf
        self._n = n
        self._slots = [(self.offsets[f], self.offsets[f] + 8 * n) for f in self.fields]
        self._views = [self.offsets.get(f) for f in FIELDS]
        # the layout test (`_same_layout`): the template's bytes, compared where the mask is set
        self._expect = np.frombuffer(bytes(buf), dtype=np.uint8).copy()
        self._mask = np.zeros(self.size, dtype=np.uint8)
        for offset, end in spans:
            self._mask[offset:end] = 1
        self._offsets = np.array([-1 if o is None else o for o in self._views], dtype=np.int64)
        self._scratch = np.empty(3 * 8 * n, dtype=np.uint8)

    # ------------------------------------------------------------------------------------------ out
    def encode(self, sec: int, nanosec: int, *values) -> bytes:
        """Bytes of one message: stamp (sec, nanosec) and one (n,) float64 array per field of `fields`, in
        FIELDS order (e.g. encode(s, ns, effort) for a command, encode(s, ns, q, dq, tau) for a state)."""
        buf = self._template
        _STAMP.pack_into(buf, 4, sec, nanosec)
        for (start, end), value in zip(self._slots, values, strict=True):
            data = value.tobytes() if type(value) is np.ndarray and value.dtype == np.float64 else \
                np.asarray(value, dtype=np.float64).tobytes()
            if len(data) != end - start:
                raise ValueError(f"{len(data) // 8} values for {self._n} joints")
            buf[start:end] = data
        return bytes(buf)

    # ------------------------------------------------------------------------------------------- in
    def decode(self, data) -> Sample:
        """A received message -> Sample (fixed offsets when it has this layout, else `parse`)."""
        if type(data) is bytes and _same_layout(data, self._expect, self._mask):
            sec, nanosec = _STAMP.unpack_from(data, 4)
            n, frombuffer = self._n, np.frombuffer
            p, v, e = [_EMPTY if offset is None else frombuffer(data, "<f8", n, offset) for offset in self._views]
            return Sample(sec, nanosec, "", self.names, p, v, e)
        return parse(data)

    def read_into(self, data, limits, out, stamp) -> bool:
        """A message of exactly this layout with every value within its limit, read in one compiled call:
        True, its values copied into out (3, n) (rows position, velocity, effort in FIELDS order; a field this
        layout leaves empty is not written) and (sec, nanosec) into stamp (2,) int64. limits (3,): |value| <= limit
        per field (NaN and inf fail), a negative limit = not checked. False for anything else, nothing written but
        scratch: `decode` and the caller's own checks then say what it is (a controller's 1-4 kHz tick reads its
        driver's states with this and leaves every other message to the general path)."""
        return _NATIVE_LE and type(data) is bytes and _read_fixed(data, self._expect, self._mask, self._offsets,
                                                                  limits, out, stamp, self._scratch)

    # ------------------------------------------------------------------------------------------ check
    def verify(self) -> Optional[str]:
        """None if encode/decode agree with rclpy.serialization for this layout, else what differs."""
        from rclpy.serialization import deserialize_message, serialize_message
        from sensor_msgs.msg import JointState

        rng = np.random.default_rng(7)
        values = [rng.standard_normal(self._n) for _ in self.fields]
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1_765_000_000, 123_456_789
        msg.name = list(self.names)
        for field, value in zip(self.fields, values):
            setattr(msg, field, value.tolist())
        try:
            theirs = serialize_message(msg)
            ours = deserialize_message(self.encode(1_765_000_000, 123_456_789, *values), JointState)
            decoded = self.decode(theirs)
        except Exception as exc:  # noqa: BLE001 - any failure means: do not use the codec
            return f"{type(exc).__name__}: {exc}"
        if (ours.header.stamp.sec, ours.header.stamp.nanosec) != (1_765_000_000, 123_456_789) or \
                list(ours.name) != self.names or ours.header.frame_id != "":
            return "encoded header or names differ from rclpy's reading of them"
        for field, value in zip(FIELDS, (getattr(ours, f) for f in FIELDS)):
            expected = values[self.fields.index(field)] if field in self.fields else _EMPTY
            if not np.array_equal(np.asarray(value, dtype=float), expected) or \
                    not np.array_equal(getattr(decoded, field), expected):
                return f"field {field} differs from rclpy's serialization"
        if decoded.stamp_ns != 1_765_000_000_123_456_789 or decoded.name != self.names:
            return "decoded header or names differ from rclpy's serialization"
        return None


# ----------------------------------------------------------------------------------- std_msgs/Float64MultiArray
_ARRAY_HEAD = 12                                  # dim count, data_offset, data count (no dimensions)
_ARRAY_DATA = _align(len(ENCAPSULATION) + _ARRAY_HEAD, 8)   # 20: where the values start without dimensions
#: A Float64MultiArray a node reads has at most this many dimensions (a command vector has none, an image-like
#: array two or three): more is bad input, refused before it is parsed further.
MAX_DIMENSIONS = 8


class Float64ArrayWire:
    """Serialized std_msgs/Float64MultiArray with `n` values and an empty layout (dim [], data_offset 0): what
    ros2_controllers' forward_command_controller reads (its `~/commands` topic; N·m for an effort group).

    encode(values) -> bytes for Publisher.publish; decode(data) -> read-only (k,) float64 view of the message's
    values (any layout: dimensions are read past, not interpreted), WireError for bytes that are not one or
    exceed the limits (more than MAX_JOINTS values, MAX_DIMENSIONS dimensions, a label beyond MAX_NAME_BYTES).
    """

    def __init__(self, n: int):
        self.n = int(n)
        buf = bytearray(ENCAPSULATION)
        buf += _U32.pack(0) + _U32.pack(0) + _U32.pack(self.n)      # no dimensions, data_offset 0, n values
        buf += bytes(_ARRAY_DATA - len(buf))
        self._head = bytes(buf[4:4 + _ARRAY_HEAD])
        self.size = _ARRAY_DATA + 8 * self.n
        buf += bytes(8 * self.n)
        self._template = buf

    def encode(self, values) -> bytes:
        """Bytes of one message carrying the (n,) values (float64, in this order)."""
        data = values.tobytes() if type(values) is np.ndarray and values.dtype == np.float64 else \
            np.asarray(values, dtype=np.float64).tobytes()
        if len(data) != 8 * self.n:
            raise ValueError(f"{len(data) // 8} values: expected {self.n}")
        buf = self._template
        buf[_ARRAY_DATA:] = data
        return bytes(buf)

    def decode(self, data) -> np.ndarray:
        """A received message -> its values (read-only float64 view; any count up to MAX_JOINTS)."""
        size = len(data)
        if size - self.size in _TAIL and data[:2] == ENCAPSULATION[:2] and data[4:4 + _ARRAY_HEAD] == self._head:
            return np.frombuffer(data, "<f8", self.n, _ARRAY_DATA)            # the layout a controller sends
        return parse_float64_array(data)

    def verify(self) -> Optional[str]:
        """None if encode/decode agree with rclpy.serialization (also for a message with dimensions), else what
        differs."""
        from rclpy.serialization import deserialize_message, serialize_message
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension

        values = np.random.default_rng(7).standard_normal(self.n)
        try:
            ours = deserialize_message(self.encode(values), Float64MultiArray)
            theirs = Float64MultiArray(data=values.tolist())
            decoded = self.decode(serialize_message(theirs))
            theirs.layout.dim = [MultiArrayDimension(label="joints", size=self.n, stride=self.n)]
            theirs.layout.data_offset = 0
            decoded_dims = self.decode(serialize_message(theirs))
        except Exception as exc:  # noqa: BLE001 - any failure means: do not use the codec
            return f"{type(exc).__name__}: {exc}"
        if list(ours.layout.dim) or ours.layout.data_offset != 0:
            return "encoded layout differs from rclpy's reading of it"
        if not np.array_equal(np.asarray(ours.data, dtype=float), values):
            return "encoded data differ from rclpy's reading of them"
        if not (np.array_equal(decoded, values) and np.array_equal(decoded_dims, values)):
            return "decoded data differ from rclpy's serialization"
        return None


def parse_float64_array(data) -> np.ndarray:
    """Any serialized std_msgs/Float64MultiArray within the limits -> its data as a read-only float64 view.
    WireError if the bytes are not one or exceed a limit (checked before the part beyond it is read);
    OtherRepresentation for another encapsulation."""
    _check_envelope(data, "Float64MultiArray")
    size = len(data)
    try:
        (dims,) = _U32.unpack_from(data, 4)
        if dims > MAX_DIMENSIONS:
            raise WireError(f"{dims} layout dimensions: at most {MAX_DIMENSIONS} read")
        offset = 8
        for _ in range(dims):
            (length,) = _U32.unpack_from(data, offset)
            _check_string(length, "a dimension label")
            offset = _align(offset + 4 + length, 4) + 8                      # label, size, stride
        offset += 4                                                          # data_offset
        (count,) = _U32.unpack_from(data, offset)
        _check_count(count, "values")
        offset = _align(offset + 4, 8)
        if offset + 8 * count > size:
            raise WireError(f"{count} values past the end of {size} bytes")
        values = np.frombuffer(data, "<f8", count, offset) if count else _EMPTY
    except struct.error as exc:
        raise WireError(f"not a serialized Float64MultiArray ({exc})") from None
    return values
