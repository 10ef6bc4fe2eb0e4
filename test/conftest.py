"""Test-wide settings: DDS stays on loopback, and each test process gets its own ROS domain."""
import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# pytest-xdist workers are gw0, gw1, ...: a domain each so parallel node tests don't cross-talk.
_worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
os.environ.setdefault('ROS_DOMAIN_ID', str(60 + int(_worker.lstrip('gw') or 0) % 40))
