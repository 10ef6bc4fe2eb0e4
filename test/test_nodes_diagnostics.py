"""/diagnostics: rates measured on sim time against their window, node status and counters."""
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from lancelet_ros.nodes import qos
from lancelet_ros.nodes.diagnostics import ERROR, OK, WARN, Diagnostics, FrequencyStatus, worst
from lancelet_ros.nodes.graph import Graph


def test_frequency_status_levels():
    f = FrequencyStatus('imu', expected_hz=100.0, tolerance=0.1)
    f.tick(100)
    level, _, v = f.status(1_000_000_000)
    assert level == OK and v['actual frequency (Hz)'] == pytest.approx(100.0)
    f.tick(85)  # 85 Hz is below the 90 Hz edge of the window
    assert f.status(2_000_000_000)[0] == WARN
    f.tick(115)
    assert f.status(3_000_000_000)[:2] == (WARN, 'frequency too high')
    assert f.status(4_000_000_000)[:2] == (ERROR, 'no events')
    assert f.status(4_000_000_000) is None  # sim time paused: no verdict
    assert f.total == 300
    assert worst(OK, ERROR, WARN) == ERROR
    with pytest.raises(ValueError, match='imu'):
        FrequencyStatus('imu', expected_hz=0.0)


class Board(Node):
    """Publishes a 50 Hz stream, measures it, and counts a malformed frame every 0.7 s."""

    def __init__(self, **kwargs):
        super().__init__('board', **kwargs)
        self.diag = Diagnostics(self, period=1.0)
        self.rate = self.diag.add_frequency('imu/data_raw', expected_hz=50.0)
        self.create_timer(0.02, self.rate.tick)
        self.create_timer(0.7, lambda: self.diag.count('bad_checksum'))
        self.diag.set_status(WARN, 'depth limit near', depth=0.9)


def test_diagnostics_on_sim_time():
    with Graph() as g:
        driver = g.add(Node, 'driver')
        g.add(Board)
        probe = g.add(Node, 'probe')
        got = []
        probe.create_subscription(DiagnosticArray, '/diagnostics', got.append, qos.DIAGNOSTICS)
        g.set_driver(driver, lambda t: None, period=0.01)
        g.run(3.0)
    assert len(got) == 3  # 1 Hz of sim time, for 3 s
    last = {s.name: s for s in got[-1].status}
    status = last['board: status']
    assert status.level == WARN and status.message == 'depth limit near'
    kv = {v.key: v.value for v in status.values}
    assert kv['depth'] == '0.9' and kv['bad_checksum'] == '4'  # at 0.7, 1.4, 2.1, 2.8 s
    rate = last['board: imu/data_raw rate']
    assert rate.level == OK
    assert float({v.key: v.value for v in rate.values}['actual frequency (Hz)']) == \
        pytest.approx(50.0, abs=1.0)
    assert got[-1].header.stamp.sec == 3
