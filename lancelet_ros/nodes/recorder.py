"""Record every topic of the graph to a ROS 2 MCAP file (what `ros2 bag record` would write).

Profile `ros2`, schemas `ros2msg` (the message definition with every dependency appended,
rosbag2's layout, built from share/<pkg>/msg/*.msg), messages `cdr` exactly as they came off the
wire (raw subscriptions: nothing is deserialized). The file is written in chunks as it goes, so
memory stays bounded; `close()` writes the summary, and the console entry point closes the file
on SIGINT and SIGTERM, so an interrupted recording opens with everything up to the signal.

On the wall clock (use_sim_time false) a recorder of its own process does not have the executor
run a callback per message (about 1,500 a second from the stack, the most of any node): its
subscriptions are in a callback group the executor never runs, and a timer every `take_period`
takes what each has in one go, in reception order, stamped with the middleware's reception
time (the system clock, which is the node's). On sim time, or with take_period 0, every message
is a callback at the node clock's time. The in-process graph calls the callbacks itself either
way (nodes/graph.py), so its recordings do not change.

    python -m lancelet_ros.nodes.recorder --ros-args -p path:=run.mcap
"""
from __future__ import annotations

import array
import collections
import os
import re
import struct
import sys
import zlib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from lancelet_ros.nodes.params import ParamSpec, declare_parameters
from lancelet_ros.nodes.run import run_node

_SEPARATOR = '=' * 80
_BUILTINS = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
             'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
_COMPRESSION = ('none', 'zstd', 'lz4')
# mcap.writer.Writer's compressors (zstandard's default level, lz4.frame's defaults)
_COMPRESS = {'none': bytes, 'zstd': zstandard.compress, 'lz4': lz4.frame.compress}


def _share_dirs() -> list[str]:
    dirs = [os.path.join(p, 'share') for p in
            os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    dirs.append(os.path.join(sys.prefix, 'share'))
    return dirs


def _msg_file(pkg: str, name: str) -> str:
    for d in _share_dirs():
        path = os.path.join(d, pkg, 'msg', f'{name}.msg')
        if os.path.exists(path):
            return path
    raise FileNotFoundError(f'no definition of {pkg}/msg/{name} (looked in share/{pkg}/msg of '
                            f'{", ".join(_share_dirs())})')


def _split_type(type_name: str) -> tuple:
    """'sensor_msgs/msg/Imu' or 'sensor_msgs/Imu' -> ('sensor_msgs', 'Imu')."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f'not a message type name: {type_name!r}')


def _dependencies(pkg: str, text: str) -> list[str]:
    """Complex field types of a .msg text, as 'pkg/Name', in order of appearance."""
    out = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        # 'TYPE name', 'TYPE name default' or 'TYPE NAME=value' (constants are builtin)
        field_type = line.split()[0]
        base = re.sub(r'\[.*\]$', '', field_type)
        base = re.sub(r'<=\d+$', '', base)
        if base in _BUILTINS:
            continue
        out.append(base if '/' in base else f'{pkg}/{base}')
    return out


def message_definition(type_name: str) -> str:
    """The ros2msg schema text of `type_name`: its .msg, then each dependency (depth first,
    once) after a line of 80 '=' and 'MSG: pkg/Name', as rosbag2 writes it."""
    pkg, name = _split_type(type_name)
    with open(_msg_file(pkg, name)) as f:
        main = f.read()
    parts, seen = [main], set()
    stack = list(reversed(_dependencies(pkg, main)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, dname = _split_type(dep)
        with open(_msg_file(dpkg, dname)) as f:
            text = f.read()
        parts.append(f'{_SEPARATOR}\nMSG: {dpkg}/{dname}\n{text}')
        stack.extend(reversed(_dependencies(dpkg, text)))
    return '\n'.join(p.rstrip('\n') for p in parts) + '\n'


def _record_bytes(record) -> bytes:
    """One mcap.records record (Schema, Channel, Metadata, ...) as bytes."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def _index_columns() -> tuple[array.array, array.array]:
    """A channel's message index in the open chunk: log times and offsets (uint64)."""
    return array.array('Q'), array.array('Q')


# Message record head: opcode, record length, channel id, sequence, log time, publish time
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')
_MESSAGE_HEAD_LENGTH = 22      # the record's fields before the data
_CHUNK_HEAD = struct.Struct('<BQQQQI')      # opcode, length, start, end, uncompressed size, crc
_MESSAGE_INDEX_HEAD = struct.Struct('<BQHI')    # opcode, length, channel id, records length


class McapWriter:
    """A ROS 2 MCAP file: one channel per topic, CDR payloads, chunked and streamed.

    The bytes are exactly what `mcap.writer.Writer` (same chunk size and compression, every
    index, statistics and summary offsets, chunk CRCs) writes for the same calls (tested), at
    a fraction of its cost per message: `writer_for(topic)` gives the recorder one small
    function per topic that appends the record to the open chunk, and a full chunk is
    compressed and written by a background thread (zstd and the file write release the GIL),
    so the recording's longest step is not in the caller's callback. Errors of that thread
    (a full disk) are raised by the next call that finishes a chunk, by `add_metadata` or by
    `close`.
    """

    def __init__(self, path: str, chunk_size: int = 1 << 20, compression: str = 'zstd'):
        if compression not in _COMPRESSION:
            raise ValueError(f'compression must be one of {", ".join(_COMPRESSION)}, '
                             f'got {compression!r}')
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.path = path
        self._file = open(path, 'wb')  # noqa: SIM115 - open for the recorder's lifetime
        self._chunk_size = int(chunk_size)
        self._compression = compression
        self._schemas: dict[str, int] = {}
        self._schema_records: list[Schema] = []
        self._channels: dict[str, int] = {}
        self._channel_records: list[Channel] = []
        self._sequence: dict[str, list[int]] = {}       # topic -> [messages so far]
        # the open chunk: its records, messages, and per channel (in the order of their first
        # message in it) the log times and offsets of its messages
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_order: list[int] = []
        self._chunk_index: dict[int, tuple[array.array, array.array]] = {}
        # summary: written by the worker, read at close
        self._pos = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: dict[int, int] = {}
        self._times: list[tuple[int, int]] = []          # (start, end) of each chunk
        self._metadata_count = 0
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix='mcap-writer')
        self._jobs: collections.deque = collections.deque()
        self.closed = False
        self._submit(self._write, MCAP0_MAGIC + _record_bytes(
            Header(profile='ros2', library='lancelet_ros recorder')))

    # -- the worker ---------------------------------------------------------------------------
    def _submit(self, fn, *args) -> None:
        jobs = self._jobs
        while jobs and jobs[0].done():
            jobs.popleft().result()          # raises the worker's error, if any
        jobs.append(self._worker.submit(fn, *args))

    def _write(self, data: bytes) -> None:
        self._file.write(data)
        self._pos += len(data)

    # -- topics ------------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, qos_yaml: str = '') -> int:
        """Register `topic` of `type_name` ('pkg/msg/Name'); returns its channel id."""
        if topic in self._channels:
            return self._channels[topic]
        if type_name not in self._schemas:
            schema = Schema(id=len(self._schema_records) + 1, name=type_name, encoding='ros2msg',
                            data=message_definition(type_name).encode())
            self._schemas[type_name] = schema.id
            self._schema_records.append(schema)
            self._chunk += _record_bytes(schema)
            self._maybe_finish_chunk()
        channel = Channel(id=len(self._channel_records) + 1, topic=topic,
                          message_encoding='cdr', schema_id=self._schemas[type_name],
                          metadata={'offered_qos_profiles': qos_yaml} if qos_yaml else {})
        self._channels[topic] = channel.id
        self._channel_records.append(channel)
        self._sequence[topic] = [0]
        self._chunk += _record_bytes(channel)
        self._maybe_finish_chunk()
        return channel.id

    @property
    def topics(self) -> list[str]:
        return list(self._channels)

    @property
    def message_count(self) -> int:
        return sum(n for n, in self._sequence.values())

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {t: n for t, (n,) in self._sequence.items()}

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (string keys and values), e.g. what made the recording."""
        if not self.closed:
            record = _record_bytes(Metadata(name=name, metadata={str(k): str(v)
                                                                 for k, v in data.items()}))
            self._metadata_count += 1
            self._submit(self._write_metadata, name, record)

    def _write_metadata(self, name: str, record: bytes) -> None:
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(record),
                                                    name=name))
        self._write(record)

    # -- messages ----------------------------------------------------------------------------
    def writer_for(self, topic: str) -> Callable[[bytes, int], None]:
        """`write(data, log_time_ns)` of one registered topic: the record goes into the open
        chunk (log time = publish time, as rosbag2 writes)."""
        channel_id = self._channels[topic]
        sequence = self._sequence[topic]
        times, offsets = self._chunk_index.setdefault(channel_id, _index_columns())
        chunk, order, head, size = self._chunk, self._chunk_order, _MESSAGE_HEAD.pack, \
            self._chunk_size

        def write(data: bytes, log_time: int) -> None:
            if self.closed:
                return
            n = sequence[0]
            sequence[0] = n + 1
            if not times:
                order.append(channel_id)
            times.append(log_time)
            offsets.append(len(chunk))
            chunk.extend(head(5, len(data) + _MESSAGE_HEAD_LENGTH, channel_id, n, log_time,
                              log_time))
            chunk.extend(data)
            self._chunk_messages += 1
            if len(chunk) > size:
                self._finish_chunk()

        return write

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message of a registered topic."""
        if self.closed:
            return
        channel_id = self._channels[topic]
        sequence = self._sequence[topic]
        times, offsets = self._chunk_index.setdefault(channel_id, _index_columns())
        log_time = int(log_time_ns)
        publish_time = log_time if publish_time_ns is None else int(publish_time_ns)
        if not times:
            self._chunk_order.append(channel_id)
        times.append(log_time)
        offsets.append(len(self._chunk))
        self._chunk += _MESSAGE_HEAD.pack(5, len(data) + _MESSAGE_HEAD_LENGTH, channel_id,
                                          sequence[0], log_time, publish_time)
        self._chunk += data
        sequence[0] += 1
        self._chunk_messages += 1
        self._maybe_finish_chunk()

    def _maybe_finish_chunk(self) -> None:
        if len(self._chunk) > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        """Hand the open chunk (if it has messages) to the worker and start a new one."""
        if self._chunk_messages == 0:
            return          # schema and channel records wait for the first message
        data = bytes(self._chunk)
        self._chunk.clear()
        self._chunk_messages = 0
        index = []
        for channel_id in self._chunk_order:
            times, offsets = self._chunk_index[channel_id]
            index.append((channel_id, times[:], offsets[:]))
            del times[:], offsets[:]
        self._chunk_order.clear()
        self._submit(self._write_chunk, data, index)

    def _write_chunk(self, data: bytes, index: list) -> None:
        # what mcap.writer.Writer.__finalize_chunk writes, in the same order
        # the index as numpy views of the arrays: the thread holds the GIL for microseconds
        # (a list of 10,000 ints turned into an array held it for milliseconds, stalling the
        # graph's callbacks on the wall clock)
        index = [(channel_id, np.frombuffer(times, dtype=np.uint64),
                  np.frombuffer(offsets, dtype=np.uint64)) for channel_id, times, offsets in index]
        start = min(int(times.min()) for _, times, _ in index)
        end = max(0, max(int(times.max()) for _, times, _ in index))
        self._times.append((start, end))
        for channel_id, times, _ in index:
            self._channel_counts[channel_id] = self._channel_counts.get(channel_id, 0) + \
                len(times)
        name = '' if self._compression == 'none' else self._compression
        packed = _COMPRESS[self._compression](data)
        crc = zlib.crc32(data)
        name_bytes = name.encode()
        length = 8 + 8 + 8 + 4 + 4 + len(name_bytes) + 8 + len(packed)
        chunk_start = self._pos
        self._write(_CHUNK_HEAD.pack(6, length, start, end, len(data), crc)
                    + struct.pack('<I', len(name_bytes)) + name_bytes
                    + struct.pack('<Q', len(packed)))
        self._write(packed)
        index_start = self._pos
        offsets_of = {}
        records = []
        for channel_id, times, offsets in index:
            pairs = np.empty((len(times), 2), dtype='<u8')
            pairs[:, 0] = times
            pairs[:, 1] = offsets
            body = pairs.tobytes()
            offsets_of[channel_id] = index_start + sum(len(r) for r in records)
            records.append(_MESSAGE_INDEX_HEAD.pack(7, 2 + 4 + len(body), channel_id,
                                                    len(body)) + body)
        block = b''.join(records)
        self._write(block)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_start,
            chunk_length=9 + length, message_index_offsets=offsets_of,
            message_index_length=len(block), compression=name, compressed_size=len(packed),
            uncompressed_size=len(data)))

    # -- the end -----------------------------------------------------------------------------
    def close(self) -> None:
        """Write the last chunk and the summary (idempotent)."""
        if self.closed:
            return
        self.closed = True
        try:
            self._finish_chunk()
            self._submit(self._write_summary)
            while self._jobs:
                self._jobs.popleft().result()
        finally:
            self._worker.shutdown(wait=True)
            self._file.close()

    def _write_summary(self) -> None:
        # what mcap.writer.Writer.finish writes after the last chunk
        self._write(_record_bytes(DataEnd(0)))
        summary_start = self._pos
        builder = RecordBuilder()
        offsets = []

        def group(opcode, records) -> None:
            begin = builder.count
            for r in records:
                r.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=builder.count - begin))

        message_count = sum(self._channel_counts.values())
        starts = [s for s, _ in self._times]
        group(Opcode.SCHEMA, self._schema_records)
        group(Opcode.CHANNEL, self._channel_records)
        group(Opcode.STATISTICS, [Statistics(
            message_count=message_count, schema_count=len(self._schema_records),
            channel_count=len(self._channel_records), attachment_count=0,
            metadata_count=self._metadata_count, chunk_count=len(self._chunk_indexes),
            message_start_time=min(starts) if starts else 0,
            message_end_time=max((e for _, e in self._times), default=0),
            channel_message_counts=dict(self._channel_counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                     summary_offset_start), zlib.crc32(summary))
        self._write(summary + _record_bytes(Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start,
            summary_crc=crc)) + MCAP0_MAGIC)


_POLICY_NAMES = {
    'history': {HistoryPolicy.SYSTEM_DEFAULT: 'system_default', HistoryPolicy.KEEP_LAST:
                'keep_last', HistoryPolicy.KEEP_ALL: 'keep_all', HistoryPolicy.UNKNOWN: 'unknown'},
    'reliability': {ReliabilityPolicy.SYSTEM_DEFAULT: 'system_default',
                    ReliabilityPolicy.RELIABLE: 'reliable',
                    ReliabilityPolicy.BEST_EFFORT: 'best_effort',
                    ReliabilityPolicy.BEST_AVAILABLE: 'best_available',
                    ReliabilityPolicy.UNKNOWN: 'unknown'},
    'durability': {DurabilityPolicy.SYSTEM_DEFAULT: 'system_default',
                   DurabilityPolicy.TRANSIENT_LOCAL: 'transient_local',
                   DurabilityPolicy.VOLATILE: 'volatile',
                   DurabilityPolicy.BEST_AVAILABLE: 'best_available',
                   DurabilityPolicy.UNKNOWN: 'unknown'},
    'liveliness': {LivelinessPolicy.SYSTEM_DEFAULT: 'system_default',
                   LivelinessPolicy.AUTOMATIC: 'automatic',
                   LivelinessPolicy.MANUAL_BY_TOPIC: 'manual_by_topic',
                   LivelinessPolicy.BEST_AVAILABLE: 'best_available',
                   LivelinessPolicy.UNKNOWN: 'unknown'},
}


def _duration_yaml(ns: int) -> list[str]:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return [f'    sec: {sec}', f'    nsec: {nsec}']


def offered_qos_yaml(profiles: list[QoSProfile]) -> str:
    """The channel metadata `offered_qos_profiles` as rosbag2 (Jazzy, bag version 9) writes
    it: a YAML list, one entry per publisher, policies by name, durations as sec/nsec
    (infinite = 9223372036 s 854775807 ns), so a replay can offer the recorded QoS."""
    lines = []
    for q in profiles:
        lines += [f'- history: {_POLICY_NAMES["history"][q.history]}',
                  f'  depth: {int(q.depth)}',
                  f'  reliability: {_POLICY_NAMES["reliability"][q.reliability]}',
                  f'  durability: {_POLICY_NAMES["durability"][q.durability]}',
                  '  deadline:', *_duration_yaml(q.deadline.nanoseconds),
                  '  lifespan:', *_duration_yaml(q.lifespan.nanoseconds),
                  f'  liveliness: {_POLICY_NAMES["liveliness"][q.liveliness]}',
                  '  liveliness_lease_duration:',
                  *_duration_yaml(q.liveliness_lease_duration.nanoseconds),
                  '  avoid_ros_namespace_conventions: '
                  + ('true' if q.avoid_ros_namespace_conventions else 'false')]
    return '\n'.join(lines) + ('\n' if lines else '')


def _qos_for(publishers) -> QoSProfile:
    """rosbag2's rule: reliable only if every publisher is, transient local only if all are."""
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = bool(publishers) and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    return QoSProfile(depth=100,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


PARAMS = [
    ParamSpec('path', 'recording.mcap', 'output MCAP file', read_only=True),
    ParamSpec('topics', [], 'topics to record; empty records every topic', item_type=str,
              read_only=True),
    ParamSpec('exclude', ['/rosout', '/parameter_events'], 'topics never recorded',
              read_only=True),
    ParamSpec('discovery_period', 0.5,
              'wall-clock period (s) of looking for new topics; 0 = only when discover() is '
              'called (the in-process graph does that once, for a deterministic run)',
              range=(0.0, 60.0), read_only=True),
    ParamSpec('chunk_size', 1 << 20, 'MCAP chunk size (bytes): memory held before a write',
              range=(1024, 1 << 28), read_only=True),
    ParamSpec('compression', 'zstd', 'chunk compression', choices=('none', 'zstd', 'lz4'),
              read_only=True),
    ParamSpec('take_period', 0.02, 'on the wall clock: period (s) of taking every topic\'s '
              'messages in one go instead of a callback per message (0 = a callback each; on '
              'sim time always a callback each)', range=(0.0, 0.5), read_only=True),
]


class _TakenByTimer(CallbackGroup):
    """The group of subscriptions the recorder's timer takes from: never the executor's."""

    def can_execute(self, entity) -> bool:
        return False


class RecorderNode(Node):
    """Subscribes (raw) to every topic it discovers and writes it to an McapWriter.

    Log times are the node's clock at reception (sim time on sim time), as rosbag2 does.
    """

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        self.p = declare_parameters(self, PARAMS)
        self.writer = McapWriter(self.p['path'], self.p['chunk_size'], self.p['compression'])
        self._subs = {}
        self._group = None
        self._taken: list[tuple[object, Callable[[bytes, int], None]]] = []
        if self.p['take_period'] > 0.0 and not self.get_parameter('use_sim_time').value:
            self._group = _TakenByTimer()
            self.create_timer(self.p['take_period'], self.take_callback,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self.p['discovery_period'] > 0.0:
            self.create_timer(self.p['discovery_period'], self.discover,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.discover()

    def discover(self) -> list[str]:
        """Subscribe to topics not yet recorded; returns the newly added ones."""
        wanted = set(self.p['topics'])
        added = []
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self.p['exclude'] or (wanted and
                                                                     topic not in wanted):
                continue
            if len(types) != 1:
                self.get_logger().warning(f'not recording {topic}: several types {types}')
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only our own subscription is left: nobody to record
            msg_type = _import_type(types[0])
            self.writer.add_topic(topic, types[0],
                                  offered_qos_yaml([p.qos_profile for p in publishers]))
            self._subs[topic] = sub = self.create_subscription(
                msg_type, topic, self._recorder_of(topic), _qos_for(publishers), raw=True,
                callback_group=self._group)
            if self._group is not None:
                self._taken.append((sub, self.writer.writer_for(topic)))
            added.append(topic)
        return added

    def take_callback(self) -> None:
        """Take every message waiting in the timer's subscriptions; write them in the order
        they were received, at their reception time (ns, system clock)."""
        batch = []
        for sub, write in self._taken:
            take, msg_type = sub.handle.take_message, sub.msg_type
            while (taken := take(msg_type, True)) is not None:
                batch.append((taken[1]['received_timestamp'], write, taken[0]))
        batch.sort(key=_first)
        for log_time, write, data in batch:
            write(data, log_time)

    def _recorder_of(self, topic: str) -> Callable[[bytes], None]:
        """The subscription callback of `topic`: the CDR bytes at the node clock's time."""
        write, clock = self.writer.writer_for(topic), self.get_clock()

        def record(data: bytes) -> None:
            # clock.now looked up at each call: the in-process graph may replace it
            write(data, clock.now().nanoseconds)
        return record

    def close(self) -> None:
        if self._taken and not self.writer.closed:
            self.take_callback()            # what came since the last tick
        self.writer.close()

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def _first(item: tuple) -> int:
    return item[0]


def _import_type(type_name: str):
    pkg, name = _split_type(type_name)
    module = __import__(f'{pkg}.msg', fromlist=[name])
    return getattr(module, name)


def main(args: list[str] | None = None) -> int:
    """Console script: records until SIGINT/SIGTERM (destroy_node finishes the file), 0; 2 when
    a parameter is refused at start-up."""
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    sys.exit(main())
