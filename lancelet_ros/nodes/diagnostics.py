"""/diagnostics for lancelet nodes without diagnostic_updater (it has no PyPI wheel).

A `Diagnostics` object on a node publishes one `diagnostic_msgs/DiagnosticArray` per period
(1 s by default, on the node's clock, so on sim time in a simulation) with:
- the node's own status: `set_status(level, message, **values)`, e.g. a failsafe and its cause;
- one status per `FrequencyStatus`: the rate of a topic measured over the last period against
  an expected window, WARN outside it, ERROR when nothing arrived (diagnostic_updater's
  FrequencyStatus semantics);
- the counters (`count('bad_checksum')`) as key/values of the node status, monotonic totals.

Status names follow diagnostic_updater: `<node name>: <task>`, with the vehicle's frame prefix
in front (`auv1/estimator_node: status`, nodes.frames), and `hardware_id` is the board of that
vehicle (`auv1/main_board`), so two vehicles on one /diagnostics never merge in
rqt_robot_monitor or the aggregator. Levels are the message's byte constants `OK`, `WARN`,
`ERROR`, `STALE`.
"""
from __future__ import annotations

from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_msgs.msg import Header

from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import stamp_from_ns
from lancelet_ros.nodes.frames import vehicle_prefix

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE

_LEVEL_ORDER = {OK: 0, WARN: 1, ERROR: 2, STALE: 3}

StatusTuple = tuple[bytes, str, dict[str, object]]


def worst(*levels: bytes) -> bytes:
    """The most severe of diagnostic levels."""
    return max(levels, key=lambda lv: _LEVEL_ORDER[lv])


def _kv(values: dict[str, object]) -> list[KeyValue]:
    return [KeyValue(key=str(k), value=f'{v:.6g}' if isinstance(v, float) else str(v))
            for k, v in values.items()]


class FrequencyStatus:
    """Rate of an event stream (messages sent or received) over the last diagnostics period.

    `tick()` once per event; `status(now_ns)` measures events / elapsed time since the previous
    call, compares it with [expected * (1 - tolerance), expected * (1 + tolerance)] (Hz), and
    starts a new period. Time is the owning node's clock (ns), so sim time works.
    """

    def __init__(self, name: str, expected_hz: float, tolerance: float = 0.1,
                 start_ns: int = 0):
        if not expected_hz > 0.0:
            raise ValueError(f'{name}: expected rate must be > 0 Hz, got {expected_hz}')
        if not 0.0 <= tolerance < 1.0:
            raise ValueError(f'{name}: tolerance must be in [0, 1), got {tolerance}')
        self.name = name
        self.expected_hz = float(expected_hz)
        self.tolerance = float(tolerance)
        self.total = 0
        self.rate_hz = float('nan')
        self._count = 0
        self._since_ns = int(start_ns)

    def tick(self, n: int = 1) -> None:
        self._count += n
        self.total += n

    def status(self, now_ns: int) -> StatusTuple | None:
        """Level, message and values for the period ending at `now_ns`; None if no time passed
        (sim time paused), so a paused simulation does not report a zero rate."""
        dt = (int(now_ns) - self._since_ns) * 1e-9
        if dt <= 0.0:
            return None
        self.rate_hz = self._count / dt
        lo = self.expected_hz * (1.0 - self.tolerance)
        hi = self.expected_hz * (1.0 + self.tolerance)
        if self._count == 0:
            level, msg = ERROR, 'no events'
        elif self.rate_hz < lo:
            level, msg = WARN, 'frequency too low'
        elif self.rate_hz > hi:
            level, msg = WARN, 'frequency too high'
        else:
            level, msg = OK, 'desired frequency met'
        values = {'events in window': self._count, 'events since startup': self.total,
                  'duration of window (s)': dt, 'actual frequency (Hz)': self.rate_hz,
                  'minimum acceptable frequency (Hz)': lo,
                  'maximum acceptable frequency (Hz)': hi}
        self._count = 0
        self._since_ns = int(now_ns)
        return level, msg, values


class Diagnostics:
    """Publishes the node's DiagnosticArray on /diagnostics every `period` s (node clock)."""

    def __init__(self, node: Node, period: float = 1.0, hardware_id: str = 'lancelet',
                 topic: str = '/diagnostics'):
        """`hardware_id` names the board; the vehicle's prefix is put in front of it and of
        the status names."""
        if not period > 0.0:
            raise ValueError(f'diagnostics period must be > 0 s, got {period}')
        self._node = node
        prefix = vehicle_prefix(node)
        self.hardware_id = prefix + hardware_id
        self.prefix = prefix + node.get_name()
        self.counters: dict[str, int] = {}
        self._frequencies: list[FrequencyStatus] = []
        self._tasks: list[tuple[str, Callable[[], StatusTuple]]] = []
        self._level, self._message, self._values = OK, 'running', {}
        self._pub = node.create_publisher(DiagnosticArray, topic, qos.DIAGNOSTICS)
        self._timer = node.create_timer(period, self.publish)

    def _now_ns(self) -> int:
        return self._node.get_clock().now().nanoseconds

    def add_frequency(self, name: str, expected_hz: float,
                      tolerance: float = 0.1) -> FrequencyStatus:
        """A rate to watch, reported as its own status `<node>: <name> rate`."""
        f = FrequencyStatus(name, expected_hz, tolerance, start_ns=self._now_ns())
        self._frequencies.append(f)
        return f

    def add_task(self, name: str, fn: Callable[[], StatusTuple]) -> None:
        """A status computed at each publication: fn() -> (level, message, values)."""
        self._tasks.append((name, fn))

    def count(self, name: str, n: int = 1) -> int:
        """Add n to counter `name` (created at 0); returns the new total."""
        self.counters[name] = self.counters.get(name, 0) + n
        return self.counters[name]

    def set_status(self, level: bytes, message: str, **values: object) -> None:
        """The node's own status until the next call (e.g. 'failsafe: stale estimate')."""
        if level not in _LEVEL_ORDER:
            raise ValueError(f'diagnostic level must be OK, WARN, ERROR or STALE, got {level!r}')
        self._level, self._message, self._values = level, message, dict(values)

    def _status(self, name: str, level: bytes, message: str,
                values: dict[str, object]) -> DiagnosticStatus:
        return DiagnosticStatus(level=level, name=f'{self.prefix}: {name}',
                                message=message, hardware_id=self.hardware_id,
                                values=_kv(values))

    def collect(self, now_ns: int | None = None) -> DiagnosticArray:
        """The array that `publish` would send (starts a new measurement period)."""
        now_ns = self._now_ns() if now_ns is None else now_ns
        values = dict(self._values)
        values.update(self.counters)
        statuses = [self._status('status', self._level, self._message, values)]
        for f in self._frequencies:
            st = f.status(now_ns)
            if st is not None:
                statuses.append(self._status(f'{f.name} rate', *st))
        for name, fn in self._tasks:
            statuses.append(self._status(name, *fn()))
        return DiagnosticArray(header=Header(stamp=stamp_from_ns(now_ns)), status=statuses)

    def publish(self) -> DiagnosticArray:
        msg = self.collect()
        self._pub.publish(msg)
        return msg
