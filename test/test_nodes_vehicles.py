"""Two vehicles in one ROS domain, the vehicle's TF tree and hull marker, REP-2003 QoS, and the
recording's /tf_static and QoS metadata.

Two namespaced stacks (`/auv1`, `/auv2`) share one in-process graph (one lock step drives both
plants) and so one DDS domain: every topic, frame id, /diagnostics name and hardware_id stays
the vehicle's own, and each estimator follows its own plant."""
import math

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import FluidPressure, Imu
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker

from lancelet_ros.model.hull import HullGeometry
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import ns_from_stamp
from lancelet_ros.nodes.frames import prefix_of
from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.stack import build_stack
from lancelet_ros.paths import vehicle_path

VEHICLE = load_vehicle(vehicle_path('lancelet_4jet'))
DEPTHS = {'auv1': 1.0, 'auv2': 3.0}


class Probe(Node):
    """Listens to both vehicles: sensor topics with default QoS (reliable, depth 10, what a
    plain rclpy script or robot_localization asks for), latched topics as latched."""

    def __init__(self, **kwargs):
        super().__init__('probe', **kwargs)
        self.got = {}
        default_qos = QoSProfile(depth=10)
        for v in DEPTHS:
            for topic, mtype in ((f'/{v}/imu/data_raw', Imu), (f'/{v}/estimate/odom', Odometry),
                                 (f'/{v}/truth/odom', Odometry),
                                 (f'/{v}/pressure/static', FluidPressure)):
                self.got[topic] = []
                self.create_subscription(mtype, topic, self.got[topic].append, default_qos)
        self.diags = []
        self.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append,
                                 qos.DIAGNOSTICS)
        self.tf = []
        # tf2's static listener: transient local with room for every vehicle's publisher
        self.create_subscription(TFMessage, '/tf_static', self.tf.append, QoSProfile(
            depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.markers = {}
        for v in DEPTHS:
            self.create_subscription(Marker, f'/{v}/vehicle/marker',
                                     lambda m, v=v: self.markers.setdefault(v, m), qos.LATCHED)


@pytest.fixture(scope='module')
def two_vehicles():
    with Graph() as g:
        stacks = {v: build_stack(g, mission='', namespace=f'/{v}',
                                 overrides={'plant_node': {'initial_depth': d}})
                  for v, d in DEPTHS.items()}
        # one driver steps both plants in lock step (the second build_stack replaced the first)
        p1, p2 = stacks['auv1'].plant, stacks['auv2'].plant

        def step_both(t_ns):
            p1.step(t_ns)
            p2.step(t_ns)
        g.set_driver(p1, step_both, p1.dt)
        probe = g.add(Probe)
        g.wait_for_discovery()
        g.run(3.0)
        yield stacks, probe


def test_frame_prefix_from_namespace_or_parameter():
    assert prefix_of('', '/') == '' and prefix_of('', '/auv1') == 'auv1/'
    assert prefix_of('', '/fleet/auv1/') == 'fleet/auv1/'
    assert prefix_of('boat', '/auv1') == 'boat/' and prefix_of('boat/', '/') == 'boat/'
    with pytest.raises(ValueError, match="'/abs'"):
        prefix_of('/abs', '/')


def test_each_vehicle_sees_only_its_own_data(two_vehicles):
    stacks, probe = two_vehicles
    for v, depth in DEPTHS.items():
        other = next(o for o in DEPTHS if o != v)
        # default-QoS subscribers connect to the sensor and estimate publishers (REP-2003)
        imu, est = probe.got[f'/{v}/imu/data_raw'], probe.got[f'/{v}/estimate/odom']
        assert len(imu) > 200 and len(est) > 200
        assert {m.header.frame_id for m in imu} == {f'{v}/imu_link'}
        assert {(m.header.frame_id, m.child_frame_id) for m in est} == {(f'{v}/odom',
                                                                          f'{v}/base_link')}
        truth = probe.got[f'/{v}/truth/odom']
        assert {(m.header.frame_id, m.child_frame_id) for m in truth} == {
            (f'{v}/odom', f'{v}/base_link_truth')}
        assert {m.header.frame_id for m in probe.got[f'/{v}/pressure/static']} == {
            f'{v}/static_port_link'}
        # each estimator follows its own plant (1 m and 3 m apart: a crossed pressure topic
        # would pull it towards the other's depth)
        est_depth = -est[-1].pose.pose.position.z
        true_depth = -truth[-1].pose.pose.position.z
        assert abs(true_depth - depth) < 0.5
        assert abs(est_depth - true_depth) < 0.1, (v, est_depth, true_depth)
        assert abs(est_depth - DEPTHS[other]) > 1.5
        # one vehicle's CAN stays its own: its board received the command frames its own
        # driver sent (within the frames in flight at the end), not the sum of both drivers'
        s = stacks[v]
        count = s.motor_driver.driver.count
        sent = count('tx_commands') + count('tx_repeats') + count('tx_zero_commands')
        assert sent > 100
        assert abs(s.plant._rx_commands - sent) <= 2, (v, s.plant._rx_commands, sent)


def test_diagnostics_names_and_hardware_ids_are_per_vehicle(two_vehicles):
    _, probe = two_vehicles
    statuses = {(s.name, s.hardware_id) for a in probe.diags for s in a.status}
    by_vehicle = {v: {(n, h) for n, h in statuses if n.startswith(f'{v}/')} for v in DEPTHS}
    assert statuses == by_vehicle['auv1'] | by_vehicle['auv2'], 'a status without a vehicle'
    for v, own in by_vehicle.items():
        names = {n.split(': ')[0] for n, _ in own}
        assert names == {f'{v}/{n}' for n in ('plant_node', 'sensor_board_node',
                                             'estimator_node', 'main_control_node',
                                             'motor_driver_node')}
        assert all(h.startswith(f'{v}/') for _, h in own)
        assert {h for _, h in own} >= {f'{v}/main_board', f'{v}/sensor_board',
                                       f'{v}/motor_board'}
    names1 = {n.split('/', 1)[1] for n, _ in by_vehicle['auv1']}
    names2 = {n.split('/', 1)[1] for n, _ in by_vehicle['auv2']}
    assert names1 == names2     # the same tasks, told apart only by the vehicle


def test_tf_static_places_each_sensor_frame_from_the_vehicle_file(two_vehicles):
    _, probe = two_vehicles
    transforms = {t.child_frame_id: t for m in probe.tf for t in m.transforms}
    s = VEHICLE.sensors
    want = {'imu_link': s['accelerometer'].get('position', [0.0, 0.0, 0.0]),
            'static_port_link': s['static_port']['position'],
            'pitot_port_link': s['pitot_port']['position']}
    assert set(transforms) == {f'{v}/{c}' for v in DEPTHS for c in want}
    for v in DEPTHS:
        for child, r in want.items():
            t = transforms[f'{v}/{child}']
            assert t.header.frame_id == f'{v}/base_link'
            tr, q = t.transform.translation, t.transform.rotation
            np.testing.assert_allclose([tr.x, tr.y, tr.z], r, atol=1e-12)
            assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)


def test_hull_marker_is_latched_and_has_the_hulls_shape(two_vehicles):
    _, probe = two_vehicles
    geom = HullGeometry(VEHICLE.hull)
    for v in DEPTHS:
        m = probe.markers[v]
        assert m.header.frame_id == f'{v}/base_link' and m.type == Marker.TRIANGLE_LIST
        p = np.array([(q.x, q.y, q.z) for q in m.points])
        assert len(p) % 3 == 0 and len(p) > 1000
        # the mesh spans the hull from tail to nose, and every vertex lies on the profile
        assert p[:, 0].max() == pytest.approx(geom.x_nose)
        assert p[:, 0].min() == pytest.approx(geom.x_tail)
        r = np.hypot(p[:, 1], p[:, 2])
        np.testing.assert_allclose(r, geom.radius(p[:, 0]), atol=1e-9)
        assert r.max() == pytest.approx(VEHICLE.hull.d / 2)


def test_surface_triangles_enclose_the_hulls_volume():
    geom = HullGeometry(VEHICLE.hull)
    tris = geom.surface_triangles(n_x=200, n_around=64)
    # divergence theorem: V = sum over faces of (a . (b x c)) / 6 for an outward mesh
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    volume = np.einsum('ij,ij->i', a, np.cross(b, c)).sum() / 6.0
    assert volume == pytest.approx(geom.volume, rel=2e-3)
    with pytest.raises(ValueError, match='n_around'):
        geom.surface_triangles(n_around=2)


def test_recording_has_tf_static_and_rosbag2_qos_metadata(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path = tmp_path / 'run.mcap'
    with Graph() as g:
        build_stack(g, mission='', record=str(path))
        g.run(0.5)
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        channels = reader.get_summary().channels
        by_topic = {c.topic: c for c in channels.values()}
        got_tf = [m for _, _, _, m in reader.iter_decoded_messages(topics=['/tf_static'])]
    assert '/tf_static' in by_topic and '/vehicle/marker' in by_topic
    # (/tf_static is one topic for every vehicle: other stacks of this domain may be in it)
    children = {t.child_frame_id: t.header.frame_id for m in got_tf for t in m.transforms}
    assert {c: children.get(c) for c in ('imu_link', 'static_port_link',
                                         'pitot_port_link')} == dict.fromkeys(
        ('imu_link', 'static_port_link', 'pitot_port_link'), 'base_link')
    for topic, c in by_topic.items():
        profiles = yaml.safe_load(c.metadata['offered_qos_profiles'])
        assert isinstance(profiles, list) and profiles, topic
        for p in profiles:
            assert p['reliability'] in ('reliable', 'best_effort'), (topic, p)
            assert p['durability'] in ('volatile', 'transient_local'), (topic, p)
            assert p['history'] in ('keep_last', 'keep_all', 'unknown', 'system_default')
            assert set(p['deadline']) == {'sec', 'nsec'}
    latched = yaml.safe_load(by_topic['/tf_static'].metadata['offered_qos_profiles'])
    assert {p['durability'] for p in latched} == {'transient_local'}
    sensor = yaml.safe_load(by_topic['/imu/data_raw'].metadata['offered_qos_profiles'])
    assert [p['reliability'] for p in sensor] == ['reliable']
    assert math.isfinite(ns_from_stamp(got_tf[0].transforms[0].header.stamp))
