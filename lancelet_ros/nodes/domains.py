"""ROS domains of this process's own, among the other lancelet_ros processes on the machine.

    os.environ['ROS_DOMAIN_ID'] = str(claim_domain())
    stack, floor = claim_domains(2, order=reversed(DOMAINS))

Two graphs on one domain mix their topics: two test runs (or pytest-xdist workers), a
`lancelet bench stack` beside a test run, or a `lancelet gap bench` making its closed-loop
cases while a user runs `make sim` (both on domain 0 by default: the bench's cases then carry
the other run's commands and sensor readings, and their labels are wrong). A process takes a
domain no other takes by holding its lock file for as long as it lives; domain 0 is everyone's
and stays out.
"""
from __future__ import annotations

import atexit
import fcntl
import os
import tempfile
from collections.abc import Iterable

DOMAINS = range(1, 101)         # Fast DDS's usable range on Linux is 0..101; 0 is everyone's
_held: dict[int, object] = {}   # domain -> its lock file, open while this process lives
_own: list[int] = []            # claim_domain's


def claim_domains(n: int, skip: Iterable[int] = (), order: Iterable[int] = DOMAINS
                  ) -> list[int]:
    """`n` domains no other process holds (taken in `order`, none of `skip`), held by this
    one from now on; RuntimeError when there are not n free ones."""
    skip, got = set(skip), []
    for domain in order:
        if domain in skip or domain in _held:
            continue
        f = open(os.path.join(tempfile.gettempdir(),  # noqa: SIM115 (held open on purpose)
                              f'lancelet-ros-domain-{domain}.lock'), 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _held[domain] = f
        atexit.register(f.close)
        got.append(domain)
        if len(got) == n:
            return got
    raise RuntimeError(f'no {n} free ROS domain ids in {DOMAINS.start}..{DOMAINS.stop - 1}: '
                       f'the others are held by lancelet_ros processes (lock files in '
                       f'{tempfile.gettempdir()})')


def claim_domain() -> int:
    """The one domain of this process (claimed on the first call, the same after)."""
    if not _own:
        _own.extend(claim_domains(1))
    return _own[0]
