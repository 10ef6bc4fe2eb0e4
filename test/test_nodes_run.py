"""run_node, the main() of every node process: how it ends on a signal and on a message it cannot
take. Each case is a small node process under run_node (its source below), signalled or fed by
this test; the ROS domain is the one test/conftest.py claimed (the children inherit it)."""
import os
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

# A node taking nav_msgs/Odometry on `topic`; `mode` decides what its message class does when
# rclpy's take_message constructs one to convert a taken message:
#   signal  the first one sends this process SIGINT (a signal arriving mid-conversion, as when
#           `lancelet launch` stops the stack while main_control_node takes an estimate)
#   broken  every one raises (a conversion that fails)
#   plain   nothing (it only counts what it takes, printed as it is destroyed)
NODE = '''
import os, signal, sys
import nav_msgs.msg._odometry as odometry_module
from nav_msgs.msg import Odometry
from rclpy.node import Node
from lancelet_ros.nodes.run import run_node

mode, topic = sys.argv[1], sys.argv[2]


class Converted(Odometry):
    fired = False

    def __init__(self, **kw):
        if mode == 'broken':
            raise ValueError('no conversion')
        if mode == 'signal' and not Converted.fired:
            Converted.fired = True
            os.kill(os.getpid(), signal.SIGINT)
        super().__init__(**kw)


class Taker(Node):
    def __init__(self):
        super().__init__('taker')
        self.taken = 0
        self.create_subscription(Odometry, topic, self.odom_callback, 10)
        if mode != 'plain':
            self.pub = self.create_publisher(Odometry, topic, 10)
            self.create_timer(0.05, lambda: self.pub.publish(Odometry()))
        # what take_message constructs from here on (it looks the class up on each take)
        odometry_module.Odometry = Converted
        print('up', flush=True)

    def odom_callback(self, msg):
        self.taken += 1

    def destroy_node(self):
        print(f'taken {self.taken}', flush=True)
        super().destroy_node()


sys.exit(run_node(Taker))
'''


def _start(tmp_path, mode, topic):
    script = tmp_path / 'taker.py'
    script.write_text(NODE)
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return subprocess.Popen([sys.executable, str(script), mode, topic], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_a_signal_during_a_take_is_a_clean_stop(tmp_path):
    # Python's default SIGINT handler raised KeyboardInterrupt inside take_message, which
    # pybind11 replaced by "RuntimeError: Unable to convert call argument '0' to Python
    # object": exit 1 with a traceback instead of the signal's clean stop
    proc = _start(tmp_path, 'signal', 'run_test/odom_signal')
    try:
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out
    assert 'Traceback' not in out and 'Unable to convert' not in out, out


def test_a_message_that_cannot_be_taken_is_named_with_the_types(tmp_path):
    proc = _start(tmp_path, 'broken', 'run_test/odom_broken')
    try:
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, out
    assert 'Traceback' not in out, out
    line = next(ln for ln in out.splitlines() if 'could not be taken' in ln)
    assert '/run_test/odom_broken' in line and 'nav_msgs/msg/Odometry' in line, line
    assert 'publishers of /run_test/odom_broken: /taker (nav_msgs/msg/Odometry)' in line, line


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_foreign_type_on_the_topic_is_never_taken_and_the_node_runs_on(tmp_path, sig):
    # another graph on the domain publishing std_msgs/String on the name the node takes
    # Odometry on: Fast DDS matches readers and writers by type name, so nothing is delivered
    topic = f'run_test/odom_foreign_{sig.name.lower()}'
    proc = _start(tmp_path, 'plain', topic)
    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    node = Node('foreign_publisher', context=ctx)
    ex.add_node(node)
    pub = node.create_publisher(String, topic, 10)
    try:
        assert proc.stdout.readline().strip() == 'up'
        deadline = time.monotonic() + 20.0
        while not node.get_subscriptions_info_by_topic(topic) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        types = {i.topic_type for i in node.get_subscriptions_info_by_topic(topic)}
        assert types == {'nav_msgs/msg/Odometry'}, types
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            pub.publish(String(data='not an odometry'))
            ex.spin_once(timeout_sec=0.01)
        assert proc.poll() is None, proc.communicate()[0]
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=15)
        assert proc.returncode == 0, out
        assert 'taken 0' in out and 'Traceback' not in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        node.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)
