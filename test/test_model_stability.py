"""model.stability: the finless hull diverges at speed as the Munk moment says; finned and
lumped vehicles do not; and the gap diagnosis's replay segments follow."""
import math

import pytest

from lancelet_ros.gap.diagnose import DIVERGENCE_GROWTH, REFERENCE_SPEED, replay_segment
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.stability import divergence_rate
from lancelet_ros.paths import vehicle_path


@pytest.fixture(scope='module')
def lancelet():
    return load_vehicle(vehicle_path('lancelet_4jet'))


def test_the_finless_hull_diverges_at_a_rate_proportional_to_its_speed(lancelet):
    # the Munk moment grows with u^2 and the restoring moments do not depend on u: the
    # divergent mode's rate grows in proportion to the speed, and at rest nothing diverges
    rates = [divergence_rate(lancelet, u) for u in (0.5, 1.0, 1.5)]
    assert rates[0] > 0.5
    assert rates[1] / rates[0] == pytest.approx(2.0, rel=0.05)
    assert rates[2] / rates[0] == pytest.approx(3.0, rel=0.05)
    assert divergence_rate(lancelet, 0.0) <= 1e-6


@pytest.mark.parametrize('name', ['haizhe', 'remus100'])
def test_a_lumped_or_finned_vehicle_does_not_diverge_and_keeps_its_blocks(name):
    params = load_vehicle(vehicle_path(name))
    rate = divergence_rate(params, REFERENCE_SPEED)
    assert rate <= 1e-6
    assert replay_segment(4.0, rate) == 4.0


def test_the_hulls_blocks_are_cut_into_the_fewest_segments_that_keep_the_bound(lancelet):
    rate = divergence_rate(lancelet, REFERENCE_SPEED)
    segment = replay_segment(4.0, rate)
    pieces = 4.0 / segment
    assert pieces == round(pieces) >= 2
    # a state error grows at most DIVERGENCE_GROWTH-fold over a segment, and would grow more
    # over one piece fewer
    assert math.exp(rate * segment) <= DIVERGENCE_GROWTH
    assert math.exp(rate * 4.0 / (pieces - 1)) > DIVERGENCE_GROWTH
    # a block shorter than that stays as it is
    assert replay_segment(1.0, rate) == 1.0
