"""The standard reference model method (lancelet_ros.modular.reference) and its verification
against synthetic trials (`lancelet model compose --report`, thesis 5.6)."""
import copy
import json
import os

import numpy as np
import pytest
import yaml

from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import Vehicle
from lancelet_ros.modular.axes import KINDS, PLANES, TERMS, NormalForceCoefficients
from lancelet_ros.modular.compose import compose, write_vehicle
from lancelet_ros.modular.sections import SectionError

# identified-looking values, different per plane (an identification fits each plane's terms)
IDENTIFIED = {'Z_uw': -4.61, 'Z_uq': -0.208, 'M_uw': 1.354, 'M_uq': -0.1193, 'X_uu': -0.3731,
              'Y_uv': -4.55, 'Y_ur': 0.221, 'N_uv': -1.362, 'N_ur': -0.1201}


def _reference(tmp_path, names='A1,M1,B1', values=IDENTIFIED) -> str:
    """A reference file as `lancelet identify` leaves one: the composed vehicle with its
    `coefficients:` replaced by identified values."""
    comp = compose(names)
    path = write_vehicle(comp, str(tmp_path / 'ref_geometry.yaml'))
    with open(path) as f:
        doc = yaml.safe_load(f)
    doc['coefficients'] = dict(values)
    out = tmp_path / 'reference.yaml'
    with open(out, 'w') as f:
        yaml.safe_dump(doc, f, sort_keys=False)
    return str(out)


def test_composing_the_reference_sections_reproduces_the_reference(tmp_path):
    ref_path = _reference(tmp_path)
    comp = compose('A1,M1,B1', reference=ref_path)
    assert comp.method == 'reference'
    for t in TERMS:
        assert comp.doc['coefficients'][t] == pytest.approx(IDENTIFIED[t], rel=1e-12), t
    out = write_vehicle(comp, str(tmp_path / 'again.yaml'))
    a, b = load_vehicle(out), load_vehicle(ref_path)
    assert a.hull == b.hull
    assert a.mass.m == b.mass.m
    np.testing.assert_array_equal(a.mass.r_G, b.mass.r_G)
    np.testing.assert_array_equal(a.mass.inertia, b.mass.inertia)
    va, vb = Vehicle(a), Vehicle(b)
    np.testing.assert_array_equal(va.M, vb.M)
    rng = np.random.default_rng(5)
    for _ in range(20):
        nu = rng.normal(scale=[0.5, 0.1, 0.1, 0.3, 0.3, 0.3])
        x = va.initial_state(position=(0, 0, -2), rpy=rng.uniform(-0.5, 0.5, 3), nu=nu)
        u = rng.uniform(-1, 1, va.n_u)
        np.testing.assert_allclose(va.derivatives(0.0, x, u), vb.derivatives(0.0, x, u),
                                   rtol=1e-12, atol=1e-12)
    # every offset is zero: each section replaces itself
    for o in comp.offsets:
        assert o.section == o.replaced and o.offset == NormalForceCoefficients()


def test_prediction_is_reference_plus_offsets_moved_to_the_new_cb(tmp_path):
    """C_new = geometry(new) + (C_ref - geometry(ref)) carried at the nose joint: written
    out here from the compositions, against the method's bookkeeping by offsets."""
    ref_path = _reference(tmp_path)
    ref_geo = compose('A1,M1,B1')
    d = ref_geo.family.d
    for names in ('A2,M1,B1', 'A1,M1,B2', 'A2,M1,B2'):
        new_geo = compose(names)
        pred = compose(names, reference=ref_path)
        for plane in PLANES:
            R = NormalForceCoefficients.from_derivatives(IDENTIFIED, 1000.0, d, plane)
            E = (R - ref_geo.coefficients[plane]).moved(-ref_geo.x_datum / d)
            want = new_geo.coefficients[plane] + E.moved(new_geo.x_datum / d)
            got = pred.coefficients[plane]
            for k in KINDS:
                assert getattr(got, k) == pytest.approx(getattr(want, k), rel=1e-10,
                                                        abs=1e-12), (names, plane, k)
        # the offset rows are section minus the one it replaces, about their joints
        rows = {o.role: o for o in pred.offsets}
        new = {p.kind: p for p in new_geo.placements}
        old = {p.kind: p for p in ref_geo.placements}
        for role in ('nose', 'tail'):
            assert rows[role].offset == new[role].own - old[role].own


def test_added_module_is_an_offset_of_its_own(tmp_path):
    ref_path = _reference(tmp_path)
    pred = compose('A1,P1,M1,B1', reference=ref_path)
    added = [o for o in pred.offsets if o.replaced is None or o.section != o.replaced]
    assert [(o.role, o.section, o.replaced) for o in added] == [('mid', 'P1', None)]
    p1 = next(p for p in pred.placements if p.name == 'P1')
    assert added[0].offset == p1.own


def test_reference_without_its_sections_is_refused(tmp_path):
    with pytest.raises(SectionError, match='modular.sections'):
        compose('A1,M1,B1', reference='lancelet_4jet')


def test_reference_without_coefficients_falls_back_to_its_model(tmp_path):
    """A reference whose file gives no terms predicts like geometry-only composition but
    with the plant's own whole-hull terms as the 'identified' ones."""
    comp = compose('A1,M1,B1')
    path = write_vehicle(comp, str(tmp_path / 'g.yaml'))
    with open(path) as f:
        doc = yaml.safe_load(f)
    del doc['coefficients']
    with open(tmp_path / 'bare.yaml', 'w') as f:
        yaml.safe_dump(doc, f)
    pred = compose('A1,M1,B1', reference=str(tmp_path / 'bare.yaml'))
    assert pred.reference.from_model == list(TERMS)
    # the plant's own Z_uw (Hoerner's body lift on the whole hull), not the sections'
    from lancelet_ros.modular.compose import plant_terms
    assert pred.doc['coefficients']['Z_uw'] == pytest.approx(plant_terms(doc)['Z_uw'],
                                                             rel=1e-9)


def test_modular_package_never_reads_the_synthetic_truth():
    from lancelet_ros import modular
    folder = os.path.dirname(modular.__file__)
    for name in os.listdir(folder):
        if name.endswith('.py'):
            with open(os.path.join(folder, name)) as f:
                text = f.read()
            assert 'synthetic_truth' not in text and 'lancelet_sections' not in text, name


# ---- the verification (thesis 5.6): synthetic trials, identification, prediction -----------

# Where the method misses by more than 10%, and why (docs/modular.md): tail B2 separates
# more than B1 (a larger hidden correction), and the method carries B1's correction over;
# the normal-force pitching coefficient takes it with the tail's arm from the CB.
KNOWN_MISSES = {('A1B2', 'C_N_q'), ('A2B2', 'C_N_q')}


@pytest.fixture(scope='module')
def report(tmp_path_factory):
    from lancelet_ros.cli.compose_report import run_report
    out = tmp_path_factory.mktemp('compose_report')
    rep = run_report(str(out), plot=False)
    with open(out / 'details.json') as f:
        details = json.load(f)
    return out, rep, details


def test_report_has_every_configuration_and_coefficient(report):
    out, rep, _details = report
    assert list(rep) == ['A1B1', 'A2B1', 'A1B2', 'A2B2']
    for coefs in rep.values():
        assert list(coefs) == list(KINDS)
        for v in coefs.values():
            assert set(v) == {'predicted', 'geometry', 'identified'}
    with open(out / 'report.json') as f:
        assert json.load(f) == rep
    assert (out / 'report.md').stat().st_size > 0
    assert (out / 'reference' / 'vehicle.yaml').exists()


def test_identification_recovers_the_synthetic_truth(report):
    """The identified values are the yardstick: within 5% of the hidden truth."""
    _out, rep, details = report
    for cfg, coefs in rep.items():
        truth = details['configs'][cfg]['truth']
        for c, v in coefs.items():
            assert v['identified'] == pytest.approx(truth[c], rel=0.05), (cfg, c)


def test_prediction_beats_geometry_and_is_within_10_percent(report):
    _out, rep, _details = report
    for cfg in ('A2B1', 'A1B2', 'A2B2'):
        for c, v in rep[cfg].items():
            err_p = abs(v['predicted'] - v['identified']) / abs(v['identified'])
            err_g = abs(v['geometry'] - v['identified']) / abs(v['identified'])
            assert err_p < err_g, (cfg, c, err_p, err_g)
            if (cfg, c) in KNOWN_MISSES:
                assert err_p < 0.2, (cfg, c, err_p)
            else:
                assert err_p <= 0.10, (cfg, c, err_p)


def test_predicted_vehicle_flies_like_the_identified_one(report):
    """Figures 5.6-5.9: on held-out commands, open loop, the predicted vehicle stays far
    closer to the trial than the geometry-only one."""
    _out, _rep, details = report
    for cfg, dc in details['configs'].items():
        nrms = dc['replay_nrms']
        for ch in ('yaw', 'pitch', 'r', 'q'):
            assert nrms['predicted'][ch] < 0.5 * nrms['geometry'][ch], (cfg, ch)


def test_report_reference_file_predicts_through_the_cli(report, tmp_path):
    from lancelet_ros.cli.main import main
    out, rep, _ = report
    ref = out / 'reference' / 'vehicle.yaml'
    path = tmp_path / 'a2b2.yaml'
    assert main(['model', 'compose', '--sections', 'A2,M1,B2', '--reference', str(ref),
                 '--out', str(path)]) == 0
    with open(path) as f:
        doc = yaml.safe_load(f)
    got = NormalForceCoefficients.from_dict(doc['modular']['coefficients']['vertical'])
    want = copy.deepcopy(rep['A2B2'])
    h = NormalForceCoefficients.from_dict(doc['modular']['coefficients']['horizontal'])
    for k in KINDS:
        assert 0.5 * (getattr(got, k) + getattr(h, k)) == pytest.approx(
            want[k]['predicted'], rel=1e-12)
