"""Recordings read by field (trials.mcap_columns) give what decoding every message gives."""
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from lancelet_ros.cli.main import main as lancelet
from lancelet_ros.trials import recording as R
from lancelet_ros.trials.mcap_columns import RecordingColumns, Unindexed, cdr_layout, parse_schema


@pytest.fixture(scope='module')
def sim_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim')
    assert lancelet(['sim', '--duration', '3', '--out', str(out), '--quiet']) == 0
    return out / 'trial.mcap'


def _decoded(path):
    """{topic: [decoded message]} by mcap_ros2, in log-time order."""
    out = {}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append(msg)
    return out


def _at(msg, path):
    for part in path.split('.'):
        name, _, index = part.partition('[')
        msg = getattr(msg, name)
        if index:
            msg = msg[int(index[:-1])]
    return msg


def test_every_field_of_every_topic_is_the_decoded_value(sim_run):
    decoded = _decoded(sim_run)
    columns = RecordingColumns(str(sim_run), list(decoded))
    checked = 0
    for topic, msgs in decoded.items():
        assert columns.count(topic) == len(msgs) > 0, topic
        for members, layout in columns._groups(topic):
            for path, (offset, dtype, count) in layout.fields.items():
                i = int(members[0])
                if dtype == 'S':          # a string: its bytes, without the NUL
                    data = columns.message(topic, i)
                    assert data[offset:offset + count - 1].decode() == _at(msgs[i], path)
                    continue
                if topic == '/diagnostics':
                    continue              # layouts vary message by message: the parser below
                got = columns.field(topic, path)
                # mcap_ros2 gives a uint8[] as bytes
                want = np.array([list(v) if isinstance(v, bytes) else v
                                 for v in (_at(m, path) for m in msgs)])
                np.testing.assert_array_equal(got.reshape(want.shape), want,
                                              err_msg=f'{topic} {path}')
                checked += 1
    assert checked > 100
    for i, msg in enumerate(decoded['/diagnostics']):
        stamp, statuses = R._diagnostic_statuses(columns.message('/diagnostics', i))
        assert stamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert statuses == [(s.name, [(kv.key, kv.value) for kv in s.values])
                            for s in msg.status]


def _same_arrays(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if k == 'control':
            assert a[k] == b[k]
            continue
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert x.tobytes() == y.tobytes(), k        # bit for bit, signs of zero included


def test_recorded_arrays_by_field_are_the_decoded_ones_bit_for_bit(sim_run):
    t0 = int(R.read_metadata(str(sim_run))['t0_ns'])
    jets = ['jet1', 'jet2', 'jet3', 'jet4']
    by_field = R._arrays_from_columns(RecordingColumns(str(sim_run), R.TOPICS), t0, jets)
    decoded = R._arrays_from_messages(R.read_recording(str(sim_run), R.TOPICS), t0, jets)
    _same_arrays(by_field, decoded)
    assert len(by_field['truth_t']) > 200 and by_field['control']
    _same_arrays(R.recorded_arrays(str(sim_run), t0, jets), decoded)


def test_a_file_without_message_indexes_is_decoded_instead(sim_run, tmp_path):
    from mcap.writer import IndexType, Writer
    plain = tmp_path / 'no_index.mcap'
    with open(sim_run, 'rb') as f, open(plain, 'wb') as g:
        reader = make_reader(f)
        w = Writer(g, index_types=IndexType.CHUNK)
        w.start(profile='ros2', library='test')
        summary = reader.get_summary()
        ids = {}
        for s in summary.schemas.values():
            ids[s.id] = w.register_schema(s.name, s.encoding, s.data)
        chans = {c.id: w.register_channel(c.topic, c.message_encoding, ids[c.schema_id])
                 for c in summary.channels.values()}
        for _, c, m in reader.iter_messages():
            w.add_message(chans[c.id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    with pytest.raises(Unindexed, match='messages indexed'):
        RecordingColumns(str(plain), R.TOPICS)
    t0 = int(R.read_metadata(str(sim_run))['t0_ns'])
    jets = ['jet1', 'jet2', 'jet3', 'jet4']
    _same_arrays(R.recorded_arrays(str(plain), t0, jets),
                 R.recorded_arrays(str(sim_run), t0, jets))


def test_messages_of_different_layouts_are_read_each_with_its_own(tmp_path):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from lancelet_ros.nodes.recorder import McapWriter
    path = tmp_path / 'joints.mcap'
    w = McapWriter(str(path), chunk_size=2048)
    w.add_topic('/j', 'sensor_msgs/msg/JointState')
    w.add_topic('/k', 'sensor_msgs/msg/JointState')
    rng = np.random.default_rng(0)
    want, frames = [], []
    for k in range(300):
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = k, 7 * k
        msg.header.frame_id = 'f' * int(rng.integers(0, 9))       # moves every offset after
        msg.name = ['a' * int(rng.integers(1, 5)), 'bb']
        msg.effort = rng.normal(size=2).tolist()
        want.append(msg.effort)
        frames.append(msg.header.frame_id)
        w.write('/j', serialize_message(msg), k)
        msg.effort = rng.normal(size=int(rng.integers(1, 4))).tolist()   # lengths vary
        w.write('/k', serialize_message(msg), k)
    w.close()
    columns = RecordingColumns(str(path), ['/j', '/k'])
    assert len(columns._groups('/j')) > 5
    np.testing.assert_array_equal(columns.field('/j', 'effort'), np.array(want))
    np.testing.assert_array_equal(columns.stamps('/j'),
                                  np.arange(300) * 10**9 + 7 * np.arange(300))
    with pytest.raises(Unindexed, match='sequences of different lengths'):
        columns.field('/k', 'effort')


def test_schema_parsing_and_layout_of_a_nested_message():
    schemas = parse_schema('pkg/msg/Outer', '''int8 a
float64 b   # aligned to 8 after a
string s
Inner[2] pair
uint16[] seq
int32 K=5
================================================================================
MSG: pkg/Inner
uint8 c
float32 d
''')
    assert schemas['pkg/Outer'][3] == ('pkg/Inner', 'pair', ('fixed', 2))
    data = (bytes(4) + bytes([1]) + bytes(7) + bytes(8)         # header, a, pad, b
            + (3).to_bytes(4, 'little') + b'hi\0'                 # s
            + bytes([2]) + bytes(4) + bytes([3]) + bytes(3) + bytes(4)   # c, d, c, pad, d
            + (2).to_bytes(4, 'little') + bytes(4))               # seq of two uint16
    layout = cdr_layout(schemas, 'pkg/Outer', data)
    assert layout.fields['a'] == (4, 'i1', None)
    assert layout.fields['b'] == (12, '<f8', None)
    assert layout.fields['s'] == (24, 'S', 3)
    assert layout.fields['pair[0].c'] == (27, 'u1', None)
    assert layout.fields['pair[0].d'] == (28, '<f4', None)
    assert layout.fields['pair[1].c'] == (32, 'u1', None)
    assert layout.fields['pair[1].d'] == (36, '<f4', None)
    assert layout.fields['seq'] == (44, '<u2', 2)
    assert layout.prefixes == [20, 40] and layout.size == len(data) == 48
    assert 'K' not in layout.fields
