"""interfaces/tf2_msgs, built by interfaces/build.sh from the rosidl wheels: its TFMessage is
Jazzy's, type hash and all, so tf2, RViz and rosbag2 of a ROS install take our /tf and
/tf_static (REP-2011: rmw matches and rosbag2 records by the RIHS01 hash)."""
import hashlib
import json
import os
import sys
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node

tf2_msgs = pytest.importorskip('tf2_msgs.msg', reason='tf2_msgs not built (interfaces/build.sh)')

# tf2_msgs/msg/TFMessage's hash in ROS 2 Jazzy: /opt/ros/jazzy/share/tf2_msgs/msg/TFMessage.json
# (tf2_msgs 0.36), the value every Jazzy graph advertises for /tf
JAZZY_TFMESSAGE = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
# Jazzy's TFMessage.msg, comments aside: one field
JAZZY_FIELDS = [('geometry_msgs/TransformStamped[]', 'transforms')]
NESTED_TYPE_UNBOUNDED_SEQUENCE = 145  # type_description_interfaces/FieldType: 1 + 144
HERE = os.path.dirname(os.path.abspath(__file__))


def _share(pkg: str, *parts: str) -> str:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        path = os.path.join(prefix, 'share', pkg, *parts)
        if os.path.exists(path):
            return path
    raise FileNotFoundError(f'share/{pkg}/{"/".join(parts)} in none of {prefixes + [sys.prefix]}')


def _generated(pkg: str, name: str) -> dict:
    with open(_share(pkg, 'msg', f'{name}.json')) as f:
        return json.load(f)


def _hashable(td: dict) -> dict:
    """A TypeDescription's fields in REP-2011's order, without default values."""
    return {'type_name': td['type_name'],
            'fields': [{'name': f['name'],
                        'type': {k: f['type'][k] for k in
                                 ('type_id', 'capacity', 'string_capacity', 'nested_type_name')}}
                       for f in td['fields']]}


def rihs01(type_description: dict, referenced: list[dict]) -> str:
    """REP-2011's RIHS01: sha256 of the JSON of the description and its references (sorted by
    name), default values removed, in the separators of the reference implementation."""
    doc = {'type_description': _hashable(type_description),
           'referenced_type_descriptions': [_hashable(t) for t in
                                            sorted(referenced, key=lambda t: t['type_name'])]}
    text = json.dumps(doc, ensure_ascii=True, allow_nan=False, separators=(', ', ': '))
    return 'RIHS01_' + hashlib.sha256(text.encode()).hexdigest()


def _jazzy_tfmessage_hash() -> str:
    """TFMessage's hash computed from Jazzy's definition and the wheels' geometry_msgs."""
    stamped = _generated('geometry_msgs', 'TransformStamped')['type_description_msg']
    (field_type, name), = JAZZY_FIELDS
    td = {'type_name': 'tf2_msgs/msg/TFMessage', 'fields': [{
        'name': name, 'default_value': '',
        'type': {'type_id': NESTED_TYPE_UNBOUNDED_SEQUENCE, 'capacity': 0, 'string_capacity': 0,
                 'nested_type_name': 'geometry_msgs/msg/TransformStamped'}}]}
    assert field_type == 'geometry_msgs/TransformStamped[]'
    return rihs01(td, [stamped['type_description']] + stamped['referenced_type_descriptions'])


def test_the_hash_function_is_rep_2011s():
    # against hashes the wheels' own build wrote, for a nested type and a leaf
    for pkg, name in (('geometry_msgs', 'TransformStamped'), ('builtin_interfaces', 'Time')):
        gen = _generated(pkg, name)
        td = gen['type_description_msg']
        assert rihs01(td['type_description'], td['referenced_type_descriptions']) == \
            gen['type_hashes'][0]['hash_string'], f'{pkg}/{name}'


def test_jazzys_definition_hashes_to_jazzys_value():
    assert _jazzy_tfmessage_hash() == JAZZY_TFMESSAGE


def test_our_definition_is_jazzys():
    with open(os.path.join(HERE, '..', 'interfaces', 'tf2_msgs', 'msg', 'TFMessage.msg')) as f:
        lines = [ln.split('#', 1)[0].split() for ln in f]
    assert [tuple(ln) for ln in lines if ln] == JAZZY_FIELDS


def test_the_built_package_has_jazzys_hash():
    gen = _generated('tf2_msgs', 'TFMessage')
    hashes = {h['type_name']: h['hash_string'] for h in gen['type_hashes']}
    assert hashes['tf2_msgs/msg/TFMessage'] == JAZZY_TFMESSAGE
    # and its references are the wheels' (so a geometry_msgs of another release shows here)
    stamped = _generated('geometry_msgs', 'TransformStamped')['type_hashes'][0]
    assert hashes[stamped['type_name']] == stamped['hash_string']


def test_a_tf_publisher_advertises_jazzys_hash():
    # what rmw puts on the wire (USER_DATA typehash=...) and `ros2 topic info -v` shows
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node('tf_hash_probe', context=ctx)
    try:
        node.create_publisher(tf2_msgs.TFMessage, 'tf_hash_probe/tf', 1)
        deadline = time.monotonic() + 5.0
        while not (infos := node.get_publishers_info_by_topic('/tf_hash_probe/tf')) and \
                time.monotonic() < deadline:
            time.sleep(0.05)
        assert [str(i.topic_type_hash) for i in infos] == [JAZZY_TFMESSAGE]
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
