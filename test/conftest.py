"""Test-wide settings: DDS stays on loopback, and each test process has a ROS domain of its own.

Two test runs on one machine (two checkouts, or CI beside a developer's run), and the workers of
one run under pytest-xdist, must never see each other's topics: each process takes the first
free domain id by holding a lock file for as long as it lives.
"""
import atexit
import fcntl
import itertools
import os
import tempfile

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

_DOMAINS = range(1, 101)        # Fast DDS's usable range on Linux is 0..101; 0 is everyone's
_held = None


def _claim_domain() -> int:
    global _held
    for domain in _DOMAINS:
        f = open(os.path.join(tempfile.gettempdir(),  # noqa: SIM115 (held open on purpose)
                              f'lancelet-ros-test-domain-{domain}.lock'),
                 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _held = f                # kept open: the lock lasts as long as this process
        atexit.register(f.close)
        return domain
    raise RuntimeError('no free ROS domain id for the tests: 100 test processes at once?')


os.environ['ROS_DOMAIN_ID'] = os.environ.get('LANCELET_TEST_DOMAIN_ID') or str(_claim_domain())


_channel_ids = itertools.count()


@pytest.fixture
def channel(request):
    """A python-can virtual channel name of this test only, so tests never share a bus."""
    return f'{request.node.name}-{next(_channel_ids)}'
