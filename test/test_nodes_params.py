"""Parameter tables: defaults from YAML, --params-file, and refusal of bad values with names."""
import math
import os

import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from lancelet_ros.nodes.params import (
    COMMON_PARAMS,
    ParamSpec,
    check_value,
    declare_parameters,
    load_node_yaml,
)
from lancelet_ros.paths import config_path

TABLE = [
    ParamSpec('rate', 50.0, 'loop rate (Hz)', range=(1.0, 500.0), read_only=True),
    ParamSpec('gain', 0.02, 'filter gain (1)', range=(0.0, 1.0)),
    ParamSpec('jets', 4, 'number of jets', range=(3, 4), read_only=True),
    ParamSpec('interface', 'virtual', 'python-can interface',
              choices=('virtual', 'socketcan')),
    ParamSpec('bias', [0.0, 0.0, 0.0], 'gyro bias (rad/s)', range=(-1.0, 1.0)),
    ParamSpec('topics', [], 'topics', item_type=str),
]


@pytest.fixture
def context():
    c = Context()
    rclpy.init(context=c)
    yield c
    rclpy.try_shutdown(context=c)


def make(context, tmp_path, params=None, name='lancelet_test', **node_kwargs):
    path = None
    if params is not None:
        path = str(tmp_path / f'{name}.yaml')
        with open(path, 'w') as f:
            yaml.safe_dump({name: {'ros__parameters': params}}, f)
    node = Node(name, context=context, **node_kwargs)
    try:
        values = declare_parameters(node, TABLE, params_file=path)
    except Exception:
        node.destroy_node()
        raise
    return node, values


def test_defaults_then_file_values(context, tmp_path):
    node, p = make(context, tmp_path, {'gain': 0.1, 'jets': 3, 'bias': [0, 0.01, 0]})
    try:
        assert p['rate'] == 50.0 and p['interface'] == 'virtual' and p['topics'] == []
        assert p['gain'] == 0.1 and p['jets'] == 3
        assert p['bias'] == [0.0, 0.01, 0.0]  # YAML ints taken as the floats they mean
        d = node.describe_parameter('gain')
        assert d.description == 'filter gain (1)'
        assert d.floating_point_range[0].to_value == 1.0
        assert node.describe_parameter('rate').read_only
    finally:
        node.destroy_node()


@pytest.mark.parametrize('params, words', [
    ({'gain': 1.5}, ['gain', '1.5', 'outside']),
    ({'gain': float('nan')}, ['gain', 'nan', 'finite']),
    ({'gain': 'high'}, ['gain', 'high', 'type']),
    ({'jets': 5}, ['jets', '5']),
    ({'interface': 'udp_multicast'}, ['interface', 'udp_multicast']),
    ({'bias': [0.0, 2.0, 0.0]}, ['bias', 'outside']),
    ({'gian': 0.1}, ['gian', 'unknown']),
])
def test_bad_file_value_names_parameter_and_value(context, tmp_path, params, words):
    with pytest.raises(ValueError) as e:
        make(context, tmp_path, params)
    for w in words:
        assert w in str(e.value)


def test_bad_override_is_refused_at_startup(context, tmp_path):
    with pytest.raises(ValueError, match='rate'):
        make(context, tmp_path, parameter_overrides=[Parameter('rate', value=1000.0)])
    with pytest.raises(ValueError, match='gain'):
        make(context, tmp_path, parameter_overrides=[Parameter('gain', value=math.inf)])


def test_ros_args_params_file_overrides_defaults(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('lancelet_cli:\n  ros__parameters:\n    gain: 0.3\n    jets: 3\n')
    c = Context()
    rclpy.init(args=['--ros-args', '--params-file', str(path)], context=c)
    try:
        node = Node('lancelet_cli', context=c)
        p = declare_parameters(node, TABLE)
        assert p['gain'] == 0.3 and p['jets'] == 3
        node.destroy_node()
        path.write_text('lancelet_cli:\n  ros__parameters:\n    gain: 3.0\n')
    finally:
        rclpy.try_shutdown(context=c)
    c = Context()
    rclpy.init(args=['--ros-args', '--params-file', str(path)], context=c)
    try:
        node = Node('lancelet_cli', context=c)
        with pytest.raises(ValueError, match='gain'):
            declare_parameters(node, TABLE)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=c)


def _ros_context(monkeypatch, argv):
    """A context initialised from `argv` as a console node's is (rclpy.init reads sys.argv)."""
    monkeypatch.setattr('sys.argv', ['lancelet_test', *argv])
    c = Context()
    rclpy.init(args=list(__import__('sys').argv), context=c)
    return c


def test_user_params_file_is_as_strict_as_the_packages(tmp_path, monkeypatch):
    # rclpy ignores a key no node declares; a typo in the user's file is an error naming both
    user = tmp_path / 'mine.yaml'
    user.write_text('/**:\n  ros__parameters:\n    gian: 0.3\n')
    c = _ros_context(monkeypatch, ['--ros-args', '--params-file', str(user)])
    try:
        node = Node('lancelet_cli', context=c)
        with pytest.raises(ValueError, match="'gian'") as e:
            declare_parameters(node, TABLE)
        assert str(user) in str(e.value) and 'lancelet_cli' in str(e.value)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=c)
    # an undeclared -p is refused too, said to come from the command line
    c = _ros_context(monkeypatch, ['--ros-args', '-p', 'jest:=3'])
    try:
        node = Node('lancelet_cli', context=c)
        with pytest.raises(ValueError, match="'jest' \\(from the command line"):
            declare_parameters(node, TABLE)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=c)


def test_bad_value_in_user_params_file_names_the_file(tmp_path, monkeypatch):
    user = tmp_path / 'mine.yaml'
    user.write_text('lancelet_cli:\n  ros__parameters:\n    gain: 3.0\n')
    c = _ros_context(monkeypatch, ['--ros-args', '--params-file', str(user)])
    try:
        node = Node('lancelet_cli', context=c)
        with pytest.raises(ValueError, match='gain') as e:
            declare_parameters(node, TABLE)
        assert str(user) in str(e.value) and 'outside the range [0.0, 1.0]' in str(e.value)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=c)


@pytest.mark.parametrize('source', ['-p', 'file', 'overrides'])
def test_integer_for_a_double_is_accepted_from_every_source(tmp_path, monkeypatch, source):
    # `-p gain:=1`, `gain: 1` in a user's file and Parameter('gain', 1) all mean the double 1.0,
    # as the package's own file already did; an int list for a double list likewise
    user = tmp_path / 'mine.yaml'
    user.write_text('lancelet_cli:\n  ros__parameters:\n    gain: 1\n    bias: [0, 1, 0]\n')
    argv = {'-p': ['--ros-args', '-p', 'gain:=1', '-p', 'bias:=[0, 1, 0]'],
            'file': ['--ros-args', '--params-file', str(user)], 'overrides': []}[source]
    kwargs = {}
    if source == 'overrides':
        kwargs['parameter_overrides'] = [Parameter('gain', value=1),
                                         Parameter('bias', value=[0, 1, 0])]
    c = _ros_context(monkeypatch, argv)
    try:
        node = Node('lancelet_cli', context=c, **kwargs)
        p = declare_parameters(node, TABLE)
        assert p['gain'] == 1.0 and isinstance(p['gain'], float)
        assert p['bias'] == [0.0, 1.0, 0.0] and all(isinstance(x, float) for x in p['bias'])
        assert node.get_parameter('gain').type_ == Parameter.Type.DOUBLE
        # and the parameter stays a double for later changes (an int is not one)
        assert node.set_parameters([Parameter('gain', value=0.5)])[0].successful
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=c)


def test_console_node_with_a_typo_in_its_params_file_exits_2_naming_file_and_key(tmp_path):
    import subprocess
    import sys
    user = tmp_path / 'rec.yaml'
    user.write_text('recorder:\n  ros__parameters:\n    chunk_sise: 4096\n')
    proc = subprocess.run(
        [sys.executable, '-m', 'lancelet_ros.nodes.recorder', '--ros-args', '--params-file',
         str(user), '-p', f'path:={tmp_path / "r.mcap"}'],
        capture_output=True, text=True, timeout=60, check=False,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
    assert proc.returncode == 2, proc.stderr
    assert 'chunk_sise' in proc.stderr and str(user) in proc.stderr


def test_later_changes_are_validated(context, tmp_path):
    node, p = make(context, tmp_path)
    try:
        ok, = node.set_parameters([Parameter('gain', value=0.5)])
        assert ok.successful and p['gain'] == 0.5
        bad, = node.set_parameters([Parameter('gain', value=-0.1)])
        assert not bad.successful and 'gain' in bad.reason
        assert p['gain'] == 0.5 and node.get_parameter('gain').value == 0.5
        bad, = node.set_parameters([Parameter('interface', value='slcan')])
        assert not bad.successful and 'interface' in bad.reason
        ro, = node.set_parameters([Parameter('rate', value=100.0)])
        assert not ro.successful and p['rate'] == 50.0  # structure is read-only
    finally:
        node.destroy_node()


def test_table_itself_is_checked():
    with pytest.raises(ValueError, match='default'):
        ParamSpec('gain', 2.0, 'gain', range=(0.0, 1.0))
    with pytest.raises(ValueError, match='item_type'):
        ParamSpec('topics', [], 'topics')
    assert check_value(TABLE[0], 50) is None  # an int is a valid float value
    assert check_value(TABLE[2], 3.0) is not None  # a float is not an int


def test_shipped_node_files_have_the_ros_layout():
    folder = config_path('nodes')
    files = sorted(f for f in os.listdir(folder) if f.endswith('.yaml'))
    for name in ['plant_node', 'sensor_board_node', 'estimator_node', 'main_control_node',
                 'motor_driver_node', 'recorder']:
        assert f'{name}.yaml' in files
    for f in files:
        node = f[:-len('.yaml')]
        values = load_node_yaml(node)
        assert values, f'{f}: no ros__parameters for {node}'
    common = {s.name for s in COMMON_PARAMS}
    for f in files:
        if f != 'recorder.yaml':
            assert common <= set(load_node_yaml(f[:-len('.yaml')]))
