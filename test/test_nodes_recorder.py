"""MCAP recording: what is published is what mcap_ros2 and rosbags read back, also after a
SIGINT or SIGTERM of a recorder process."""
import os
import signal
import subprocess
import sys
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap_ros2.reader import read_ros2_messages
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu

from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import stamp_from_ns
from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.recorder import RecorderNode, message_definition


def sample_messages(k):
    """One message of each type, with values that depend on k."""
    t = stamp_from_ns(1_000_000_000 + k * 10_000_000)
    imu = Imu()
    imu.header.stamp, imu.header.frame_id = t, 'base_link'
    imu.angular_velocity.z = 0.1 * k
    imu.linear_acceleration.z = 9.81 + k
    imu.orientation_covariance[0] = -1.0
    odom = Odometry()
    odom.header.stamp, odom.child_frame_id = t, 'base_link'
    odom.pose.pose.position.z = -0.5 * k
    odom.pose.pose.orientation.w = 1.0
    odom.twist.twist.linear.x = 0.25 * k
    p = FluidPressure(fluid_pressure=101325.0 + 100.0 * k, variance=4.0)
    p.header.stamp = t
    diag = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name='plant: status', message=f'tick {k}',
        values=[KeyValue(key='k', value=str(k))])])
    diag.header.stamp = t
    return {'/imu/data_raw': imu, '/odom': odom, '/pressure/static': p,
            '/diagnostics': diag, '/clock': Clock(clock=t)}


def check_decoded(topic, m, k):
    """m: a decoded message (mcap_ros2 or rosbags object) against sample_messages(k)."""
    want = sample_messages(k)[topic]
    if topic == '/imu/data_raw':
        assert m.linear_acceleration.z == want.linear_acceleration.z
        assert m.angular_velocity.z == want.angular_velocity.z
        assert m.header.frame_id == 'base_link' and m.orientation_covariance[0] == -1.0
        assert m.header.stamp.nanosec == want.header.stamp.nanosec
    elif topic == '/odom':
        assert m.pose.pose.position.z == want.pose.pose.position.z
        assert m.twist.twist.linear.x == want.twist.twist.linear.x
        assert m.child_frame_id == 'base_link'
    elif topic == '/pressure/static':
        assert m.fluid_pressure == want.fluid_pressure and m.variance == 4.0
    elif topic == '/diagnostics':
        s = m.status[0]
        assert s.message == f'tick {k}' and s.values[0].value == str(k)
        assert s.level in (DiagnosticStatus.WARN, 1)  # bytes in rclpy, int in readers
    elif topic == '/clock':
        assert m.clock.sec == want.clock.sec and m.clock.nanosec == want.clock.nanosec


class Talker(Node):
    def __init__(self, **kwargs):
        super().__init__('talker', **kwargs)
        profile = {'/imu/data_raw': qos.SENSOR_PUBLISHER, '/odom': qos.SENSOR_PUBLISHER,
                   '/pressure/static': qos_profile_sensor_data, '/diagnostics': qos.DIAGNOSTICS,
                   '/clock': qos.CLOCK_PUBLISHER}
        self.pubs = {t: self.create_publisher(type(m), t, profile[t])
                     for t, m in sample_messages(0).items()}

    def publish_all(self, k):
        for t, m in sample_messages(k).items():
            self.pubs[t].publish(m)


N = 5


def read_back(path):
    got = {}
    for m in read_ros2_messages(str(path)):
        got.setdefault(m.channel.topic, []).append(m.ros_msg)
    return got


def test_recorded_messages_read_back_with_mcap_ros2_and_rosbags(tmp_path):
    path = tmp_path / 'trial.mcap'
    with Graph() as g:
        talker = g.add(Talker)
        rec = g.add(RecorderNode, parameter_overrides=[
            Parameter('path', value=str(path)), Parameter('discovery_period', value=0.0)])
        rec.discover()
        g.wait_for_discovery()
        for k in range(N):
            talker.publish_all(k)
            g.spin_until_idle()
        assert rec.writer.message_count == 5 * N
        rec.close()
    got = read_back(path)
    assert sorted(got) == sorted(sample_messages(0))
    for topic, msgs in got.items():
        assert len(msgs) == N, topic
        for k, m in enumerate(msgs):
            check_decoded(topic, m, k)
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types['/odom'] == 'nav_msgs/msg/Odometry'
        assert types['/diagnostics'] == 'diagnostic_msgs/msg/DiagnosticArray'
        counts = {}
        for conn, _, raw in reader.messages():
            k = counts.get(conn.topic, 0)
            check_decoded(conn.topic, reader.deserialize(raw, conn.msgtype), k)
            counts[conn.topic] = k + 1
        assert counts == {t: N for t in sample_messages(0)}


def test_schema_carries_every_dependency():
    text = message_definition('nav_msgs/msg/Odometry')
    for dep in ['std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/PoseWithCovariance',
                'geometry_msgs/Point', 'geometry_msgs/Quaternion', 'geometry_msgs/Vector3']:
        assert text.count(f'MSG: {dep}\n') == 1, dep
    with pytest.raises(FileNotFoundError, match='nav_msgs/msg/Nope'):
        message_definition('nav_msgs/msg/Nope')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_interrupted_recorder_process_leaves_a_valid_file(tmp_path, sig):
    path = tmp_path / 'interrupted.mcap'
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'lancelet_ros.nodes.recorder', '--ros-args',
         '-p', f'path:={path}', '-p', 'discovery_period:=0.1'], env=env,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        with Graph() as g:
            talker = g.add(Talker)
            # the recorder subscribes once it has seen our publishers: wait for all five
            assert g.spin_until(lambda: all(p.get_subscription_count() >= 1
                                            for p in talker.pubs.values()), timeout=20.0), \
                'recorder process did not subscribe'
            # a best-effort reader must match the writer on its side too before a sample
            # reaches it, which no API shows from here: a second (matching takes ~10 ms)
            time.sleep(1.0)
            for k in range(N):
                talker.publish_all(k)
                g.spin_until(lambda: False, timeout=0.05)
            # the reliable topics are in the recorder's readers once acknowledged (the
            # best-effort ones went out with them); then a second for it to take them all
            for topic, pub in talker.pubs.items():
                assert pub.wait_for_all_acked(Duration(seconds=20.0)), topic
            time.sleep(1.0)
            proc.send_signal(sig)
            out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode in (0, -sig), out.decode(errors='replace')
    got = read_back(path)  # raises if the file was not finished
    for topic in sample_messages(0):
        msgs = got.get(topic, [])
        assert len(msgs) == N, f'{topic}: {len(msgs)} of {N} messages before the signal'
        for k, m in enumerate(msgs):
            check_decoded(topic, m, k)


# ---- the writer against mcap's own ----------------------------------------------------------

_TOPICS = [('/a', 'nav_msgs/msg/Odometry'), ('/b', 'sensor_msgs/msg/Imu'),
           ('/c', 'nav_msgs/msg/Odometry'), ('/clock', 'rosgraph_msgs/msg/Clock')]


def _script(seed, n=2000):
    """Topics added as the run goes, metadata in between, messages of random sizes at log
    times that repeat and jump."""
    import random
    rng = random.Random(seed)
    ops, live, t = [('topic', *_TOPICS[0])], 1, 0
    for i in range(n):
        r = rng.random()
        if r < 0.003 and live < len(_TOPICS):
            ops.append(('topic', *_TOPICS[live]))
            live += 1
        elif r < 0.006:
            ops.append(('meta', f'm{i}', {'k': str(i), 'x': 'y' * rng.randrange(50)}))
        else:
            t += rng.choice([0, 0, 5_000_000, 1])
            ops.append(('msg', _TOPICS[rng.randrange(live)][0],
                        rng.randbytes(rng.randrange(1, 400)), t))
    return ops


def _with_mcap_writer(path, ops, chunk_size, compression):
    """What the recorder wrote before its own writer: mcap.writer.Writer's calls."""
    from mcap.writer import CompressionType, Writer
    kinds = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
             'none': CompressionType.NONE}
    with open(path, 'wb') as f:
        w = Writer(f, chunk_size=chunk_size, compression=kinds[compression])
        w.start(profile='ros2', library='lancelet_ros recorder')
        schemas, channels, seq = {}, {}, {}
        for op in ops:
            if op[0] == 'topic':
                _, topic, type_name = op
                if type_name not in schemas:
                    schemas[type_name] = w.register_schema(
                        name=type_name, encoding='ros2msg',
                        data=message_definition(type_name).encode())
                channels[topic] = w.register_channel(topic=topic, message_encoding='cdr',
                                                     schema_id=schemas[type_name])
                seq[topic] = 0
            elif op[0] == 'meta':
                w.add_metadata(op[1], op[2])
            else:
                _, topic, data, t = op
                w.add_message(channel_id=channels[topic], log_time=t, data=data,
                              sequence=seq[topic], publish_time=t)
                seq[topic] += 1
        w.finish()


def _with_recorder_writer(path, ops, chunk_size, compression, per_topic):
    from lancelet_ros.nodes.recorder import McapWriter
    w = McapWriter(str(path), chunk_size, compression)
    writers = {}
    for op in ops:
        if op[0] == 'topic':
            w.add_topic(op[1], op[2])
            writers[op[1]] = w.writer_for(op[1])
        elif op[0] == 'meta':
            w.add_metadata(op[1], op[2])
        elif per_topic:
            writers[op[1]](op[2], op[3])
        else:
            w.write(op[1], op[2], op[3])
    count = w.message_count
    w.close()
    return count


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
@pytest.mark.parametrize('chunk_size', [1024, 50_000, 1 << 20])
def test_writer_writes_the_bytes_mcap_writes(tmp_path, compression, chunk_size):
    for seed in range(2):
        ops = _script(seed)
        _with_mcap_writer(tmp_path / 'mcap.mcap', ops, chunk_size, compression)
        want = (tmp_path / 'mcap.mcap').read_bytes()
        for per_topic in (True, False):
            n = _with_recorder_writer(tmp_path / 'ours.mcap', ops, chunk_size, compression,
                                      per_topic)
            assert n == sum(op[0] == 'msg' for op in ops)
            assert (tmp_path / 'ours.mcap').read_bytes() == want, (seed, per_topic)


@pytest.mark.parametrize('ops', [[], [('topic', '/a', 'nav_msgs/msg/Odometry')],
                                 [('meta', 'm', {'k': 'v'})]], ids=['empty', 'topic', 'meta'])
def test_writer_without_messages_writes_the_bytes_mcap_writes(tmp_path, ops):
    _with_mcap_writer(tmp_path / 'mcap.mcap', ops, 1 << 20, 'zstd')
    _with_recorder_writer(tmp_path / 'ours.mcap', ops, 1 << 20, 'zstd', True)
    assert (tmp_path / 'ours.mcap').read_bytes() == (tmp_path / 'mcap.mcap').read_bytes()


def test_writer_error_in_its_thread_is_raised_by_the_next_call(tmp_path):
    from lancelet_ros.nodes.recorder import McapWriter
    w = McapWriter(str(tmp_path / 'x.mcap'), chunk_size=1024)
    w.add_topic('/a', 'nav_msgs/msg/Odometry')
    write = w.writer_for('/a')
    w._file.close()               # the disk goes away: the worker's writes fail
    with pytest.raises(ValueError, match='closed file'):
        for k in range(200):
            write(bytes(100), k)
            time.sleep(0.001)
        w.close()
