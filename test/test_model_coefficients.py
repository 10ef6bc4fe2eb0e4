"""`coefficients:` overrides: the model's own derivative equals the file's value, each override
changes its own term only, the CLI shows them, and bad entries are named with the file."""
import copy
import json
import os

import numpy as np
import pytest
import yaml

from lancelet_ros.cli.main import main
from lancelet_ros.model.derivatives import KEYS, derivatives
from lancelet_ros.model.hydrodynamics import water_model
from lancelet_ros.model.params import VehicleFileError, vehicle_from_dict
from lancelet_ros.model.terms import ADDED_MASS, DAMPING, DISSIPATIVE
from lancelet_ros.paths import read_yaml, vehicle_path

DAMPING_NAMES = [name for name, *_ in DAMPING]
LUMPED_ROV = os.path.join(os.path.dirname(__file__), 'fixtures', 'vehicles', 'lumped_rov.yaml')


def doc_of(name: str) -> dict:
    return read_yaml(vehicle_path(name), 'vehicle file', VehicleFileError)


def model_of(doc: dict, source: str = 'test.yaml'):
    return water_model(vehicle_from_dict(doc, source))


def with_coefficients(doc: dict, coefficients: dict) -> dict:
    out = copy.deepcopy(doc)
    out['coefficients'] = coefficients
    return out


def table(model):
    return derivatives(model)


def close(a: float, b: float, scale: float) -> bool:
    return abs(a - b) <= 1e-7 * max(abs(b), scale)


@pytest.mark.parametrize('name', ['remus100', 'lancelet_4jet'])
def test_every_damping_term_overridden_at_once_is_the_models_derivative(name):
    doc = doc_of(name)
    base = table(model_of(doc))
    # new values away from the geometry's, dissipative terms kept <= 0
    new = {k: 1.3 * base[k] - 0.1 if k in DISSIPATIVE else 0.7 * base[k] + 0.2
           for k in DAMPING_NAMES}
    model = model_of(with_coefficients(doc, new))
    got = table(model)
    scale = max(abs(v) for v in new.values())
    for k in DAMPING_NAMES:
        assert close(got[k], new[k], scale), (k, got[k], new[k])
    for k in ADDED_MASS:                      # untouched
        assert got[k] == base[k]
    assert set(model.overrides) == set(new)
    assert model.overrides['Z_ww'].replaces == pytest.approx(base['Z_ww'], rel=1e-12)


@pytest.mark.parametrize('term', ['Z_ww', 'M_q', 'N_uv', 'X_uu', 'Y_r', 'M_uq', 'K_pp'])
def test_one_override_changes_that_term_only(term):
    doc = doc_of('remus100')
    base = table(model_of(doc))
    value = base[term] - 0.5 if term in DISSIPATIVE else base[term] + 0.5
    got = table(model_of(with_coefficients(doc, {term: value})))
    scale = max(abs(v) for v in base.values())
    for k in KEYS:
        expect = value if k == term else base[k]
        assert abs(got[k] - expect) <= 1e-9 * scale, (k, got[k], expect)


def test_added_mass_override_replaces_entries_symmetric_and_moves_the_munk_moment():
    doc = doc_of('remus100')
    base = table(model_of(doc))
    m = model_of(with_coefficients(doc, {'Y_vdot': -40.0, 'N_vdot': 2.5, 'X_udot': -1.2}))
    assert m.M_A[1, 1] == 40.0 and m.M_A[0, 0] == 1.2
    assert m.M_A[5, 1] == m.M_A[1, 5] == -2.5                    # its mirror Y_rdot too
    assert np.array_equal(m.M_A, m.M_A.T)
    got = table(m)
    assert got['Y_vdot'] == -40.0 and got['Y_rdot'] == 2.5 and got['N_vdot'] == 2.5
    # C_A follows M_A: the Munk part of N_uv is Y_vdot - X_udot
    munk_before = base['Y_vdot'] - base['X_udot']
    assert got['N_uv'] - base['N_uv'] == pytest.approx((-40.0 + 1.2) - munk_before, rel=1e-6)
    # an override of a term C_A contributes to holds with the overridden M_A
    m2 = model_of(with_coefficients(doc, {'Y_vdot': -40.0, 'N_uv': -20.0}))
    assert table(m2)['N_uv'] == pytest.approx(-20.0, rel=1e-9)


def test_scales_multiply_the_overridden_terms():
    doc = with_coefficients(doc_of('remus100'), {'Z_ww': -100.0, 'M_qdot': -6.0})
    doc['hydrodynamics']['scales'] = {'drag': 2.0, 'added_mass': 0.5}
    got = table(model_of(doc))
    assert got['Z_ww'] == pytest.approx(-200.0, rel=1e-9)
    assert got['M_qdot'] == pytest.approx(-3.0, rel=1e-12)


def test_speed_terms_damp_backing_up_as_going_forward():
    # the correction of Y_uv scales with |u|: more sideslip damping resists v both ways
    doc = doc_of('remus100')
    base, stiffer = model_of(doc), model_of(with_coefficients(doc, {'Y_uv': -80.0}))
    for u in (1.0, -1.0):
        nu = np.array([u, 0.1, 0.0, 0.0, 0.0, 0.0])
        extra = stiffer.damping(nu) - base.damping(nu)
        assert extra[1] == pytest.approx(-(80.0 - 43.87) * 1.0 * 0.1, rel=1e-3)


def test_lumped_terms_can_be_overridden_too():
    doc = read_yaml(LUMPED_ROV, 'vehicle file', VehicleFileError)
    got = table(model_of(with_coefficients(doc, {'Z_w': -7.0, 'N_v': 0.3, 'Y_rdot': 0.01})))
    assert got['Z_w'] == pytest.approx(-7.0, rel=1e-9)
    assert got['N_v'] == pytest.approx(0.3, rel=1e-9)
    assert got['Y_rdot'] == got['N_vdot'] == 0.01
    assert got['Z_ww'] == pytest.approx(-15.0, rel=1e-9)    # the file's lumped value stays


def test_cli_shows_overridden_terms(tmp_path, capsys):
    doc = with_coefficients(doc_of('remus100'), {'Z_ww': -100.0, 'M_q': -3.0})
    path = tmp_path / 'remus_identified.yaml'
    path.write_text(yaml.safe_dump(doc))
    out = tmp_path / 'coef.json'
    assert main(['model', 'coefficients', '--vehicle', str(path), '--json', str(out)]) == 0
    j = json.loads(out.read_text())
    assert set(j['overridden']) == {'Z_ww', 'M_q'}
    assert j['overridden']['Z_ww']['value'] == -100.0
    assert j['overridden']['Z_ww']['replaces'] == pytest.approx(-132.2, rel=1e-3)
    assert j['total']['Z_ww'] == pytest.approx(-100.0, rel=1e-9)
    assert j['total']['M_q'] == pytest.approx(-3.0, rel=1e-9)
    text = capsys.readouterr().out
    line = next(ln for ln in text.splitlines() if ln.startswith('Z_ww '))
    assert 'overridden -100' in line and 'replaces -132.2' in line
    assert 'overridden' not in next(ln for ln in text.splitlines() if ln.startswith('Y_vv '))


@pytest.mark.parametrize('coefficients, match', [
    ({'Z_wwx': -1.0}, r'test\.yaml: `coefficients\.Z_wwx` is not a coefficient name'),
    ({'Z_ww': 5.0}, r'test\.yaml: `coefficients\.Z_ww` must be <= 0 .*adds energy'),
    ({'M_q': 0.1}, r'`coefficients\.M_q` must be <= 0'),
    ({'Y_vdot': 1.0}, r'`coefficients\.Y_vdot` must be <= 0'),
    ({'Z_ww': 'big'}, r'`coefficients\.Z_ww` must be a number'),
    ({'Z_ww': None}, r'`coefficients\.Z_ww` must be a number'),
    ({'Y_rdot': 1.0, 'N_vdot': 2.0}, (r'`coefficients\.N_vdot` = 2\.0 and '
                                      r'`coefficients\.Y_rdot` = 1\.0 are the same entry')),
])
def test_bad_coefficients_are_named_with_the_file(coefficients, match):
    with pytest.raises(VehicleFileError, match=match):
        vehicle_from_dict(with_coefficients(doc_of('remus100'), coefficients), 'test.yaml')


def test_indefinite_added_mass_is_named():
    doc = with_coefficients(doc_of('remus100'), {'Y_rdot': 30.0})
    with pytest.raises(VehicleFileError, match=r'test\.yaml: `coefficients` Y_rdot make the '
                                               r'added-mass matrix M_A indefinite'):
        model_of(doc)
