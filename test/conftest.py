"""Test-wide settings: DDS stays on loopback, and each test process has a ROS domain of its own.

Two test runs on one machine (two checkouts, or CI beside a developer's run), and the workers of
one run under pytest-xdist, must never see each other's topics: each process takes the first
free domain id by holding a lock file for as long as it lives (lancelet_ros.nodes.domains).
"""
import itertools
import os

import pytest

from lancelet_ros.nodes.domains import claim_domain

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

os.environ['ROS_DOMAIN_ID'] = os.environ.get('LANCELET_TEST_DOMAIN_ID') or str(claim_domain())


_channel_ids = itertools.count()


@pytest.fixture
def channel(request):
    """A python-can virtual channel name of this test only, so tests never share a bus."""
    return f'{request.node.name}-{next(_channel_ids)}'
