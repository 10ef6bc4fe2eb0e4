"""Closed loop: a `lancelet sim` recording (the five nodes flying the default mission, MCAP)
identifies a hidden drag factor and net buoyancy as well as an open-loop trial with the same
hidden effect does (issue 8: closed-loop data must not make the replay diverge)."""

from lancelet_ros.cli.main import main as lancelet
from lancelet_ros.ident.output_error import identify
from lancelet_ros.paths import read_yaml, vehicle_path
from lancelet_ros.trials.reader import read_trial
from lancelet_ros.trials.runner import run_trial
from lancelet_ros.trials.trial_csv import TrialLog

VEHICLE = vehicle_path('lancelet_4jet')
PARAMS = ['hydrodynamics.scales.drag', 'mass.buoyancy_offset']


def _errors(result):
    est = result.values()
    return abs(est[PARAMS[0]] - 1.5) / 1.5, abs(est[PARAMS[1]])


def test_a_sim_recording_identifies_as_well_as_an_open_loop_trial(tmp_path):
    assert lancelet(['sim', '--duration', '30', '--inject', 'drag_scale=1.5', '--seed', '2',
                     '--out', str(tmp_path), '--quiet']) == 0
    doc = read_yaml(VEHICLE, 'vehicle file')
    closed = identify(doc, [read_trial(str(tmp_path / 'trial.mcap'))], PARAMS, source=VEHICLE)
    r = run_trial(VEHICLE, 'zigzag', duration=30.0, seed=2, inject=['drag_scale=1.5'])
    opened = identify(doc, [TrialLog(r.trial, source='zigzag')], PARAMS, source=VEHICLE)
    drag_c, buoy_c = _errors(closed)
    drag_o, buoy_o = _errors(opened)
    # both within 5% on the drag factor and 0.02 N (an eighth of the hull's net buoyancy)
    assert drag_c <= 0.05 and drag_o <= 0.05
    assert buoy_c <= 0.02 and buoy_o <= 0.02
    assert closed.converged and opened.converged
