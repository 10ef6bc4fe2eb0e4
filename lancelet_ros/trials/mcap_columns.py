"""Message fields of an MCAP recording as numpy columns, without decoding message by message.

A `lancelet sim` recording holds ~1,300 messages per sim second; decoding each into an object
(mcap_ros2) takes longer than the run that wrote them. Its messages of one topic share one CDR
layout (fixed-size fields, and strings and sequences whose lengths do not change: frame ids,
joint names, four duties), so a field sits at the same byte offset in every message:

- `RecordingColumns` reads the file's summary (schemas, channels, chunk indexes, statistics),
  decompresses the chunks and takes each topic's message offsets and log times from the
  chunks' message indexes (sorted by log time, ties in file order, as mcap's reader yields
  them);
- `cdr_layout` walks one message against its ros2msg schema (the message definition the
  recorder stored, every dependency included) to find the byte offset of every field;
- `field(topic, 'pose.pose.position.z')` gathers that field from every message at once.

Messages whose length prefixes (string and sequence lengths) differ from the first message of
their size get their own layout. A file without the indexes (another writer, a cut-off file)
raises `Unindexed`: the caller falls back to decoding message by message.

CDR: XCDR1 little endian after the 4-byte encapsulation header, each primitive aligned to its
size (at most 8) from the end of that header, strings and sequences prefixed by a uint32
length (a string's counts its terminating NUL), fixed arrays without prefix.
"""
from __future__ import annotations

import re
import struct
from collections.abc import Iterable

import numpy as np

# ros2msg primitive -> (numpy dtype, size)
PRIMITIVES = {
    'bool': ('u1', 1), 'byte': ('u1', 1), 'char': ('u1', 1), 'int8': ('i1', 1),
    'uint8': ('u1', 1), 'int16': ('<i2', 2), 'uint16': ('<u2', 2), 'int32': ('<i4', 4),
    'uint32': ('<u4', 4), 'int64': ('<i8', 8), 'uint64': ('<u8', 8), 'float32': ('<f4', 4),
    'float64': ('<f8', 8)}
_SEPARATOR = re.compile(r'^=+\s*$')
_MESSAGE_RECORD_HEAD = 31     # opcode, length, channel id, sequence, log time, publish time
_ENCAPSULATION = 4


class Unindexed(Exception):
    """The file lacks what the column reader needs (summary, chunk or message indexes, a
    known compression, a layout it can walk)."""


# ---- schemas and layouts ------------------------------------------------------------------

def parse_schema(name: str, text: str) -> dict[str, list[tuple[str, str, tuple | None]]]:
    """{'pkg/Name': [(type, field, array)]} of a ros2msg schema text (rosbag2's layout: the
    message, then each dependency after a line of '=' and 'MSG: pkg/Name'). `array` is None,
    ('fixed', n) or ('seq', bound or None); complex types are made 'pkg/Name'."""
    parts = name.split('/')
    current = f'{parts[0]}/{parts[-1]}'
    out: dict[str, list] = {current: []}
    for line in text.splitlines():
        if _SEPARATOR.match(line):
            continue
        if line.startswith('MSG: '):
            current = line[5:].strip()
            out[current] = []
            continue
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        words = line.split()
        if len(words) < 2 or '=' in words[1] or (len(words) > 2 and words[2].startswith('=')):
            continue                      # a constant
        ftype, fname = words[0], words[1]
        array = None
        m = re.match(r'^(.*)\[(<=)?(\d*)\]$', ftype)
        if m:
            ftype = m.group(1)
            if m.group(3) and not m.group(2):
                array = ('fixed', int(m.group(3)))
            else:
                array = ('seq', int(m.group(3)) if m.group(3) else None)
        ftype = re.sub(r'<=\d+$', '', ftype)          # bounded string
        if ftype not in PRIMITIVES and ftype not in ('string', 'wstring'):
            if '/' not in ftype:
                ftype = f'{current.split("/")[0]}/{ftype}'
            else:
                p = ftype.split('/')
                ftype = f'{p[0]}/{p[-1]}'
        out[current].append((ftype, fname, array))
    return out


class Layout:
    """Byte offsets of one message's fields: `fields[path] = (offset, dtype, count)` (count
    None for a scalar), `prefixes` the offsets of its length words, `size` its length."""

    def __init__(self):
        self.fields: dict[str, tuple[int, str, int | None]] = {}
        self.prefixes: list[int] = []
        self.size = 0


def cdr_layout(schemas: dict, type_name: str, data: bytes | memoryview) -> Layout:
    """The layout of one CDR message `data` of `type_name` ('pkg/Name') in `schemas`."""
    out = Layout()
    buf = memoryview(data)

    def align(pos: int, n: int) -> int:
        return pos + (-(pos - _ENCAPSULATION)) % n

    def u32(pos: int) -> int:
        if pos + 4 > len(buf):
            raise Unindexed('message shorter than its layout')
        return struct.unpack_from('<I', buf, pos)[0]

    def one(ftype: str, pos: int, path: str) -> int:
        if ftype in PRIMITIVES:
            dtype, size = PRIMITIVES[ftype]
            pos = align(pos, size)
            out.fields[path] = (pos, dtype, None)
            return pos + size
        if ftype in ('string', 'wstring'):
            pos = align(pos, 4)
            n = u32(pos)
            out.prefixes.append(pos)
            out.fields[path] = (pos + 4, 'S', n)
            return pos + 4 + n * (4 if ftype == 'wstring' else 1)
        if ftype not in schemas:
            raise Unindexed(f'no definition of {ftype} in the schema')
        for sub_type, sub_name, array in schemas[ftype]:
            pos = member(sub_type, array, pos, f'{path}.{sub_name}' if path else sub_name)
        return pos

    def member(ftype: str, array, pos: int, path: str) -> int:
        if array is None:
            return one(ftype, pos, path)
        if array[0] == 'fixed':
            n = array[1]
        else:
            pos = align(pos, 4)
            n = u32(pos)
            out.prefixes.append(pos)
            pos += 4
        if ftype in PRIMITIVES:
            dtype, size = PRIMITIVES[ftype]
            if n:
                pos = align(pos, size)
            out.fields[path] = (pos, dtype, n)
            return pos + n * size
        for i in range(n):
            pos = one(ftype, pos, f'{path}[{i}]')
        return pos

    out.size = one(type_name, _ENCAPSULATION, '')
    return out


# ---- the file -----------------------------------------------------------------------------

def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(data)
    raise Unindexed(f'unknown chunk compression {compression!r}')


class RecordingColumns:
    """The messages of `topics` ('/name' or 'name') in an MCAP file, as byte ranges of its
    decompressed chunks; `field` gathers one field of every message of a topic."""

    def __init__(self, path: str, topics: Iterable[str]):
        from mcap.exceptions import McapError
        from mcap.reader import make_reader

        want = {t if t.startswith('/') else '/' + t for t in topics}
        with open(path, 'rb') as f:
            try:
                summary = make_reader(f).get_summary()
            except (McapError, EOFError, ValueError, KeyError, IndexError, struct.error) as e:
                raise Unindexed(f'no readable summary ({type(e).__name__}: {e})') from None
            if summary is None or not summary.chunk_indexes or summary.statistics is None:
                raise Unindexed('no summary with chunk indexes and statistics')
            channels = {c.id: c for c in summary.channels.values() if c.topic in want}
            chunks, bases, base = [], [], 0
            where: dict[int, list] = {cid: [] for cid in channels}
            for ci in summary.chunk_indexes:
                ids = [cid for cid in channels if cid in ci.message_index_offsets]
                if not ids:
                    continue
                f.seek(ci.chunk_start_offset)
                record = f.read(ci.chunk_length)
                head = 1 + 8 + 8 + 8 + 8 + 4
                if len(record) != ci.chunk_length or record[0] != 0x06:
                    raise Unindexed('chunk index does not point at a chunk')
                (name_length,) = struct.unpack_from('<I', record, head)
                compression = record[head + 4:head + 4 + name_length].decode()
                start = head + 4 + name_length + 8
                chunk = _decompress(compression, record[start:], ci.uncompressed_size)
                chunks.append(chunk)
                bases.append(base)
                for cid in ids:
                    f.seek(ci.message_index_offsets[cid])
                    index_head = f.read(15)
                    opcode, _, channel, n_bytes = struct.unpack('<BQHI', index_head)
                    if opcode != 0x07 or channel != cid:
                        raise Unindexed('message index offset does not point at its index')
                    pairs = np.frombuffer(f.read(n_bytes), dtype='<u8').reshape(-1, 2)
                    where[cid].append((pairs[:, 0], pairs[:, 1] + base))
                base += len(chunk)
        self.buffer = np.frombuffer(b''.join(chunks), dtype=np.uint8)
        self.types: dict[str, str] = {}
        self.schemas: dict[str, dict] = {}
        self._log: dict[str, np.ndarray] = {}
        self._data: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        counts = summary.statistics.channel_message_counts
        for cid, c in channels.items():
            times = np.concatenate([t for t, _ in where[cid]]) if where[cid] else \
                np.zeros(0, np.uint64)
            offsets = np.concatenate([o for _, o in where[cid]]) if where[cid] else \
                np.zeros(0, np.uint64)
            if times.size != counts.get(cid, 0):
                raise Unindexed(f'{c.topic}: {times.size} messages indexed, '
                                f'{counts.get(cid, 0)} counted')
            order = np.argsort(times, kind='stable')
            offsets = offsets[order].astype(np.int64)
            if offsets.size:
                buf = self.buffer
                ok = (buf[offsets] == 0x05) & \
                    (self._gather(offsets + 9, '<u2') == cid)
                if not ok.all():
                    raise Unindexed(f'{c.topic}: an index entry is not one of its messages')
                lengths = self._gather(offsets + 1, '<u8').astype(np.int64) - 22
            else:
                lengths = np.zeros(0, np.int64)
            schema = summary.schemas.get(c.schema_id)
            if schema is None or schema.encoding != 'ros2msg' or c.message_encoding != 'cdr':
                raise Unindexed(f'{c.topic}: not a ros2msg / cdr channel')
            self.types[c.topic] = schema.name
            self.schemas[c.topic] = parse_schema(schema.name, schema.data.decode())
            self._log[c.topic] = times[order].astype(np.int64)
            self._data[c.topic] = (offsets + _MESSAGE_RECORD_HEAD, lengths)
        for t in want - set(self._log):
            self._log[t] = np.zeros(0, np.int64)
            self._data[t] = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._layouts: dict[str, list] = {}

    def _gather(self, starts: np.ndarray, dtype: str, count: int | None = None) -> np.ndarray:
        """(N,) values of `dtype` at byte offsets `starts` of the buffer, or (N, count) of
        `count` consecutive ones."""
        if count == 0:
            return np.zeros((len(starts), 0), dtype=dtype)
        size = np.dtype(dtype).itemsize
        idx = starts[:, None] + np.arange(size * (count or 1))
        raw = np.ascontiguousarray(self.buffer[idx])
        values = raw.view(dtype).reshape(len(starts), count or 1)
        return values[:, 0] if count is None else values

    def count(self, topic: str) -> int:
        return int(self._log[topic].size)

    def log_times(self, topic: str) -> np.ndarray:
        """(N,) int64 log times (ns) of the topic's messages, in order."""
        return self._log[topic]

    def message(self, topic: str, i: int) -> bytes:
        """The CDR bytes of message i of `topic`."""
        start, length = self._data[topic]
        return self.buffer[start[i]:start[i] + length[i]].tobytes()

    def _groups(self, topic: str) -> list[tuple[np.ndarray, Layout]]:
        """(message indices, layout) of the groups of one layout."""
        if topic in self._layouts:
            return self._layouts[topic]
        start, length = self._data[topic]
        schemas, root = self.schemas[topic], self.types[topic].split('/')
        root = f'{root[0]}/{root[-1]}'
        groups = []
        left = np.arange(start.size)
        while left.size:
            first = left[0]
            layout = cdr_layout(schemas, root, self.message(topic, first))
            same = left[length[left] == length[first]]
            for p in layout.prefixes:
                word = self._gather(start[same] + p, '<u4')
                same = same[word == word[0]]
            groups.append((same, layout))
            left = np.setdiff1d(left, same, assume_unique=True)
        self._layouts[topic] = groups
        return groups

    def field(self, topic: str, path: str) -> np.ndarray:
        """One field of every message of `topic`: (N,) for a scalar, (N, n) for an array or a
        sequence (of one length in every message), in the field's own dtype."""
        start, _ = self._data[topic]
        out = None
        for members, layout in self._groups(topic):
            if path not in layout.fields:
                raise KeyError(f'{topic} ({self.types[topic]}) has no field {path!r}')
            offset, dtype, count = layout.fields[path]
            values = self._gather(start[members] + offset, dtype, count)
            if out is None:
                shape = (start.size,) if count is None else (start.size, count)
                out = np.empty(shape, dtype=values.dtype)
            if out.shape[1:] != values.shape[1:]:
                raise Unindexed(f'{topic}.{path}: sequences of different lengths')
            out[members] = values
        if out is None:
            return np.zeros(0)
        return out

    def stamps(self, topic: str, path: str = 'header.stamp') -> np.ndarray:
        """(N,) int64 ns of a builtin_interfaces/Time field."""
        return self.field(topic, f'{path}.sec').astype(np.int64) * 1_000_000_000 + \
            self.field(topic, f'{path}.nanosec').astype(np.int64)
