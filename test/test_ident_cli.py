"""`lancelet identify`: the files it writes, and its errors."""
import json
import os
import shutil

import numpy as np
import pytest
import yaml
from _ident_fixtures import LANCELET, lancelet_doc, synthetic_log, zigzag_commands

from lancelet_ros.cli.main import main
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.trials.trial_csv import write_csv

KEYS = {'params', 'correlation', 'fit', 'validation', 'warnings', 'converged', 'iterations'}
TRUTH = {'hydrodynamics.scales.drag': 1.25, 'mass.buoyancy_offset': -0.06}


@pytest.fixture(scope='module')
def trials(tmp_path_factory):
    d = tmp_path_factory.mktemp('trials')
    doc = lancelet_doc()
    U = zigzag_commands(20.0, 50.0)
    paths = []
    for i, part in enumerate((U[:500], U[500:])):
        log = synthetic_log(doc, TRUTH, np.array(part), 0.02, noise=0.5, seed=i)
        paths.append(write_csv(str(d / f'trial{i}.csv'), log.columns))
    return paths


def test_identify_writes_result_json_vehicle_yaml_and_plots(trials, tmp_path, capsys):
    out = tmp_path / 'out'
    rc = main(['identify', '--vehicle', LANCELET, '--trial', trials[0], '--validate',
               trials[1], '--params', ','.join(TRUTH), '--out', str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert 'iteration 1' in cap.err and 'lambda' in cap.err        # progress on stderr
    with open(out / 'result.json') as f:
        res = json.load(f)
    assert set(res) == KEYS
    for name, v in TRUTH.items():
        assert res['params'][name]['estimate'] == pytest.approx(v, rel=0.05)
        assert res['params'][name]['stderr'] > 0
    assert res['correlation']['names'] == list(TRUTH)
    assert res['validation']['depth']['nrms_identified'] < \
        res['validation']['depth']['nrms_nominal']
    # every other command reads the identified vehicle, and its comments are the input's
    p = load_vehicle(str(out / 'vehicle.yaml'))
    assert p.hydro.drag_scale == pytest.approx(res['params']['hydrodynamics.scales.drag']
                                               ['estimate'])
    text = (out / 'vehicle.yaml').read_text()
    assert '# Lancelet micro AUV, four jet drives' in text and '# assumed' in text
    assert os.path.exists(out / 'fit_0_trial0.png')
    assert os.path.exists(out / 'validate_0_trial1.png')
    rc = main(['trial', '--vehicle', str(out / 'vehicle.yaml'), '--maneuver', 'surge',
               '--duration', '2', '--no-plot', '--out', str(tmp_path / 'again')])
    assert rc == 0


def test_the_vehicle_files_identify_list_is_the_default(trials, tmp_path, capsys):
    vehicle = tmp_path / 'v.yaml'
    shutil.copy(LANCELET, vehicle)
    with open(vehicle, 'a') as f:
        f.write('\nidentify: [mass.buoyancy_offset]   # what a calibration fits\n')
    rc = main(['identify', '--vehicle', str(vehicle), '--trial', trials[0], '--no-plot',
               '--prior', 'empirical', '--out', str(tmp_path / 'o')])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    res = json.loads((tmp_path / 'o' / 'result.json').read_text())
    assert list(res['params']) == ['mass.buoyancy_offset']
    assert 'none of the parameters is a hull term' in cap.err
    back = yaml.safe_load((tmp_path / 'o' / 'vehicle.yaml').read_text())
    assert back['identify'] == ['mass.buoyancy_offset']


def test_empirical_prior_anchors_the_hull_terms(trials, tmp_path, capsys):
    rc = main(['identify', '--vehicle', LANCELET, '--trial', trials[0], '--no-plot',
               '--params', 'hydrodynamics.scales.drag,hydrodynamics.scales.added_mass',
               '--prior', 'empirical', '--out', str(tmp_path / 'o')])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert 'prior: hydrodynamics.scales.added_mass = 1 +- 0.1 (geometry)' in cap.err
    assert 'prior: hydrodynamics.scales.drag = 1 +- 0.3 (geometry)' in cap.err


@pytest.mark.parametrize('argv, words', [
    (['--params', 'mass.nonsense'], ['mass.nonsense', 'no key `nonsense`']),
    ([], ['no parameters', '--params', 'identify:']),
    (['--params', 'thrusters.defaults.gain', '--channels', 'mx'], ['cannot fit channel']),
])
def test_errors_name_what_is_wrong(trials, tmp_path, capsys, argv, words):
    rc = main(['identify', '--vehicle', LANCELET, '--trial', trials[0], '--out',
               str(tmp_path / 'o')] + argv)
    err = capsys.readouterr().err
    assert rc == 2
    for w in words:
        assert w in err


def test_identify_thruster_from_a_bench_csv(tmp_path, capsys):
    rows = ['thruster,duty,force']
    for d in np.linspace(-1, 1, 41):
        if d == 0:
            continue
        curve = (0.1, 1.2) if d > 0 else (0.1, 0.7)
        f = np.sign(d) * max(abs(d) - curve[0], 0.0) / (1 - curve[0]) * curve[1]
        rows.append(f'jet4,{d:.4f},{f:.6f}')
    (tmp_path / 'bench.csv').write_text('\n'.join(rows) + '\n')
    rc = main(['identify', 'thruster', '--bench', str(tmp_path / 'bench.csv'), '--vehicle',
               LANCELET, '--out', str(tmp_path / 'o')])
    out = capsys.readouterr().out
    assert rc == 0
    assert 'jet4 forward: dead zone 0.10' in out and 'jet4 reverse/forward thrust 0.58' in out
    p = load_vehicle(str(tmp_path / 'o' / 'vehicle.yaml'))
    assert p.thrusters[3].curve_forward[-1, 1] == pytest.approx(1.2, rel=0.01)
    assert p.thrusters[3].curve_reverse[-1, 1] == pytest.approx(0.7, rel=0.01)
    assert p.thrusters[3].deadband == pytest.approx(0.1, abs=0.01)


def test_least_squares_writes_the_regressed_terms(tmp_path, capsys):
    from test_ident_least_squares import _vertical_plane
    _doc, log = _vertical_plane(noise=0.3)
    vehicle = tmp_path / 'heavy.yaml'
    with open(LANCELET) as f:
        vehicle.write_text(f.read().replace('  m: 1.55 ', '  buoyancy_offset: -0.15\n  m: 1.55 '))
    trial = write_csv(str(tmp_path / 'vp.csv'), log.columns)
    rc = main(['identify', '--vehicle', str(vehicle), '--trial', trial, '--method',
               'least-squares', '--params', 'coefficients.Z_w,coefficients.M_q', '--no-plot',
               '--out', str(tmp_path / 'o')])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert 'heave: NRMS of the regressed force' in cap.out
    p = load_vehicle(str(tmp_path / 'o' / 'vehicle.yaml'))
    assert p.coefficients['Z_w'] == pytest.approx(-2.0, rel=0.1)
    assert p.coefficients['M_q'] == pytest.approx(-0.3, rel=0.05)
    res = json.loads((tmp_path / 'o' / 'result.json').read_text())
    assert set(res) == KEYS and res['fit']['q']['nrms_identified'] < \
        res['fit']['q']['nrms_nominal']
    rc = main(['identify', '--vehicle', str(vehicle), '--trial', trial, '--method',
               'least-squares', '--params', 'mass.m', '--out', str(tmp_path / 'o2')])
    assert rc == 2 and 'regresses `coefficients.<term>`' in capsys.readouterr().err
