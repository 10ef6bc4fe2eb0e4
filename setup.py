from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'lancelet_ros'


def config_files():
    """Every file under config/, installed under share/lancelet_ros/config/ keeping its folder."""
    files = {}
    for path in glob('config/**/*', recursive=True):
        if os.path.isfile(path):
            files.setdefault(os.path.join('share', package_name, os.path.dirname(path)),
                             []).append(path)
    return sorted(files.items())


NODES = ['plant_node', 'sensor_board_node', 'estimator_node', 'main_control_node',
         'motor_driver_node']
# console scripts beside the nodes: `ros2 run lancelet_ros recorder` records the graph to MCAP
TOOLS = ['recorder']

setup(
    name=package_name,
    version='0.1.0',
    # bench/ sits at the repository root but ships as lancelet_ros.bench, so `lancelet bench`
    # runs the same code a developer reads there.
    packages=find_packages(exclude=['test', 'test.*', 'bench']) + [f'{package_name}.bench'],
    package_dir={f'{package_name}.bench': 'bench'},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ] + config_files(),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='lancelet_ros developers',
    maintainer_email='lancelet@example.org',
    description='Lancelet micro AUV on ROS 2: plant, onboard nodes, CAN, sim-to-real gap.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'lancelet = lancelet_ros.cli.main:main',
        ] + [f'{n} = lancelet_ros.nodes.{n}:main' for n in NODES + TOOLS],
    },
)
