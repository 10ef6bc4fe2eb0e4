"""Timer lateness (nodes.timing, no ROS): counts, and a WARN for sustained lateness only,
whenever the status is collected; the due time a tick stands for."""
import pytest

from lancelet_ros.nodes.timing import (
    LATE_FRACTION,
    SUSTAIN_S,
    TimerLateness,
    TimerSchedule,
    node_report,
)

MS = 1_000_000


def run(tl, seconds, late_every=0, t0_ns=0):
    """Ticks of tl's period for `seconds` from t0_ns, every `late_every`-th a period late."""
    n = round(seconds * 1e9 / tl.period_ns)
    for i in range(n):
        late = tl.period_ns if late_every and i % late_every == 0 else 0
        tl.record(late, t0_ns + i * tl.period_ns + late)
    return t0_ns + n * tl.period_ns


def test_a_fast_timer_now_and_then_late_stays_ok():
    # the sensor board's 1 kHz timer on a loaded machine: 1 tick in 100 a period late
    tl = TimerLateness('board', 1 * MS)
    run(tl, 3.0, late_every=100)
    late, message, values = node_report([tl])
    assert not late and 'on time but for' in message
    assert tl.late_ticks == 30 and tl.missed_ticks == 30
    assert values['timer 0.001 s late ticks'] == 30


@pytest.mark.parametrize('late_every', [1, 10])
def test_sustained_lateness_warns_whenever_collected(late_every):
    # on time for 0.2 s, then late on 1 tick in late_every for 0.6 s (7.5 % or more of the
    # ticks >= LATE_FRACTION): late at every collection, and a collection does not consume
    # the evidence (the node's periodic publish cannot race another reader)
    tl = TimerLateness('driver', 5 * MS)
    t = run(tl, 0.2)
    t = run(tl, 0.6, late_every=late_every, t0_ns=t)
    assert tl.late_ticks / tl.ticks >= LATE_FRACTION
    for _ in range(3):
        late, message, _ = node_report([tl])
        assert late and 'slower than the wall clock' in message
    # and still after more windows of it
    run(tl, 3 * SUSTAIN_S, late_every=late_every, t0_ns=t)
    assert node_report([tl])[0]


def test_lateness_that_ended_two_windows_ago_is_ok_again():
    tl = TimerLateness('driver', 5 * MS)
    t = run(tl, 1.0, late_every=1)
    assert node_report([tl])[0]
    t = run(tl, 0.5 * SUSTAIN_S, t0_ns=t)
    assert node_report([tl])[0]                 # the window before still holds it
    run(tl, 2 * SUSTAIN_S, t0_ns=t)
    late, message, _ = node_report([tl])
    assert not late and message == 'timers on time'
    assert tl.late_ticks == 200                 # the run's counts keep everything


def test_reset_forgets_the_windows():
    tl = TimerLateness('driver', 5 * MS)
    run(tl, 0.5, late_every=1)
    tl.reset()
    assert not node_report([tl])[0] and tl.recent() == (0, 0, 0) and tl.ticks == 0


def test_a_tick_steps_to_its_due_time_on_the_schedule_of_the_first():
    P = 5_000_000
    s = TimerSchedule(P)
    t0 = 1_000_000_003          # the first tick's due time; it runs 20 us late
    assert s.due(t0 + 20_000, P - 20_000) == t0
    # a tick taken just before the next due time and run just after it is that tick, not
    # the next one (which then runs at once)
    assert s.due(t0 + 2 * P + 10_000, -10_000) == t0 + P
    assert s.due(t0 + 2 * P + 30_000, P - 30_000) == t0 + 2 * P
    # one 2.5 periods late: rcl has moved its next call past the missed ticks, so it stands
    # for the latest of them; the clock readings' microseconds do not move the schedule
    assert s.due(t0 + 5 * P + 2_500_000, 500_003) == t0 + 5 * P
    # a canceled timer (no next call): the schedule's time nearest the clock reading
    assert s.due(t0 + 7 * P - 1_000, None) == t0 + 7 * P
