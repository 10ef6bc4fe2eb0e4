"""The effect library: the --inject vocabulary parses, round-trips, rejects bad specs, and
changes only a copy of the vehicle."""
import numpy as np
import pytest

from lancelet_ros.gap.effects import (
    KINDS,
    Effect,
    EffectError,
    apply_to_channels,
    apply_to_params,
    describe_effect,
    format_effect,
    parse_effect,
    parse_effects,
    sensor_effects,
)
from lancelet_ros.model.params import load_vehicle


@pytest.fixture(scope='module')
def params():
    return load_vehicle('lancelet_4jet')


GOOD = {
    'buoyancy_offset=-0.1': ('buoyancy_offset', None, {'force': -0.1}),
    'cg_offset=0,0,-0.002': ('cg_offset', None, {'x': 0.0, 'y': 0.0, 'z': -0.002}),
    'thrust_loss:jet2=0.3': ('thrust_loss', 'jet2', {'fraction': 0.3}),
    'thruster_lag=0.4': ('thruster_lag', None, {'time_constant': 0.4}),
    'thruster_deadband=0.12': ('thruster_deadband', None, {'deadband': 0.12}),
    'current=0.05,-0.02,0': ('current', None, {'x': 0.05, 'y': -0.02, 'z': 0.0}),
    'drag_scale=1.3': ('drag_scale', None, {'factor': 1.3}),
    'added_mass_scale=0.8': ('added_mass_scale', None, {'factor': 0.8}),
    'sensor_bias:depth=0.02': ('sensor_bias', 'depth', {'bias': 0.02}),
    'sensor_gain:u=1.1': ('sensor_gain', 'u', {'gain': 1.1}),
    'sensor_latency:pitch=0.1': ('sensor_latency', 'pitch', {'latency': 0.1}),
}


def test_every_effect_in_the_vocabulary_is_covered():
    assert {v[0] for v in GOOD.values()} == set(KINDS)


@pytest.mark.parametrize('spec', sorted(GOOD))
def test_parse_and_round_trip(spec):
    e = parse_effect(spec)
    name, target, values = GOOD[spec]
    assert (e.effect, e.target, dict(e.params)) == (name, target, values)
    assert parse_effect(format_effect(e)) == e
    assert format_effect(e) == spec  # the specs above are written in the shortest form


DESCRIBED = {
    'buoyancy_offset=-0.1': 'net buoyancy B - W -0.1 N',
    'cg_offset=0,0,-0.002': 'CG moved by (+0, +0, -0.002) m (body FLU)',
    'thrust_loss:jet2=0.3': 'jet2 loses 30% of its thrust',
    'thruster_lag=0.4': 'thruster time constant 0.4 s',
    'thruster_deadband=0.12': 'thruster dead zone 0.12 duty',
    'current=0.05,-0.02,0': 'water current (+0.05, -0.02, +0) m/s (ENU)',
    'drag_scale=1.3': 'damping times 1.3',
    'added_mass_scale=0.8': 'added mass times 0.8',
    'sensor_bias:depth=0.02': 'depth reads 0.02 m too high',
    'sensor_gain:u=1.1': 'u reads 1.1 times the truth',
    'sensor_latency:pitch=0.1': 'pitch arrives 0.1 s late',
}


@pytest.mark.parametrize('spec', sorted(GOOD))
def test_description_gives_the_numbers_and_units(spec):
    assert set(DESCRIBED) == set(GOOD)
    text = describe_effect(parse_effect(spec))
    assert text == DESCRIBED[spec]
    # each number of the effect is in it (a fraction as a percentage), with the kind's unit
    kind = KINDS[GOOD[spec][0]]
    for v in GOOD[spec][2].values():
        shown = f'{100 * v:g}%' if kind.name == 'thrust_loss' else f'{abs(v):g}'
        assert shown in text, (spec, shown)
    if kind.unit not in ('1', 'channel units'):
        assert f' {kind.unit}' in text


@pytest.mark.parametrize('spec, text', [
    ('sensor_bias:p_static=-50', 'p_static reads 50 Pa too low'),
    ('sensor_bias:yaw=0.05', 'yaw reads 0.05 rad too high'),
    ('sensor_bias:az=-0.2', 'az reads 0.2 m/s^2 too low'),
    ('buoyancy_offset=0.25', 'net buoyancy B - W +0.25 N'),
])
def test_a_sensor_bias_is_described_in_its_channels_unit_and_direction(spec, text):
    assert describe_effect(parse_effect(spec)) == text


def test_whitespace_and_exponents_parse():
    e = parse_effect(' sensor_bias : p_static = 1e2 ')
    assert (e.effect, e.target, e.params['bias']) == ('sensor_bias', 'p_static', 100.0)


@pytest.mark.parametrize('spec, words', [
    ('buoyancy_offset', ['buoyancy_offset', 'EFFECT']),               # no '='
    ('bouyancy_offset=0.1', ['unknown effect', 'bouyancy_offset', 'buoyancy_offset']),
    ('thrust_loss=0.3', ['needs a target', 'ACTUATOR']),
    ('sensor_bias=0.3', ['needs a target', 'CHANNEL']),
    ('drag_scale:hull=1.2', ['takes no target']),
    ('cg_offset=0,0', ['3 number', 'got 2']),
    ('current=0,0,0,0', ['3 number', 'got 4']),
    ('buoyancy_offset=0.1,0.2', ['1 number', 'got 2']),
    ('buoyancy_offset=', ['1 number', 'got 0']),
    ('buoyancy_offset=abc', ['must be a number', 'abc']),
    ('buoyancy_offset=nan', ['finite']),
    ('cg_offset=0,inf,0', ['finite']),
    ('thrust_loss:jet1=1.5', ['[0, 1]', '1.5']),
    ('thrust_loss:jet1=-0.1', ['[0, 1]']),
    ('thruster_lag=-0.1', ['time_constant', '-0.1']),
    ('thruster_deadband=1', ['deadband']),
    ('drag_scale=-1', ['factor']),
    ('sensor_latency:depth=-0.5', ['latency']),
])
def test_parse_errors_name_the_spec_and_the_fault(spec, words):
    with pytest.raises(EffectError) as err:
        parse_effect(spec)
    msg = str(err.value)
    assert spec.split('=')[0].strip() in msg
    for w in words:
        assert w in msg, f'{w!r} not in {msg!r}'


def test_unknown_actuator_lists_the_valid_ones(params):
    with pytest.raises(EffectError, match='jet9.*jet1, jet2, jet3, jet4'):
        parse_effects(['thrust_loss:jet9=0.5'], params=params)
    with pytest.raises(EffectError, match='jet9'):
        apply_to_params(params, [Effect('thrust_loss', 'jet9', {'fraction': 0.5})])


def test_unknown_channel_lists_the_valid_ones():
    with pytest.raises(EffectError, match='dpeth.*depth, pitch'):
        parse_effects(['sensor_bias:dpeth=0.1'], channels=['depth', 'pitch'])


def test_effect_constructor_validates_like_the_parser():
    with pytest.raises(EffectError, match='must be in'):
        Effect('thrust_loss', 'jet1', {'fraction': 2.0})
    with pytest.raises(EffectError, match='needs 3 number'):
        Effect('cg_offset', None, {'x': 1.0})
    e = parse_effect('cg_offset=0,0,-0.002')
    assert e.with_values([0.0, 0.001, 0.0]).params['y'] == 0.001
    assert hash(e) == hash(parse_effect('cg_offset=0,0,-0.002'))


def test_apply_changes_only_the_copy(params):
    before = (params.mass.buoyancy_offset, params.mass.r_G.copy(),
              [t.gain for t in params.thrusters], [t.time_constant for t in params.thrusters],
              [t.deadband for t in params.thrusters], params.environment.current.copy(),
              params.hydro.drag_scale, params.hydro.added_mass_scale)
    effects = parse_effects(GOOD, params=params)
    new = apply_to_params(params, effects)
    # the nominal is untouched
    assert params.mass.buoyancy_offset == before[0]
    np.testing.assert_array_equal(params.mass.r_G, before[1])
    assert [t.gain for t in params.thrusters] == before[2]
    assert [t.time_constant for t in params.thrusters] == before[3]
    assert [t.deadband for t in params.thrusters] == before[4]
    np.testing.assert_array_equal(params.environment.current, before[5])
    assert (params.hydro.drag_scale, params.hydro.added_mass_scale) == before[6:]
    # the copy carries every plant effect in the stated units
    assert new.mass.buoyancy_offset == pytest.approx(before[0] - 0.1)
    np.testing.assert_allclose(new.mass.r_G, before[1] + [0, 0, -0.002])
    gains = {t.name: t.gain for t in new.thrusters}
    assert gains['jet2'] == pytest.approx(0.7 * before[2][1])
    assert gains['jet1'] == before[2][0]
    assert all(t.time_constant == 0.4 for t in new.thrusters)
    assert all(t.deadband == 0.12 for t in new.thrusters)
    np.testing.assert_allclose(new.environment.current, before[5] + [0.05, -0.02, 0.0])
    assert new.hydro.drag_scale == pytest.approx(1.3 * before[6])
    assert new.hydro.added_mass_scale == pytest.approx(0.8 * before[7])
    assert new.mass.m == params.mass.m and new.hull == params.hull


def test_sensor_effects_do_not_touch_the_plant(params):
    effects = parse_effects(['sensor_bias:depth=0.02', 'sensor_latency:u=0.1'])
    assert sensor_effects(effects) == effects
    new = apply_to_params(params, effects)
    assert new.mass == params.mass and new.thrusters == params.thrusters


def test_channel_bias_gain_latency():
    t = np.arange(0.0, 2.0, 0.02)
    x = np.sin(2.0 * t)
    out = apply_to_channels(t, {'depth': x, 'u': x},
                            parse_effects(['sensor_bias:depth=0.02', 'sensor_gain:depth=2',
                                           'sensor_latency:u=0.1']))
    np.testing.assert_allclose(out['depth'], 2.0 * x + 0.02)
    # a 0.1 s delay on a 50 Hz grid is exactly five samples
    np.testing.assert_allclose(out['u'][5:], x[:-5], atol=1e-12)
    with pytest.raises(EffectError, match='no measured channel `yaw`'):
        apply_to_channels(t, {'depth': x}, parse_effects(['sensor_bias:yaw=0.1']))
