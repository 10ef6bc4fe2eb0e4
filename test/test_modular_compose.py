"""Composing a vehicle from sections (lancelet_ros.modular.compose, sections): geometry and
mass of the one-piece hull, superposition in the normal-force axes (and not in the lift
axes), refused section lists, and the file every command reads."""
import math
import os
import shutil

import numpy as np
import pytest
import yaml

from lancelet_ros.model.derivatives import term_values
from lancelet_ros.model.hull import HullGeometry
from lancelet_ros.model.hydrodynamics import HydroModel
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import Vehicle
from lancelet_ros.modular.axes import (
    KINDS,
    TERMS,
    NormalForceCoefficients,
    lift_axes_sum,
    to_lift_axes,
)
from lancelet_ros.modular.compose import compose, write_vehicle
from lancelet_ros.modular.sections import SectionError, hull_coefficients, library_dir


def _library(tmp_path, **sections) -> str:
    """A copy of config/sections/ with `sections` {name: document} added or replaced."""
    lib = tmp_path / 'sections'
    shutil.copytree(library_dir(), lib)
    for name, doc in sections.items():
        with open(lib / f'{name}.yaml', 'w') as f:
            yaml.safe_dump({'name': name, **doc}, f)
    return str(lib)


def _mid(length, m=None, d=0.07):
    doc = {'kind': 'mid', 'diameter': d, 'geometry': {'length': length}}
    doc['mass'] = {'m': m if m is not None else 0.99 * 1000 * math.pi * (d / 2) ** 2 * length}
    return doc


def test_a1_m1_b1_is_the_lancelet_4jet_hull():
    comp = compose('A1,M1,B1')
    ref = load_vehicle('lancelet_4jet')
    h, r = comp.hull, ref.hull
    for k in ('a', 'a_offset', 'b', 'c', 'c_offset', 'n', 'theta', 'd', 'strips'):
        assert getattr(h, k) == pytest.approx(getattr(r, k), abs=1e-12), k
    assert h.x_cb == pytest.approx(r.x_cb, abs=1e-4)        # the file rounds it to 0.1 mm
    assert comp.m == pytest.approx(ref.mass.m, abs=2e-3)
    jets = {u['name']: u['position'] for u in comp.doc['thrusters']['units']}
    for t in ref.thrusters:
        np.testing.assert_allclose(jets[t.name], t.position, atol=1e-4)


def test_cb_is_the_centroid_of_the_one_piece_hull():
    for names in ('A1,M1,B1', 'A2,M1,B2', 'A1,P1,M1,B2'):
        comp = compose(names)
        geom = HullGeometry(comp.hull)
        assert abs(geom.x_centroid) < 1e-12 * geom.length, names
        assert sum(p.section.volume for p in comp.placements) == pytest.approx(
            geom.volume, rel=1e-12)


def test_mass_properties_equal_the_one_piece_hull(tmp_path):
    """Sections that are uniform solids of one density, their CG and inertia left to the
    library: summed and moved to the CB they are the uniform one-piece hull's, integrated
    here over the hull at once (m = rho_s V, Ixx = rho_s int pi R^4 / 2,
    Iyy = rho_s int pi R^2 (R^2 / 4 + x^2) about the CB). The mid-body is cut in two."""
    rho_s = 1020.0
    lib = _library(tmp_path, Q1=_mid(0.12), Q2=_mid(0.18))
    from lancelet_ros.modular.sections import load_section
    docs = {}
    for n in ('A1', 'Q1', 'Q2', 'B1'):
        s = load_section(n, lib)
        with open(os.path.join(lib, f'{n}.yaml')) as f:
            doc = yaml.safe_load(f)
        doc['mass'] = {'m': rho_s * s.volume}
        docs[n] = doc
    lib = _library(tmp_path / 'solid', **docs)
    comp = compose('A1,Q1,Q2,B1', library=lib)
    geom = HullGeometry(comp.hull)
    m = rho_s * geom.volume
    Ixx = rho_s * geom.integrate(lambda x, R: 0.5 * math.pi * R**4)
    Iyy = rho_s * geom.integrate(lambda x, R: math.pi * R**2 * (R**2 / 4 + x**2))
    assert comp.m == pytest.approx(m, rel=1e-12)
    assert np.max(np.abs(comp.r_G)) < 1e-12                  # CG of a uniform solid = CB
    np.testing.assert_allclose(comp.inertia, np.diag([Ixx, Iyy, Iyy]), rtol=1e-10,
                               atol=1e-15)
    # the same hull as the library's one M1 (x_cb to round-off: the volumes add in pieces)
    one = compose('A1,M1,B1')
    assert comp.hull.x_cb == pytest.approx(one.hull.x_cb, rel=1e-14)
    assert comp.hull == one.hull.__class__(**{**one.hull.__dict__, 'x_cb': comp.hull.x_cb})


def test_section_coefficients_superpose_in_the_normal_force_axes(tmp_path):
    """Sections about their joints, moved to the CB and added, are the one-piece hull's
    coefficients integrated at once about its CB (sections.hull_coefficients)."""
    lib = _library(tmp_path, Q1=_mid(0.07), Q2=_mid(0.13), Q3=_mid(0.10))
    for names in ('A1,M1,B1', 'A2,M1,B2', 'A1,Q1,Q2,Q3,B2', 'A2,P1,M1,B1'):
        comp = compose(names, library=lib)
        whole = hull_coefficients(HullGeometry(comp.hull), comp.family)
        parts = comp.geometry_hull()
        for k in KINDS:
            assert getattr(parts, k) == pytest.approx(getattr(whole, k), rel=1e-10,
                                                      abs=1e-12), (names, k)
        # and they are what the composed file gives the plant (both planes)
        assert comp.coefficients['vertical'] == parts


def test_section_coefficients_do_not_superpose_in_the_lift_axes():
    """Each section's lift is across its own local flow: summed as if it were across the
    body axis, the moment curve slope misses the sections' drag times their arms
    (-sum dx_i C_D0_i), the lift's pitching coefficient gains it, and so on."""
    comp = compose('A1,M1,B1')
    d = comp.family.d
    parts = [(to_lift_axes(p.own), p.x_joint / d) for p in comp.placements]
    naive = lift_axes_sum(parts)
    whole = to_lift_axes(hull_coefficients(HullGeometry(comp.hull), comp.family))
    drag_arm = sum(dx * c.C_D0 for c, dx in parts)
    assert naive.C_m_alpha - whole.C_m_alpha == pytest.approx(-drag_arm, rel=1e-9)
    assert naive.C_L_q - whole.C_L_q == pytest.approx(drag_arm, rel=1e-9)
    for k in ('C_m_alpha', 'C_L_q', 'C_m_q'):
        a, b = getattr(naive, k), getattr(whole, k)
        assert abs(a - b) > 1e-3 * max(abs(b), 1e-2), k       # not round-off: a real miss
    # the slope of the lift and the zero-lift drag happen to add at alpha = 0
    assert naive.C_L_alpha == pytest.approx(whole.C_L_alpha, rel=1e-10)
    assert naive.C_D0 == pytest.approx(whole.C_D0, rel=1e-10)


def test_nose_alone_has_the_slender_body_normal_force_slope():
    """A pointed nose ending at full diameter: C_N_alpha = 2 per rad of potential flow
    (Munk) plus its viscous share; the cylinder only the viscous one."""
    comp = compose('A1,M1,B1')
    nose, mid = comp.placements[0], comp.placements[1]
    fam = comp.family
    c_r = fam.C_ydbeta_per_rad_per_ld
    planform = nose.section.nodes()
    s, w = planform
    P0 = float(np.sum(w * 2 * nose.section.radius(s)))
    assert nose.own.C_N_alpha == pytest.approx(2.0 + c_r * P0 / fam.area, rel=1e-12)
    assert mid.own.C_N_alpha == pytest.approx(c_r * fam.d * 0.30 / fam.area, rel=1e-12)


@pytest.mark.parametrize('names, message', [
    ('A1,M9,B1', "unknown section 'M9'"),
    ('M1,B1', 'missing nose'),
    ('A1,M1', 'missing tail'),
    ('M1,A1,B1', 'nose A1 must be the first hull section'),
    ('A1,B1,M1', 'tail B1 must be the last hull section'),
    ('A1,A2,M1,B1', 'more than one nose: A1, A2'),
    ('A1,M1,B1,B2', 'more than one tail: B1, B2'),
    ('', 'no sections'),
])
def test_bad_section_lists_are_refused_by_name(names, message):
    with pytest.raises(SectionError, match=message):
        compose(names)


def test_diameter_mismatch_is_refused(tmp_path):
    lib = _library(tmp_path, M8=_mid(0.2, d=0.08))
    with pytest.raises(SectionError, match=r'diameter mismatch: section M8 is 0.08 m'):
        compose('A1,M8,B1', library=lib)
    # the same module at the family's diameter fits
    lib = _library(tmp_path / 'ok', M8=_mid(0.2))
    assert compose('A1,M8,B1', library=lib).hull.b == pytest.approx(0.2)


def test_appendage_without_its_host_is_refused(tmp_path):
    lib = _library(tmp_path, F9={'kind': 'appendage', 'host': 'P1', 'mass': {'m': 0.0},
                                 'fins': []})
    with pytest.raises(SectionError, match="appendage F9 rides on 'P1'"):
        compose('A1,M1,B1,F9', library=lib)


def test_bad_section_files_name_the_key(tmp_path):
    lib = _library(tmp_path, M7={'kind': 'mid', 'diameter': 0.07, 'geometry': {'length': -1},
                                 'mass': {'m': 1.0}},
                   M6={'kind': 'middle', 'diameter': 0.07})
    with pytest.raises(SectionError, match=r'M7.yaml: geometry: `length` must be > 0'):
        compose('A1,M7,B1', library=lib)
    with pytest.raises(SectionError, match='`kind` must be one of'):
        compose('A1,M6,B1', library=lib)


def test_composed_file_is_a_vehicle_with_the_composed_linear_terms(tmp_path):
    comp = compose('A2,P1,M1,B2')
    path = write_vehicle(comp, str(tmp_path / 'v.yaml'))
    params = load_vehicle(path)
    v = Vehicle(params)
    x = v.initial_state(position=(0, 0, -2), nu=[0.4, 0.02, -0.01, 0.0, 0.05, -0.1])
    u = np.full(v.n_u, 0.3)
    np.testing.assert_allclose(v.derivatives(0.0, x, u), v.derivatives_fast(0.0, x, u),
                               rtol=1e-9, atol=1e-9)
    # the plant's own derivative table gives back the composed terms (overrides are exact)
    model = HydroModel(params)
    got = term_values(model.wrench, TERMS, model.trim_speed, model.length)
    for t in TERMS:
        assert got[t] == pytest.approx(comp.doc['coefficients'][t], rel=1e-8, abs=1e-12), t
    with open(path) as f:
        doc = yaml.safe_load(f)
    assert doc['modular']['sections'] == ['A2', 'P1', 'M1', 'B2']
    assert doc['identify'] == [f'coefficients.{t}' for t in TERMS]


def test_fins_add_by_component_composition():
    """F1's terms are the plant's fin model's: the composed vehicle with them has the bare
    hull's coefficients plus exactly the fins' share, and a more stable moment slope."""
    bare, finned = compose('A1,M1,B1'), compose('A1,M1,B1,F1')
    assert len(finned.doc['appendages']) == 4 and not bare.doc['appendages']
    for plane in ('vertical', 'horizontal'):
        want = bare.coefficients[plane] + finned.fins[plane]
        assert finned.coefficients[plane].as_dict() == pytest.approx(want.as_dict(),
                                                                     rel=1e-12)
    f = finned.fins['vertical']
    assert f.C_N_alpha > 0 and f.C_m_alpha < 0           # aft fins: lift, stabilising
    assert finned.hull == bare.hull


def test_cli_compose_writes_a_file_and_refuses_a_bad_list(tmp_path, capsys):
    from lancelet_ros.cli.main import main
    out = tmp_path / 'v.yaml'
    assert main(['model', 'compose', '--sections', 'A1,M1,B2', '--out', str(out),
                 '--json', str(tmp_path / 'c.json')]) == 0
    assert load_vehicle(str(out)).name == 'lancelet_A1M1B2'
    assert main(['model', 'compose', '--sections', 'A1,M1', '--out', str(out)]) == 2
    assert 'missing tail' in capsys.readouterr().err


def test_composed_coefficients_are_physical():
    for names in ('A1,M1,B1', 'A2,M1,B2', 'A1,P1,M1,B1,F1'):
        c = compose(names).coefficients['vertical']
        assert c.C_N_alpha > 0 and c.C_A0 > 0
        assert c.C_m_alpha > 0                # finless: the Munk moment destabilises
        assert c.C_m_q < 0                    # rotation is damped
    assert isinstance(c, NormalForceCoefficients)
