"""use_sim_time in a node's params file: a node started by hand beside plant_node is on sim time."""
import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from lancelet_ros.nodes.params import ParamSpec, declare_parameters, load_node_yaml

TABLE = [ParamSpec('rate', 50.0, 'loop rate (Hz)', range=(1.0, 500.0))]
ONBOARD = ('sensor_board_node', 'estimator_node', 'main_control_node', 'motor_driver_node')


@pytest.fixture
def context():
    c = Context()
    rclpy.init(context=c)
    yield c
    rclpy.try_shutdown(context=c)


def _node(context, tmp_path, params, **kwargs):
    path = tmp_path / 'lancelet_test.yaml'
    path.write_text(yaml.safe_dump({'lancelet_test': {'ros__parameters': params}}))
    node = Node('lancelet_test', context=context, **kwargs)
    try:
        declare_parameters(node, TABLE, params_file=str(path))
    except Exception:
        node.destroy_node()
        raise
    return node


def test_file_puts_the_node_on_sim_time(context, tmp_path):
    node = _node(context, tmp_path, {'use_sim_time': True, 'rate': 10.0})
    try:
        assert node.get_parameter('use_sim_time').value is True
        # the clock follows /clock: no /clock yet, so it reads zero, not the wall clock
        assert node.get_clock().ros_time_is_active
        assert node.get_clock().now().nanoseconds == 0
    finally:
        node.destroy_node()


def test_overrides_win_over_the_file(context, tmp_path):
    node = _node(context, tmp_path, {'use_sim_time': True},
                 parameter_overrides=[Parameter('use_sim_time', value=False)])
    try:
        assert node.get_parameter('use_sim_time').value is False
        assert not node.get_clock().ros_time_is_active
    finally:
        node.destroy_node()


def test_command_line_wins_over_the_file(tmp_path):
    c = Context()
    rclpy.init(context=c, args=['--ros-args', '-p', 'use_sim_time:=false'])
    try:
        node = _node(c, tmp_path, {'use_sim_time': True})
        try:
            assert node.get_parameter('use_sim_time').value is False
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=c)


def test_a_non_bool_names_the_key_and_the_file(context, tmp_path):
    with pytest.raises(ValueError, match=r"'use_sim_time'.*'yes'.*lancelet_test.yaml.*bool"):
        _node(context, tmp_path, {'use_sim_time': 'yes'})


def test_shipped_files_put_the_onboard_nodes_on_sim_time():
    for name in ONBOARD:
        assert load_node_yaml(name).get('use_sim_time') is True, name
    # plant_node owns sim time (drive sim) or follows a clock it is given (drive clock)
    assert 'use_sim_time' not in load_node_yaml('plant_node')
