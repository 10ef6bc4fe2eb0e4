"""per_node_processes of `lancelet bench stack`: a control step's latency is matched to the
MOTOR_COMMAND frame that carried its duties (the frames seen on the CAN server by a probe)."""
from lancelet_ros.bench.stack import match_latencies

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
