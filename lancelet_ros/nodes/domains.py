"""A ROS domain of this process's own, among the other lancelet_ros processes on the machine.

    os.environ['ROS_DOMAIN_ID'] = str(claim_domain())

Two graphs on one domain mix their topics: two test runs (or pytest-xdist workers), or a
`lancelet gap bench` making its closed-loop cases while a user runs `make sim` (both on domain
0 by default: the bench's cases then carry the other run's commands and sensor readings, and
their labels are wrong). Each process takes the first domain no other takes, by holding a lock
file for as long as it lives; domain 0 is everyone's and stays out.
"""
from __future__ import annotations

import atexit
import fcntl
import os
import tempfile

DOMAINS = range(1, 101)         # Fast DDS's usable range on Linux is 0..101; 0 is everyone's
_held: dict[str, tuple[int, object]] = {}


def claim_domain() -> int:
    """The domain this process holds (claimed on the first call); RuntimeError when every
    domain of DOMAINS is held by another process."""
    held = _held.get('domain')
    if held is not None:
        return held[0]
    for domain in DOMAINS:
        f = open(os.path.join(tempfile.gettempdir(),  # noqa: SIM115 (held open on purpose)
                              f'lancelet-ros-domain-{domain}.lock'), 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _held['domain'] = (domain, f)   # kept open: the lock lasts as long as this process
        atexit.register(f.close)
        return domain
    raise RuntimeError(f'no free ROS domain id: all of {DOMAINS.start}..{DOMAINS.stop - 1} '
                       'are held by other lancelet_ros processes')
