"""One pass over a rosbag2 MCAP file for the messages of a few topics — the analyser's fast path (issue 9's soak:
a 10-minute 1 kHz loop is ~1.5 million messages; rosbags' reader and the `mcap` package spend ~6-7 µs a message
here on Python objects per record and a pass over every chunk per topic).

MCAP (https://mcap.dev/spec): magic, then records `opcode u8, length u64, body`; a Chunk (0x06) holds records of
its own (Schema 0x03, Channel 0x04, Message 0x05), uncompressed, zstd or lz4 compressed. A Channel gives a topic
name; a Message is channel id u16, sequence u32, log_time u64, publish_time u64, then the serialized message.
Each chunk is read once (decompressed if needed) and its records are walked by a compiled scanner
(`_scan_records`, numba) into arrays; the messages stay where they are: `read_topics` returns, per topic, the log
times and the offsets and lengths of the messages in one buffer (`Messages`), and `gather` copies messages of one
length into a (N, L) byte block for a vectorised decoder.

`read_topics` returns None when this reader should not be trusted with the file (not MCAP, a compression without
its module, a record running past the end): the caller then uses rosbags, whose errors name the problem.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

MAGIC = b"\x89MCAP0\r\n"
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
CHANNEL, MESSAGE, CHUNK, DATA_END = 0x04, 0x05, 0x06, 0x0F
MESSAGE_HEAD = 22                 # channel u16, sequence u32, log_time u64, publish_time u64


@dataclass
class Messages:
    """The messages of one topic: bag (log) times (N,) int64 ns and their bytes buffer[offset[i]:offset[i] +
    length[i]] (uint8 buffer, int64 offsets and lengths), in file order."""
    buffer: np.ndarray
    log: np.ndarray
    offset: np.ndarray
    length: np.ndarray

    def __len__(self) -> int:
        return int(self.log.size)

    def raw(self, i: int) -> bytes:
        return self.buffer[self.offset[i]:self.offset[i] + self.length[i]].tobytes()

    @classmethod
    def from_list(cls, raws) -> "Messages":
        """[(log ns, bytes)] -> Messages over their concatenation (other readers' messages, tests)."""
        length = np.fromiter((len(r[1]) for r in raws), dtype=np.int64, count=len(raws))
        offset = np.concatenate([[0], np.cumsum(length)[:-1]]).astype(np.int64) if len(raws) else length
        buffer = np.frombuffer(b"".join(r[1] for r in raws), dtype=np.uint8)
        return cls(buffer, np.fromiter((r[0] for r in raws), dtype=np.int64, count=len(raws)), offset, length)


@nb.njit(cache=True, nogil=True)
def _u64(buf, i):
    value = np.uint64(0)
    for k in range(8):
        value |= np.uint64(buf[i + k]) << np.uint64(8 * k)
    return value


@nb.njit(cache=True, nogil=True)
def _scan_records(buf, start, end, opcode, body, size, channel, log):
    """The records of buf[start:end] into the arrays (opcode, body offset, body length; for Messages the channel id
    and log time). Returns the record count; -1 when a record runs past `end`, -2 when the arrays are full."""
    i, k = start, 0
    while i < end:
        if i + 9 > end:
            return -1
        length = np.int64(_u64(buf, i + 1))
        first = i + 9
        if length < 0 or first + length > end:
            return -1
        if k == opcode.size:
            return -2
        op = buf[i]
        opcode[k], body[k], size[k] = op, first, length
        if op == 5 and length >= 22:
            channel[k] = np.int64(buf[first]) | (np.int64(buf[first + 1]) << 8)
            log[k] = np.int64(_u64(buf, first + 6))
        else:
            channel[k], log[k] = -1, 0
        k += 1
        i = first + length
        if op == 0x0F:                  # DataEnd: the summary section follows
            break
    return k


@nb.njit(cache=True, nogil=True)
def gather(buffer, offset, rows, width, out):
    """out[j] = buffer[offset[rows[j]] : + width] for every j (messages of one length, as an (N, width) block)."""
    for j in range(rows.size):
        start = offset[rows[j]]
        for b in range(width):
            out[j, b] = buffer[start + b]


@nb.njit(cache=True, nogil=True)
def like_first(block, fixed):
    """(N,) bool: row j of the byte block (N, L) equals row 0 wherever `fixed` (L,) is True."""
    out = np.ones(block.shape[0], dtype=np.bool_)
    positions = np.flatnonzero(fixed)
    for j in range(block.shape[0]):
        for b in positions:
            if block[j, b] != block[0, b]:
                out[j] = False
                break
    return out


class _Unreadable(Exception):
    pass


def _string(data: np.ndarray, offset: int) -> tuple[str, int]:
    length = int(data[offset:offset + 4].view("<u4")[0]) if offset + 4 <= data.size else -1
    end = offset + 4 + length
    if length < 0 or end > data.size:
        raise _Unreadable("string past the end")
    return data[offset + 4:end].tobytes().decode(), end


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":
        import zstandard                         # ImportError -> None from read_topics: rosbags reads it
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    raise _Unreadable(f"compression {compression!r}")


def _records(data: np.ndarray, start: int, end: int):
    """Arrays (opcode, body, size, channel, log) of the records in data[start:end]."""
    capacity = max(16, (end - start) // 31 + 1)          # a Message record is >= 9 + 22 bytes
    while True:
        arrays = [np.empty(capacity, dtype=np.int64) for _ in range(5)]
        count = _scan_records(data, start, end, *arrays)
        if count == -1:
            raise _Unreadable("a record runs past the end")
        if count >= 0:
            return [a[:count] for a in arrays]
        capacity *= 4


class _Reader:
    """The walk over the files: buffers, channels and per-topic (buffer index, log, offset, length) pieces."""

    def __init__(self, topics):
        self.wanted = set(topics)
        self.buffers: list[np.ndarray] = []
        self.pieces = {t: [] for t in topics}

    def walk(self, data: np.ndarray, start: int, end: int, channels: dict, top: bool) -> None:
        buffer_index = len(self.buffers)
        self.buffers.append(data)
        opcode, body, size, channel, log = _records(data, start, end)
        for k in np.flatnonzero(opcode == CHANNEL):
            topic, _ = _string(data, int(body[k]) + 4)
            channels[int(data[body[k]:body[k] + 2].view("<u2")[0])] = topic
        messages = opcode == MESSAGE
        for ch, topic in channels.items():
            if topic in self.wanted:
                pick = messages & (channel == ch)
                if np.any(pick):
                    self.pieces[topic].append((buffer_index, log[pick], body[pick] + MESSAGE_HEAD,
                                               size[pick] - MESSAGE_HEAD))
        if top:
            for k in np.flatnonzero(opcode == CHUNK):
                self.chunk(data, int(body[k]), int(size[k]), channels)

    def chunk(self, data: np.ndarray, at: int, length: int, channels: dict) -> None:
        uncompressed = int(data[at + 16:at + 24].view("<u8")[0])
        compression, records_at = _string(data, at + 28)
        records = int(data[records_at:records_at + 8].view("<u8")[0])
        first = records_at + 8
        if first + records > at + length:
            raise _Unreadable("chunk past the end")
        if compression == "":
            self.walk(data, first, first + records, channels, top=False)
        else:
            inner = _decompress(compression, data[first:first + records].tobytes(), uncompressed)
            self.walk(np.frombuffer(inner, dtype=np.uint8), 0, len(inner), channels, top=False)

    def result(self) -> dict:
        """{topic: Messages} over one buffer (the single file's, or the buffers joined when there are several)."""
        if all(b is self.buffers[0] for b in self.buffers):          # one uncompressed file: its own buffer
            buffer, bases = self.buffers[0], [0] * len(self.buffers)
        else:
            bases = np.concatenate([[0], np.cumsum([b.size for b in self.buffers])[:-1]]).tolist()
            buffer = np.concatenate(self.buffers)
        out = {}
        for topic, pieces in self.pieces.items():
            if pieces:
                log = np.concatenate([p[1] for p in pieces])
                offset = np.concatenate([p[2] + bases[p[0]] for p in pieces])
                length = np.concatenate([p[3] for p in pieces])
            else:
                log = offset = length = np.empty(0, dtype=np.int64)
            out[topic] = Messages(buffer, log, offset, length)
        return out


def read_topics(path, topics) -> dict | None:
    """{topic: Messages} for `topics` (resolved names, e.g. "/joint_states") over the bag's MCAP files in name
    order, messages in file order; None when this reader cannot read them (see the module doc)."""
    files = sorted(Path(path).glob("*.mcap"))
    if not files:
        return None
    reader = _Reader(topics)
    try:
        for file in files:
            data = np.fromfile(file, dtype=np.uint8)
            if data[:8].tobytes() != MAGIC:
                return None
            reader.walk(data, 8, data.size, {}, top=True)
        return reader.result()
    except (_Unreadable, ImportError, UnicodeDecodeError, OSError, IndexError, ValueError):
        return None


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels for both kinds of buffer they see: a file read into a
    writable array, and a decompressed chunk or joined messages (read-only, np.frombuffer of bytes)."""
    record = bytes([MESSAGE]) + (MESSAGE_HEAD + 2).to_bytes(8, "little") + bytes(MESSAGE_HEAD + 2)
    for data in (np.frombuffer(record, dtype=np.uint8), np.frombuffer(record, dtype=np.uint8).copy()):
        _records(data, 0, data.size)
        block = np.empty((1, 2), dtype=np.uint8)
        gather(data, np.array([9 + MESSAGE_HEAD], dtype=np.int64), np.array([0], dtype=np.int64), 2, block)
        like_first(block, np.ones(2, dtype=bool))
