"""Record every topic of the graph to a ROS 2 MCAP file (what `ros2 bag record` would write).

Profile `ros2`, schemas `ros2msg` (the message definition with every dependency appended,
rosbag2's layout, built from share/<pkg>/msg/*.msg), messages `cdr` exactly as they came off the
wire (raw subscriptions: nothing is deserialized). The file is written in chunks as it goes, so
memory stays bounded; `close()` writes the summary, and the console entry point closes the file
on SIGINT and SIGTERM, so an interrupted recording opens with everything up to the signal.

    python -m lancelet_ros.nodes.recorder --ros-args -p path:=run.mcap
"""
from __future__ import annotations

import os
import re
import sys

from mcap.writer import CompressionType, Writer
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from lancelet_ros.nodes.params import ParamSpec, declare_parameters
from lancelet_ros.nodes.run import run_node

_SEPARATOR = '=' * 80
_BUILTINS = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
             'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
_COMPRESSION = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
                'lz4': CompressionType.LZ4}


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


class McapWriter:
    """A ROS 2 MCAP file: one channel per topic, CDR payloads, chunked and streamed."""

    def __init__(self, path: str, chunk_size: int = 1 << 20, compression: str = 'zstd'):
        if compression not in _COMPRESSION:
            raise ValueError(f'compression must be one of {", ".join(_COMPRESSION)}, '
                             f'got {compression!r}')
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.path = path
        self._file = open(path, 'wb')  # noqa: SIM115 - open for the recorder's lifetime
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=_COMPRESSION[compression])
        self._writer.start(profile='ros2', library='lancelet_ros recorder')
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self.message_count = 0
        self.closed = False

    def add_topic(self, topic: str, type_name: str, qos_yaml: str = '') -> int:
        """Register `topic` of `type_name` ('pkg/msg/Name'); returns its channel id."""
        if topic in self._channels:
            return self._channels[topic]
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding='ros2msg',
                data=message_definition(type_name).encode())
        metadata = {'offered_qos_profiles': qos_yaml} if qos_yaml else {}
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding='cdr', schema_id=self._schemas[type_name],
            metadata=metadata)
        self._sequence[topic] = 0
        return self._channels[topic]

    @property
    def topics(self) -> list[str]:
        return list(self._channels)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (string keys and values), e.g. what made the recording."""
        if not self.closed:
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message of a registered topic."""
        if self.closed:
            return
        self._writer.add_message(channel_id=self._channels[topic], log_time=int(log_time_ns),
                                 data=bytes(data), sequence=self._sequence[topic],
                                 publish_time=int(log_time_ns if publish_time_ns is None
                                                  else publish_time_ns))
        self._sequence[topic] += 1
        self.message_count += 1

    def close(self) -> None:
        """Write the last chunk and the summary (idempotent)."""
        if self.closed:
            return
        self.closed = True
        self._writer.finish()
        self._file.close()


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
]


class RecorderNode(Node):
    """Subscribes (raw) to every topic it discovers and writes it to an McapWriter.

    Log times are the node's clock at reception (sim time on sim time), as rosbag2 does.
    """

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        self.p = declare_parameters(self, PARAMS)
        self.writer = McapWriter(self.p['path'], self.p['chunk_size'], self.p['compression'])
        self._subs = {}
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
            self.writer.add_topic(topic, types[0])
            self._subs[topic] = self.create_subscription(
                msg_type, topic, lambda data, t=topic: self._record(t, data),
                _qos_for(publishers), raw=True)
            added.append(topic)
        return added

    def _record(self, topic: str, data: bytes) -> None:
        self.writer.write(topic, data, self.get_clock().now().nanoseconds)

    def close(self) -> None:
        self.writer.close()

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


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
