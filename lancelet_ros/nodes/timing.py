"""How late the wall-clock timers of a real-time run fire: counts per node, for /diagnostics,
the progress line and summary.json; and the time a late tick stands for (TimerSchedule).

A timer due at t that fires at t + L is late by L. rcl reschedules a late timer to its next
period in the future when it is called (no burst of catch-up calls), so a lateness of L skips
floor(L / period) ticks: those are the overruns. Lateness up to one period is jitter.

The /diagnostics status turns WARN on sustained lateness only: at least LATE_FRACTION of a
node's ticks late by a period or more over the last one to two seconds of wall time (the
current window of SUSTAIN_S and the one before it), whenever the status is collected. A fast
timer on a loaded machine (the sensor board's 1 kHz) that now and then fires a period late
stays OK; one that keeps falling behind is WARN however the collection falls against it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

SUSTAIN_S = 1.0          # s of wall time: the lateness window (with the one before it)
LATE_FRACTION = 0.05     # late ticks over ticks in those windows that make the status WARN


class TimerSchedule:
    """The due time of a periodic wall-clock timer's tick, from inside its callback.

    A driver that steps to its tick's due time, not to the moment the tick got the CPU, keeps
    the phase of the schedule: stepped to `now`, a clock-driven plant keeps the phase of its
    first, late step, and its outputs lag the wall clock by that lateness modulo the period
    (0 to 5 ms, a different figure each run). The due time is the timer's next call less a
    period (rcl moves a late timer's next call past the periods it missed), snapped to the
    schedule of the first tick (the clock readings differ by microseconds). Not the latest
    whole period before `now`: a tick that rcl took just before its next due time and that
    got the CPU just after it would step to that next time, and the next tick to it again.
    """

    def __init__(self, period_ns: int):
        self.period_ns = int(period_ns)
        self._anchor_ns: int | None = None

    def due(self, now_ns: int, until_ns: int | None) -> int:
        """This tick's due time (ns) at clock reading `now_ns`, `until_ns` the timer's
        time_until_next_call() (None: a canceled timer, then `now_ns` itself)."""
        period = self.period_ns
        due = now_ns if until_ns is None else min(now_ns, now_ns + until_ns - period)
        if self._anchor_ns is None or due < self._anchor_ns:
            self._anchor_ns = due          # the first tick, or the clock went back
        return self._anchor_ns + (due - self._anchor_ns + period // 2) // period * period


@dataclass
class TimerLateness:
    """One timer's ticks and lateness since the start of a run (and since the last window)."""
    node: str
    period_ns: int
    ticks: int = 0
    late_ticks: int = 0            # fired a whole period or more after their due time
    missed_ticks: int = 0          # periods skipped by those late ticks
    worst_ns: int = 0
    first_wall_ns: int | None = None
    last_wall_ns: int | None = None
    # ticks, late, missed of the current window (from _window_ns on) and of the one before
    _window: list[int] = field(default_factory=lambda: [0, 0, 0])
    _previous: tuple[int, int, int] = (0, 0, 0)
    _window_ns: int | None = None

    def reset(self) -> None:
        """Forget every tick so far (a measurement that starts after a warm-up)."""
        self.ticks = self.late_ticks = self.missed_ticks = self.worst_ns = 0
        self.first_wall_ns = self.last_wall_ns = None
        self._window[:] = [0, 0, 0]
        self._previous, self._window_ns = (0, 0, 0), None

    def record(self, lateness_ns: int, wall_ns: int) -> None:
        """A tick that fired `lateness_ns` after its due time, at `wall_ns` (monotonic)."""
        lateness_ns = max(0, int(lateness_ns))
        missed = lateness_ns // self.period_ns
        self.ticks += 1
        if self._window_ns is None:
            self._window_ns = wall_ns
        elif wall_ns - self._window_ns >= SUSTAIN_S * 1e9:
            self._previous = tuple(self._window)
            self._window[:] = [0, 0, 0]
            self._window_ns = wall_ns
        self._window[0] += 1
        if missed:
            self.late_ticks += 1
            self.missed_ticks += missed
            self._window[1] += 1
            self._window[2] += missed
        self.worst_ns = max(self.worst_ns, lateness_ns)
        if self.first_wall_ns is None:
            self.first_wall_ns = wall_ns
        self.last_wall_ns = wall_ns

    @property
    def expected_hz(self) -> float:
        return 1e9 / self.period_ns

    @property
    def achieved_hz(self) -> float:
        """Ticks per second between the first and the last tick (nan before two ticks)."""
        if self.ticks < 2 or self.last_wall_ns == self.first_wall_ns:
            return float('nan')
        return (self.ticks - 1) * 1e9 / (self.last_wall_ns - self.first_wall_ns)

    def recent(self) -> tuple[int, int, int]:
        """(ticks, late ticks, missed ticks) of the current window and the one before it: the
        last SUSTAIN_S to 2 SUSTAIN_S of wall time that had ticks."""
        return tuple(a + b for a, b in zip(self._window, self._previous))

    def as_dict(self) -> dict:
        return {'period_s': self.period_ns * 1e-9, 'expected_hz': self.expected_hz,
                'achieved_hz': self.achieved_hz, 'ticks': self.ticks,
                'late_ticks': self.late_ticks, 'missed_ticks': self.missed_ticks,
                'worst_lateness_ms': self.worst_ns * 1e-6}


def node_report(timers: list[TimerLateness]) -> tuple[bool, str, dict[str, object]]:
    """(late in a sustained way?, message, values) over one node's timers, for its
    /diagnostics: late when at least LATE_FRACTION of their recent ticks (TimerLateness.recent)
    were late by a period or more."""
    values: dict[str, object] = {}
    ticks_now = late_now = missed_now = 0
    for tl in timers:
        ticks, late, missed = tl.recent()
        ticks_now += ticks
        late_now += late
        missed_now += missed
        key = f'timer {tl.period_ns * 1e-9:g} s'
        values[f'{key} rate (Hz)'] = tl.achieved_hz
        values[f'{key} late ticks'] = tl.late_ticks
        values[f'{key} missed ticks'] = tl.missed_ticks
        values[f'{key} worst lateness (ms)'] = tl.worst_ns * 1e-6
    if ticks_now and late_now >= LATE_FRACTION * ticks_now:
        return True, (f'{late_now} of {ticks_now} timer ticks late by a period or more, '
                      f'{missed_now} skipped, in the last {SUSTAIN_S:g} to {2 * SUSTAIN_S:g} s: '
                      'the machine is slower than the wall clock'), values
    if late_now:
        return False, (f'timers on time but for {late_now} of {ticks_now} ticks late by a '
                       f'period or more in the last {SUSTAIN_S:g} to {2 * SUSTAIN_S:g} s'), values
    return False, 'timers on time', values


def summarise(timers: list[TimerLateness]) -> dict:
    """{'overruns', 'late_ticks', 'worst_lateness_ms', 'nodes': {node: [timer dicts]}}."""
    nodes: dict[str, list[dict]] = {}
    for tl in timers:
        nodes.setdefault(tl.node, []).append(tl.as_dict())
    return {'overruns': sum(tl.missed_ticks for tl in timers),
            'late_ticks': sum(tl.late_ticks for tl in timers),
            'worst_lateness_ms': max((tl.worst_ns for tl in timers), default=0) * 1e-6,
            'nodes': nodes}
