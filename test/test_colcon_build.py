"""`colcon build` into a temporary workspace, then find executables as `ros2 run` does: the
package in the ament index of a prefix on AMENT_PREFIX_PATH, the executable in
<prefix>/lib/lancelet_ros/."""
import os
import subprocess
import sys
import time

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COLCON = os.path.join(os.path.dirname(sys.executable), 'colcon')
NODES = ['plant_node', 'sensor_board_node', 'estimator_node', 'main_control_node',
         'motor_driver_node', 'recorder']


def ros2_run_lookup(package, executable, env):
    """What `ros2 run` does: the prefix holding the package's ament index marker, then
    <prefix>/lib/<package>/<executable>, which must be an executable file."""
    for prefix in env['AMENT_PREFIX_PATH'].split(os.pathsep):
        marker = os.path.join(prefix, 'share', 'ament_index', 'resource_index', 'packages',
                              package)
        if os.path.isfile(marker):
            path = os.path.join(prefix, 'lib', package, executable)
            if not (os.path.isfile(path) and os.access(path, os.X_OK)):
                raise FileNotFoundError(f'{executable} not in {prefix}/lib/{package}')
            return path
    raise LookupError(f'package {package} not in the ament index')


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    ws = tmp_path_factory.mktemp('ws')
    # no --symlink-install: a plain install copies the package, so this tests what ships
    proc = subprocess.run(
        [COLCON, '--log-base', str(ws / 'log'), 'build', '--base-paths', REPO,
         '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install')],
        check=False, capture_output=True, text=True, timeout=120, cwd=str(ws))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    prefix = ws / 'install' / 'lancelet_ros'
    site = prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' \
        / 'site-packages'
    # what `source install/setup.bash` would set
    env = dict(os.environ,
               AMENT_PREFIX_PATH=os.pathsep.join(
                   [str(prefix)] + [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(
                       os.pathsep) if p]),
               PYTHONPATH=str(site))
    return prefix, env


def test_colcon_install_is_found_like_ros2_run(install):
    prefix, env = install
    exe = ros2_run_lookup('lancelet_ros', 'lancelet', env)
    assert exe == str(prefix / 'lib' / 'lancelet_ros' / 'lancelet')
    proc = subprocess.run([exe, '--help'], env=env, check=False, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert 'usage' in proc.stdout.lower()
    # the installed copy is the one imported, and its config/ is found through the index
    proc = subprocess.run(
        [sys.executable, '-c', ('import lancelet_ros, lancelet_ros.paths as p; '
                                'print(lancelet_ros.__file__); print(p.config_path("nodes"))')],
        env=env, check=False, capture_output=True, text=True, timeout=60, cwd=str(prefix))
    assert proc.returncode == 0, proc.stderr
    module, config = proc.stdout.split()
    assert module.startswith(str(prefix))
    assert config == str(prefix / 'share' / 'lancelet_ros' / 'config' / 'nodes')
    assert os.path.isfile(os.path.join(config, 'motor_driver_node.yaml'))
    for n in NODES:
        assert os.path.isfile(ros2_run_lookup('lancelet_ros', n, env))


def test_installed_node_runs_as_its_own_process_and_publishes(install):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    _, env = install
    exe = ros2_run_lookup('lancelet_ros', 'motor_driver_node', env)
    # on the wall clock: config/nodes puts the onboard nodes on sim time, and no /clock here
    proc = subprocess.Popen([exe, '--ros-args', '-p', 'interface:=virtual', '-p',
                             'use_sim_time:=false'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    c = Context()
    rclpy.init(context=c)
    node = rclpy.create_node('colcon_probe', context=c)
    ex = SingleThreadedExecutor(context=c)
    ex.add_node(node)
    got = []
    node.create_subscription(DiagnosticArray, '/diagnostics', got.append, 10)
    try:
        deadline = time.monotonic() + 20.0
        while not got and time.monotonic() < deadline and proc.poll() is None:
            ex.spin_once(timeout_sec=0.2)
        assert got, 'motor_driver_node published no /diagnostics within 20 s'
        assert any(s.name.startswith('motor_driver') for s in got[0].status)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=c)


def test_package_xml_names_every_ros_package_the_nodes_import():
    """rosdep installs what package.xml lists: every ROS package a module of lancelet_ros
    imports (rclpy, the message packages, ament_index_python) is an exec_depend."""
    import re
    import xml.etree.ElementTree as ET
    deps = {e.text for e in ET.parse(os.path.join(REPO, 'package.xml')).getroot()
            .iter('exec_depend')}
    ros = re.compile(r'^\s*(?:from|import)\s+'
                     r'(rclpy|ament_index_python|\w+_(?:msgs|srvs|interfaces))\b', re.MULTILINE)
    imported = set()
    for root, _, files in os.walk(os.path.join(REPO, 'lancelet_ros')):
        for f in files:
            if f.endswith('.py'):
                with open(os.path.join(root, f)) as fh:
                    imported.update(ros.findall(fh.read()))
    assert {'rclpy', 'rcl_interfaces', 'ament_index_python'} <= imported
    missing = sorted(imported - deps)
    assert not missing, f'package.xml lacks exec_depend for {missing}'
