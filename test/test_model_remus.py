"""REMUS 100 against Prestero (2001), and the `lancelet model coefficients` command.

Expected values: Prestero, "Verification of a six-degree of freedom simulation model for the
REMUS autonomous underwater vehicle" (MIT/WHOI 2001), table 4.2, combined coefficients, SI.
docs/model.md compares the whole table and explains the terms that differ.
"""
import json

import numpy as np
import pytest

from lancelet_ros.cli.main import main
from lancelet_ros.model.derivatives import KEYS, derivatives
from lancelet_ros.model.hydrodynamics import HydroModel
from lancelet_ros.model.params import load_vehicle

PRESTERO = {'X_udot': -0.93, 'Y_vdot': -35.5, 'M_qdot': -4.88, 'X_uu': -1.62,
            'Z_wdot': -35.5, 'N_rdot': -4.88, 'Y_rdot': 1.93, 'Z_qdot': -1.93,
            'M_wdot': -1.93, 'N_vdot': 1.93, 'K_pdot': -1.41e-2, 'Y_vv': -131.0,
            'Z_ww': -131.0}


@pytest.fixture(scope='module')
def remus():
    return HydroModel(load_vehicle('remus100'))


@pytest.fixture(scope='module')
def table(remus):
    return derivatives(remus, 1.5, 'total')


@pytest.mark.parametrize('key', ['X_udot', 'Y_vdot', 'M_qdot', 'X_uu'])
def test_issue_terms_within_10_percent(table, key):
    assert table[key] == pytest.approx(PRESTERO[key], rel=0.10)


@pytest.mark.parametrize('key', ['Z_wdot', 'N_rdot', 'Y_rdot', 'Z_qdot', 'M_wdot', 'N_vdot',
                                 'K_pdot', 'Y_vv', 'Z_ww'])
def test_further_terms_within_10_percent(table, key):
    # the added mass, crossflow and rotary damping terms Prestero computes the same way
    assert table[key] == pytest.approx(PRESTERO[key], rel=0.10)


def test_munk_moment_comes_from_C_A(remus):
    # appendix A: the added-mass part of N_uv is (Y_vdot - X_udot) u v's coefficient with
    # the sign of a destabilising moment; it is the difference between total and damping
    tot, dam = derivatives(remus, 1.5, 'total'), derivatives(remus, 1.5, 'damping')
    munk = tot['Y_vdot'] - tot['X_udot']          # Prestero: N_uva = -(X_udot - Y_vdot)
    assert tot['N_uv'] - dam['N_uv'] == pytest.approx(munk, rel=1e-6)
    assert tot['M_uw'] - dam['M_uw'] == pytest.approx(-munk, rel=1e-6)
    assert munk < 0                                  # destabilising in yaw (FLU and FRD)
    # Y_ur's added-mass part is X_udot (Prestero: Y_ura = X_udot)
    assert tot['Y_ur'] - dam['Y_ur'] == pytest.approx(tot['X_udot'], rel=1e-6)


def test_quadratic_terms_are_speed_independent_crossflow(remus):
    # crossflow drag does not depend on u, so Y_vv is the same at 0.5 and 2 m/s, while the
    # lift terms scale with u and the Y_uv coefficient stays the same
    a, b = derivatives(remus, 0.5, 'damping'), derivatives(remus, 2.0, 'damping')
    assert a['Y_vv'] == pytest.approx(b['Y_vv'], rel=1e-6)
    assert a['Y_uv'] == pytest.approx(b['Y_uv'], rel=1e-6)


def test_derivatives_bad_inputs(remus):
    with pytest.raises(ValueError, match='part'):
        derivatives(remus, 1.5, 'all')
    with pytest.raises(ValueError, match='trim speed'):
        derivatives(remus, -1.0)


def test_cli_coefficients_json(tmp_path, capsys):
    out = tmp_path / 'coef.json'
    assert main(['model', 'coefficients', '--vehicle', 'remus100', '--speed', '1.5',
                 '--json', str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc['vehicle'] == 'remus100' and doc['speed'] == 1.5
    for part in ('total', 'damping'):
        assert list(doc[part]) == KEYS and len(KEYS) == 38
        assert all(np.isfinite(v) for v in doc[part].values())
    assert doc['total']['X_udot'] == pytest.approx(-0.93, rel=0.1)
    text = capsys.readouterr().out
    assert 'Prestero' in text and 'X_uu' in text


def test_cli_bad_vehicle_and_speed(capsys):
    assert main(['model', 'coefficients', '--vehicle', 'no_such_vehicle']) == 2
    assert main(['model', 'coefficients', '--vehicle', 'remus100', '--speed', '0']) == 2
    assert 'speed' in capsys.readouterr().err
