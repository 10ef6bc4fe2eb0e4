"""plant_node with drive clock, alone in its process (lancelet launch --realtime): it steps to
the latest time on its timer's schedule, whatever the tick's lateness."""
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from lancelet_ros.nodes.plant_node import PlantNode


def test_clock_drive_steps_to_the_timers_schedule(channel):
    ctx = Context()
    rclpy.init(context=ctx)
    plant = PlantNode(context=ctx, parameter_overrides=[
        Parameter('drive', value='clock'), Parameter('use_sim_time', value=False),
        Parameter('interface', value='virtual'), Parameter('channel', value=channel)])
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(plant)
    timer = next(t for t in plant.timers if t.callback == plant.clock_callback)
    tick = timer.callback
    pairs = []

    def watched():
        if not pairs and not plant.steps:
            time.sleep(0.002)          # a first tick 2 ms late, as on a busy machine
        tick()
        # this tick's due time: the next one's minus a period (rcl keeps the timer on its
        # schedule); a tick late by a whole period or more is left out (rcl skipped some)
        # (read between two clock reads: on a loaded machine the process can be preempted
        # between them, so the due time is known to lie in that window)
        before = plant.get_clock().now().nanoseconds
        left = timer.time_until_next_call()
        after = plant.get_clock().now().nanoseconds
        due = (before + left - timer.timer_period_ns, after + left - timer.timer_period_ns)
        if after - due[1] < timer.timer_period_ns:
            pairs.append((plant.now_ns, due))
    timer.callback = watched
    try:
        while len(pairs) < 40:
            ex.spin_once(timeout_sec=0.1)
    finally:
        ex.shutdown()
        plant.destroy_node()
        rclpy.try_shutdown(context=ctx)
    # the plant's time is the tick's due time (to the microseconds between two clock reads):
    # its truth of time t goes out at t plus the tick's own lateness, not a step later for
    # the phase of its first, late tick
    off = [(min(max(t, lo), hi) - t) * 1e-6 for t, (lo, hi) in pairs]
    assert max(abs(x) for x in off) < 0.1, f'plant time off its due window (ms): {off[:8]}'

