"""Identification parameters by dotted path, and the vehicle file written back."""
import numpy as np
import pytest
import yaml
from _ident_fixtures import LANCELET, lancelet_doc

from lancelet_ros.ident.parameters import (
    ParameterError,
    ValueSetter,
    check_parameters,
    default_parameters,
    get_value,
    set_values,
    vehicle_with,
)
from lancelet_ros.ident.vehicle_file import edit_vehicle_text, format_number, write_vehicle_file
from lancelet_ros.model.params import load_vehicle, vehicle_from_dict


def test_values_by_path_and_the_loaders_defaults():
    doc = lancelet_doc()
    assert get_value(doc, 'hydrodynamics.scales.drag') == 1.0
    assert get_value(doc, 'mass.r_G.2') == -0.002
    assert get_value(doc, 'thrusters.units.jet2.position.1') == 0.03
    # keys the file leaves out read as the loader's defaults
    assert 'buoyancy_offset' not in doc['mass']
    assert get_value(doc, 'mass.buoyancy_offset') == 0.0
    assert get_value(doc, 'thrusters.units.jet2.gain') == 1.0           # from defaults
    assert get_value(doc, 'thrusters.units.jet2.time_constant') == 0.15
    assert get_value(doc, 'sensors.static_port.bias') == 0.0
    # a hull term's default is the model's own value (what an override replaces)
    p = load_vehicle(LANCELET)
    from lancelet_ros.model.vehicle import Vehicle
    assert get_value(doc, 'coefficients.Z_wdot') == pytest.approx(
        -Vehicle(p).M_A[2, 2], rel=1e-9)


def test_set_values_changes_a_copy_that_the_loader_reads():
    doc = lancelet_doc()
    before = yaml.safe_dump(doc)
    p = vehicle_with(doc, {'mass.buoyancy_offset': -0.1, 'thrusters.defaults.time_constant': 0.3,
                           'thrusters.units.jet3.gain': 0.7, 'mass.r_G.2': -0.004,
                           'sensors.gyro.bias.1': 0.01})
    assert yaml.safe_dump(doc) == before                  # the input is not changed
    assert p.mass.buoyancy_offset == -0.1
    assert p.mass.r_G[2] == -0.004
    assert [t.time_constant for t in p.thrusters] == [0.3] * 4
    assert [t.gain for t in p.thrusters] == [1.0, 1.0, 0.7, 1.0]
    assert p.sensors['gyro']['bias'] == [0.002, 0.01, 0.0015]


def test_a_value_setter_makes_what_set_values_makes_and_its_documents_stay_apart():
    doc = lancelet_doc()
    doc['sensors']['accelerometer']['bias'] = 0.01            # a scalar, widened
    before = yaml.safe_dump(doc)
    paths = ['mass.buoyancy_offset', 'thrusters.defaults.time_constant',
             'thrusters.units.jet3.gain', 'mass.r_G.2', 'sensors.gyro.bias.1',
             'sensors.accelerometer.bias.2']
    setter = ValueSetter(doc, paths)
    assert setter.values == [0.0, 0.15, 1.0, -0.002, -0.001, 0.01]
    first = [-0.1, 0.3, 0.7, -0.004, 0.01, 0.05]
    second = [0.2, 0.15, 1.0, -0.001, -0.001, 0.02]           # some at the file's values
    a, b = setter(first), setter(second)
    assert a == set_values(doc, dict(zip(paths, first)))
    assert b == set_values(doc, dict(zip(paths, second)))
    assert setter(setter.values) == set_values(doc, dict(zip(paths, setter.values)))
    # each document has its own values: building the second left the first as it was
    assert a['mass']['r_G'][2] == -0.004 and b['mass']['r_G'][2] == -0.001
    assert a['sensors']['accelerometer']['bias'] == [0.01, 0.01, 0.05]
    assert yaml.safe_dump(doc) == before                        # the input is not changed
    p = vehicle_from_dict(a)
    assert [t.gain for t in p.thrusters] == [1.0, 1.0, 0.7, 1.0]
    assert [t.time_constant for t in p.thrusters] == [0.3] * 4


def _packed(params):
    from lancelet_ros.model.vehicle import Vehicle, pack
    arrays = pack(Vehicle(params))
    return [a for a in arrays[:7]] + list(arrays[7])


@pytest.mark.parametrize('vehicle, path, factor', [
    ('lancelet_4jet', 'thrusters.units.jet3.gain', 0.7),
    ('lancelet_4jet', 'thrusters.defaults.time_constant', 2.0),
    ('lancelet_4jet', 'hydrodynamics.scales.drag', 1.5),
    ('lancelet_4jet', 'mass.r_G.2', 3.0),
    ('haizhe', 'lumped.linear_damping.5', 2.0),
    ('haizhe', 'thrusters.units.thr2.gain', 0.5),
    ('haizhe', 'mass.buoyancy_offset', 1.1),
])
def test_a_vehicle_loaded_like_another_is_the_one_loaded_afresh(vehicle, path, factor):
    # what a parameter set leaves alone is taken from the loaded base, and the vehicle is
    # the same as one loaded from its whole document: the kernel gets the same numbers
    from lancelet_ros.paths import read_yaml, vehicle_path
    doc = read_yaml(vehicle_path(vehicle), 'vehicle file')
    paths = [path, 'sensors.gyro.bias.0']
    setter = ValueSetter(doc, paths)
    base = vehicle_from_dict(setter.base)
    values = [setter.values[0] * factor + (0.01 if setter.values[0] == 0 else 0.0),
              setter.values[1]]
    changed = setter(values)
    like = vehicle_from_dict(changed, like=(setter.base, base))
    fresh = vehicle_from_dict(changed)
    # the base's vehicle built first: the like one's water model and thruster set are then
    # the base's where their sections are (model.vehicle._shared)
    from lancelet_ros.model.vehicle import Vehicle
    v_base, v_like = Vehicle(base), Vehicle(like)
    for a, b in zip(_packed(like), _packed(fresh)):
        np.testing.assert_array_equal(a, b)
    water = path.startswith(('hydrodynamics.', 'lumped.'))
    assert (v_like.hydro is v_base.hydro) == (not water)
    assert (v_like.thrusters is v_base.thrusters) == (not path.startswith('thrusters.'))
    assert like.sensors == fresh.sensors and like.coefficients == fresh.coefficients
    # not read again: the mass where the path is elsewhere, every thruster unit but one
    # whose value changed (all of them for a default they take)
    kept_units = sum(a is b for a, b in zip(like.thrusters, base.thrusters))
    if path.startswith('thrusters.'):
        assert like.mass is base.mass
        assert kept_units == (len(base.thrusters) - 1 if '.units.' in path else 0)
    else:
        assert kept_units == len(base.thrusters)
        assert (like.mass is base.mass) == (not path.startswith('mass.'))


def test_defaults_path_reaches_only_the_units_that_take_the_default():
    doc = lancelet_doc()
    doc['thrusters']['units'][1]['time_constant'] = 0.05     # jet2 sets its own
    p = vehicle_with(doc, {'thrusters.defaults.time_constant': 0.4})
    assert [t.time_constant for t in p.thrusters] == [0.4, 0.05, 0.4, 0.4]


def test_scalar_sensor_bias_is_widened_to_its_axes():
    doc = lancelet_doc()
    doc['sensors']['accelerometer']['bias'] = 0.01
    out = set_values(doc, {'sensors.accelerometer.bias.2': 0.05})
    assert out['sensors']['accelerometer']['bias'] == [0.01, 0.01, 0.05]


@pytest.mark.parametrize('path, words', [
    ('mass.nonsense', ['mass.nonsense', 'no key `nonsense`', 'have: m, r_G']),
    ('thrusters.units.jet9.gain', ['jet9', 'have: jet1, jet2, jet3, jet4']),
    ('mass.r_G.3', ['index 3 is out of range', '3 items']),
    ('hydrodynamics.axial.C_ss', ['C_ss', 'null', 'not a number']),
    ('name', ['`name`', 'not a number']),
    ('mass..m', ['empty key']),
    ('coefficients.Z_nonsense', ['no hydrodynamic term `Z_nonsense`']),
    ('hull.a.0', ['`hull.a` is 0.08', 'no key `0`']),
])
def test_a_path_that_is_not_a_number_of_the_file_names_itself(path, words):
    with pytest.raises(ParameterError) as err:
        get_value(lancelet_doc(), path, 'lancelet_4jet.yaml')
    for w in words:
        assert w in str(err.value)


def test_parameter_lists():
    doc = lancelet_doc()
    with pytest.raises(ParameterError, match='given twice'):
        check_parameters(doc, ['mass.r_G.2', 'mass.r_G.2'])
    with pytest.raises(ParameterError, match='no parameters to identify'):
        check_parameters(doc, [])
    assert default_parameters(doc) == []
    doc['identify'] = ['mass.buoyancy_offset', 'hydrodynamics.scales.drag']
    assert default_parameters(doc) == ['mass.buoyancy_offset', 'hydrodynamics.scales.drag']
    doc['identify'] = 3
    with pytest.raises(ParameterError, match='`identify` must be a list'):
        default_parameters(doc)


def test_numbers_are_written_as_yaml_floats():
    for v in (1e-5, 2.0, -0.00301234567891, 1.5e20):
        assert isinstance(yaml.safe_load(f'x: {format_number(v)}')['x'], float)
        assert float(format_number(v)) == pytest.approx(v, rel=1e-9)


def test_vehicle_file_keeps_everything_but_the_identified_values(tmp_path):
    with open(LANCELET) as f:
        text = f.read()
    doc = yaml.safe_load(text)
    values = {'hydrodynamics.scales.drag': 1.2345, 'mass.buoyancy_offset': -0.0625,
              'thrusters.units.jet2.gain': 0.875, 'mass.r_G.2': -0.0031,
              'sensors.gyro.bias.0': 0.0025, 'coefficients.Z_ww': -1.5}
    ident = set_values(doc, values)
    out = edit_vehicle_text(text, ident, values, header=['identified: test'])
    # every comment of the input survives, in order
    comments = [ln[ln.index('#'):] for ln in text.splitlines() if '#' in ln]
    out_comments = [ln[ln.index('#'):] for ln in out.splitlines() if '#' in ln]
    it = iter(out_comments)
    assert all(any(c == o for o in it) for c in comments)
    # only the lines of changed or added values differ
    changed = [a for a, b in zip(text.splitlines(), out.splitlines()[1:]) if a != b]
    assert len(out.splitlines()) == len(text.splitlines()) + 1 + 3   # header, 3 added keys
    assert 'null' in out                                    # nulls stay nulls
    assert changed
    path = tmp_path / 'vehicle.yaml'
    write_vehicle_file(str(LANCELET), ident, values, str(path))
    p = load_vehicle(str(path))                             # the loader accepts it
    assert p.hydro.drag_scale == 1.2345
    assert p.mass.buoyancy_offset == -0.0625
    assert [t.gain for t in p.thrusters] == [1.0, 0.875, 1.0, 1.0]
    assert p.coefficients['Z_ww'] == -1.5
    assert np.allclose(p.sensors['gyro']['bias'], [0.0025, -0.001, 0.0015])
    # unchanged text when nothing is identified
    assert edit_vehicle_text(text, doc, []) == text
