"""per_node_processes of `lancelet bench stack`: a control step's latency is matched to the
MOTOR_COMMAND frame that carried its duties (the frames seen on the CAN server by a probe), and
the floor's relays carry the stack's path from the truth to that frame."""
import re

import pytest
from lancelet_ros.bench.relay import step_duties
from lancelet_ros.bench.stack import match_latencies, processes_run

from lancelet_ros.paths import vehicle_path

RES = 0.0005       # duty per bit of the DBC


def test_each_step_takes_the_first_later_frame_with_its_duties():
    steps = [(1_000, (0.1, 0.2)), (21_000, (0.3, 0.2)), (41_000, (0.5, 0.5))]
    frames = [(900, (0.3, 0.2)),            # before its stamp: cannot be the step's
              (4_000, (0.1, 0.2002)),       # step 0, within the DBC's resolution
              (23_000, (0.3, 0.2)),         # step 1
              (24_000, (0.3, 0.2)),         # a repeat of it: taken by nobody
              (60_000, (0.5, 0.5))]         # step 2
    latencies, ambiguous = match_latencies(steps, frames, RES)
    assert latencies == [3_000, 2_000, 19_000] and ambiguous == 0


def test_a_step_like_the_one_before_is_left_out_and_a_lost_frame_is_unmatched():
    steps = [(0, (0.1,)), (20, (0.1,)), (40, (0.2,)), (60, (0.4,))]
    frames = [(5, (0.1,)), (25, (0.1,)), (65, (0.4,))]      # step 2's frame never came
    latencies, ambiguous = match_latencies(steps, frames, RES)
    assert ambiguous == 1                       # step 1: the same duties as step 0
    assert latencies == [5, 5]                  # steps 0 and 3; step 2 unmatched


def test_a_frame_outside_the_window_or_with_other_duties_is_not_a_match():
    steps = [(0, (0.1, 0.1))]
    assert match_latencies(steps, [(10, (0.1, 0.1011))], RES) == ([], 0)
    assert match_latencies(steps, [(300_000_000, (0.1, 0.1))], RES) == ([], 0)
    assert match_latencies(steps, [(10, (0.1,))], RES) == ([], 0)


def test_the_floors_control_steps_each_command_other_duties_than_the_step_before():
    # the probe tells steps apart by their duties: a repeat would be left out as ambiguous
    for k in range(1, 200):
        before, now = step_duties(k - 1, 4), step_duties(k, 4)
        assert all(-1.0 <= d <= 1.0 for d in now)
        assert min(abs(a - b) for a, b in zip(before, now)) >= 1 / 40 - 1e-12


def test_the_floor_path_brings_every_control_step_to_its_frame_after_the_link(tmp_path):
    """The relays in place of the nodes (lancelet launch's processes, CAN server, recorder):
    each control step's duties reach the bus in a frame of their own, at the loop's rate, and
    no sooner than the sensor board's link latency after the IMU sample (30 ms here, longer
    than every hop of the path together, so a board that does not wait for it shows)."""
    with open(vehicle_path('lancelet_4jet')) as f:
        text = f.read()
    vehicle = tmp_path / 'slow_link.yaml'
    vehicle.write_text(re.sub(r'link_latency: [0-9.]+', 'link_latency: 0.030', text))
    out = processes_run(str(vehicle), 3.0, str(tmp_path), warmup=4.0, floor=True)
    assert out['control_rate_hz'] == pytest.approx(50.0, rel=0.05)
    assert out['ambiguous_steps'] == 0 and out['unmatched_steps'] <= 1
    assert out['latency_samples'] >= out['control_steps'] - 2
    assert 30.0 <= out['latency_min_ms'] < 50.0
