"""Equation-error least squares of the vertical-plane derivatives (thesis 4.4)."""
import numpy as np
import pytest
from _ident_fixtures import lancelet_doc, synthetic_log

from lancelet_ros.ident.least_squares import (
    RegressionError,
    identified_document,
    regress_vertical_plane,
)
from lancelet_ros.model.params import vehicle_from_dict

TRUTH = {'coefficients.Z_w': -2.0, 'coefficients.M_q': -0.3}
TERMS = ['Z_w', 'Z_q', 'Z_ww', 'M_w', 'M_q', 'M_qq']
LINEAR = ['Z_w', 'Z_q', 'M_w', 'M_q']


def _vertical_plane(noise: float, seed: int = 1):
    """30 s of pitching under way, 0.15 N heavy: heave and pitch motion, no sway or yaw;
    the truth has linear heave and pitch damping the nominal file does not."""
    doc = lancelet_doc()
    doc['mass']['buoyancy_offset'] = -0.15
    dt = 0.01
    t = np.arange(3000) * dt
    m = 0.6 * np.sin(2 * np.pi * 0.3 * t) + 0.36 * np.sin(2 * np.pi * 0.71 * t + 1.0)
    fwd = 0.1 + 0.1 * np.sin(2 * np.pi * 0.05 * t)
    U = np.column_stack([fwd + m, fwd, fwd - m, fwd])        # top/bottom jets: pitch
    return doc, synthetic_log(doc, TRUTH, U, dt, noise=noise, seed=seed)


def _estimates(regs):
    return {f'coefficients.{n}': v for r in regs for n, v in zip(r.names, r.estimate)}


def test_noise_free_motion_gives_the_terms_exactly():
    """With exact signals the model moved to the other side leaves exactly the terms."""
    doc, log = _vertical_plane(noise=0.0)
    est = _estimates(regress_vertical_plane(doc, [log], terms=TERMS, smooth=0.3))
    assert est['coefficients.Z_w'] == pytest.approx(-2.0, rel=2e-3)
    assert est['coefficients.M_q'] == pytest.approx(-0.3, rel=2e-3)
    # the terms the truth does not change stay the model's own (0 at rest)
    assert est['coefficients.Z_q'] == pytest.approx(0.0, abs=0.01)
    assert est['coefficients.M_w'] == pytest.approx(0.0, abs=0.01)


def test_known_Z_w_and_M_q_are_recovered_from_noisy_vertical_plane_motion():
    doc, log = _vertical_plane(noise=0.3)
    regs = regress_vertical_plane(doc, [log], terms=LINEAR)
    est = _estimates(regs)
    for name, v in TRUTH.items():
        assert est[name] == pytest.approx(v, rel=0.05), name
    heave = next(r for r in regs if r.equation == 'heave')
    assert heave.names == ['Z_w', 'Z_q'] and np.all(heave.stderr > 0)
    # written as `coefficients:` overrides the loader accepts
    out, values = identified_document(doc, regs)
    p = vehicle_from_dict(out)
    assert p.coefficients['Z_w'] == pytest.approx(est['coefficients.Z_w'])
    assert set(values) == {f'coefficients.{t}' for t in LINEAR}
    # a second-order term the noise leaves undetermined may come out with the wrong sign:
    # refused by name rather than written into a file the loader rejects
    regs = regress_vertical_plane(doc, [log], terms=TERMS)
    z_ww = next(r for r in regs if r.equation == 'heave')
    if z_ww.estimate[2] > 0:
        with pytest.raises(RegressionError, match='coefficients.Z_ww = .* cannot hold'):
            identified_document(doc, regs)


def test_terms_the_motion_does_not_excite_are_left_out_by_name():
    doc, log = _vertical_plane(noise=0.0)
    cols = dict(log.columns)
    cols['u'] = np.zeros(len(log))                          # no forward speed measured
    from lancelet_ros.trials.trial_csv import TrialLog
    regs = regress_vertical_plane(doc, [TrialLog(cols, source='x')],
                                  terms=['Z_w', 'Z_uw', 'M_q', 'M_uq'])
    assert [r.dropped for r in regs] == [['Z_uw'], ['M_uq']]


def test_missing_channels_and_unknown_terms_are_refused():
    doc, log = _vertical_plane(noise=0.0)
    cols = {k: v for k, v in log.columns.items() if k != 'q'}
    from lancelet_ros.trials.trial_csv import TrialLog
    with pytest.raises(RegressionError, match='needs the q channel'):
        regress_vertical_plane(doc, [TrialLog(cols, source='x.csv')])
    with pytest.raises(RegressionError, match='unknown term.*Z_nonsense'):
        regress_vertical_plane(doc, [log], terms=['Z_nonsense'])
