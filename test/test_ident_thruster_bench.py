"""Thruster bench fits: duty-to-thrust curves, dead zones, reverse asymmetry, moment arm."""
import numpy as np
import pytest
from _ident_fixtures import LANCELET, lancelet_doc

from lancelet_ros.ident.thruster_bench import (
    BenchFileError,
    bench_document,
    fit_bench,
    read_bench_csv,
)
from lancelet_ros.ident.vehicle_file import write_vehicle_file
from lancelet_ros.model.params import load_vehicle, vehicle_from_dict
from lancelet_ros.model.thrusters import ThrusterSet

# a jet unlike the file's: dead zones 0.12 forward, 0.18 reverse; knots at the file's duties
FWD = np.array([[0.12, 0.0], [0.2, 0.07], [0.4, 0.30], [0.6, 0.62], [0.8, 1.0], [1.0, 1.40]])
REV = np.array([[0.18, 0.0], [0.2, 0.03], [0.4, 0.15], [0.6, 0.29], [0.8, 0.46], [1.0, 0.63]])


def _bench_rows(name, rng, position, torque=0.0, noise=0.005):
    duty = np.concatenate([np.linspace(-1, 1, 81), np.linspace(-1, 1, 81)])
    thrust = np.where(duty >= 0, np.interp(duty, FWD[:, 0], FWD[:, 1], left=0.0),
                      -np.interp(-duty, REV[:, 0], REV[:, 1], left=0.0))
    force = thrust + noise * rng.standard_normal(len(duty))
    d = np.array([1.0, 0.0, 0.0])
    M = np.outer(thrust, np.cross(position, d) + torque * d) \
        + 1e-4 * rng.standard_normal((len(duty), 3))
    return [(name, a, f, *m) for a, f, m in zip(duty, force, M)]


def _write(path, rows, moments=True):
    head = 'thruster,duty,force' + (',moment_x,moment_y,moment_z' if moments else '')
    with open(path, 'w') as f:
        f.write(head + '\n')
        f.writelines(','.join([r[0]] + [f'{v:.9g}' for v in r[1:(6 if moments else 3)]])
                     + '\n' for r in rows)


def test_a_known_curve_dead_zones_and_moment_arm_are_recovered(tmp_path):
    rng = np.random.default_rng(0)
    true_pos = np.array([-0.2194, 0.0, 0.034])            # 4 mm higher than the file says
    rows = _bench_rows('jet1', rng, true_pos, torque=0.002)
    _write(tmp_path / 'bench.csv', rows)
    params = load_vehicle(LANCELET)
    fits = fit_bench(read_bench_csv(str(tmp_path / 'bench.csv')), params)
    (fit,) = fits
    assert fit.forward.dead_zone == pytest.approx(0.12, abs=0.01)
    assert fit.reverse.dead_zone == pytest.approx(0.18, abs=0.01)
    # the knot thrusts, at the file's knot duties
    assert np.allclose(np.interp(FWD[1:, 0], *fit.forward.curve.T), FWD[1:, 1], atol=0.01)
    assert np.allclose(np.interp(REV[2:, 0], *fit.reverse.curve.T), REV[2:, 1], atol=0.01)
    assert fit.asymmetry == pytest.approx(0.63 / 1.40, rel=0.02)
    assert fit.position[2] == pytest.approx(0.034, abs=5e-4)
    assert fit.position[0] == -0.2194                      # along the thrust: not measured
    assert fit.reaction_torque == pytest.approx(0.002, abs=2e-4)

    # into the vehicle file: the model's thrust of the fitted unit is the bench's
    doc = lancelet_doc()
    out, values = bench_document(doc, fits)
    path = write_vehicle_file(str(LANCELET), out, values, str(tmp_path / 'vehicle.yaml'),
                              ['bench fit'])
    p = load_vehicle(path)
    ts = ThrusterSet(p)
    for duty in (0.1, 0.15, 0.3, 0.7, 1.0, -0.15, -0.3, -0.9):
        level = np.array([duty, 0.0, 0.0, 0.0])
        T = ts.thrust(ts.effective_level(level, level), np.zeros(6))[0]
        want = np.interp(duty, FWD[:, 0], FWD[:, 1], left=0.0) if duty > 0 else \
            -np.interp(-duty, REV[:, 0], REV[:, 1], left=0.0)
        assert T == pytest.approx(want, abs=0.015), duty
    # the other units keep the file's curve
    assert np.array_equal(p.thrusters[1].curve_forward, load_vehicle(LANCELET)
                          .thrusters[1].curve_forward)
    with open(path) as f:
        text = f.read()
    assert text.startswith('# bench fit\n') and '# top' in text and '# assumed' in text


def test_bench_files_that_cannot_be_used_say_why(tmp_path):
    params = vehicle_from_dict(lancelet_doc())
    (tmp_path / 'a.csv').write_text('thruster,duty\njet1,0.5\n')
    with pytest.raises(BenchFileError, match='missing column `force`'):
        read_bench_csv(str(tmp_path / 'a.csv'))
    (tmp_path / 'b.csv').write_text('thruster,duty,force\njet1,0.5,x\n')
    with pytest.raises(BenchFileError, match='line 2, column `force`: not a number'):
        read_bench_csv(str(tmp_path / 'b.csv'))
    (tmp_path / 'c.csv').write_text('thruster,duty,force\njet7,0.5,0.1\n')
    with pytest.raises(BenchFileError, match='jet7 are not units'):
        fit_bench(read_bench_csv(str(tmp_path / 'c.csv')), params, 'c.csv')
    (tmp_path / 'd.csv').write_text('duty,force\n0.5,0.1\n')
    with pytest.raises(BenchFileError, match='no `thruster` column.*--thruster'):
        fit_bench(read_bench_csv(str(tmp_path / 'd.csv')), params, 'd.csv')
