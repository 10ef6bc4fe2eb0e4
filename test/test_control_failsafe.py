"""Failsafes through MainControl: each trips with its reason within its timeout, zeroes the
duty, is latched until reset, and surfaces under power only when the estimate can steer it."""
import math

import numpy as np
import pytest

from lancelet_ros.control.failsafe import Failsafe, FailsafeConfig, Level, hull_top_depth
from lancelet_ros.control.main_control import MainControl
from lancelet_ros.control.setpoint import Estimate, Setpoint
from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.params import load_vehicle

DT = 0.02
CRUISE = Setpoint(depth=1.0, heading=0.0, speed=0.3)


@pytest.fixture(scope='module')
def params():
    return load_vehicle('lancelet_4jet')


def _est(t, depth=1.0, **kw):
    f = {'stamp': t, 'depth': depth, 'depth_rate': 0.0, 'q': quat.IDENTITY,
         'omega': np.zeros(3), 'speed': 0.0}
    f.update(kw)
    return Estimate(**f)


def _run(mc, t0, t1, estimate=True, override=CRUISE, **est_kw):
    """Step MainControl from t0 to t1; returns [(t, duty, tau, status)]."""
    out = []
    for k in range(round((t1 - t0) / DT)):
        t = t0 + k * DT
        e = _est(t, **est_kw) if estimate else None
        duty, tau, st = mc.update(t, e, override)
        out.append((t, duty, tau, st))
    return out


def _first_trip(log):
    return next((r for r in log if r[3].failsafe.tripped), None)


def test_running_loop_drives_the_jets(params):
    log = _run(MainControl(params), 0.0, 1.0)
    assert all(not r[3].failsafe.tripped for r in log)
    assert np.max(np.abs(log[-1][1])) > 0.1          # so "zeroed" below means something


def test_stale_estimate(params):
    mc = MainControl(params)
    _run(mc, 0.0, 1.0)
    last_stamp = 1.0 - DT
    log = _run(mc, 1.0, 2.5, estimate=False)
    trip = _first_trip(log)
    timeout = FailsafeConfig().estimate_timeout
    assert trip is not None and trip[3].failsafe.code == 'stale_estimate'
    assert last_stamp + timeout < trip[0] <= last_stamp + timeout + DT + 1e-9
    assert 'stale' in trip[3].failsafe.reason and trip[3].level == Level.ERROR
    assert all(np.all(r[1] == 0.0) for r in log if r[0] >= trip[0])
    # no estimate to steer by: it never tries a powered surfacing
    assert all(r[3].recovery == 'stop' for r in log if r[0] >= trip[0])


def test_no_estimate_at_start(params):
    log = _run(MainControl(params), 0.0, 1.0, estimate=False)
    trip = _first_trip(log)
    assert trip is not None and 'no estimate' in trip[3].failsafe.reason
    assert trip[0] == pytest.approx(FailsafeConfig().estimate_timeout + DT, abs=1e-9)


def test_stale_setpoint_then_powered_surfacing(params):
    mc = MainControl(params)
    assert mc.set_setpoint(0.0, CRUISE) == ''
    log = _run(mc, 0.0, 5.0, override=None)
    trip = _first_trip(log)
    timeout = FailsafeConfig().setpoint_timeout
    assert trip is not None and trip[3].failsafe.code == 'stale_setpoint'
    assert timeout < trip[0] <= timeout + DT + 1e-9
    t_trip = trip[0]
    stop = [r for r in log if t_trip <= r[0] < t_trip + FailsafeConfig().stop_time - 1e-9]
    assert stop and all(np.all(r[1] == 0.0) and r[3].recovery == 'stop' for r in stop)
    later = [r for r in log if r[0] >= t_trip + FailsafeConfig().stop_time + 1e-9]
    assert later and all(r[3].recovery == 'surface' for r in later)
    # level attitude, asked to surface: nose up (negative pitch moment) and forward thrust
    assert later[0][2][4] < 0 and later[0][2][0] > 0
    assert later[0][3].setpoint.pitch < 0


def test_depth_limit(params):
    mc = MainControl(params)
    log = _run(mc, 0.0, 0.1, depth=6.5)
    st = log[0][3]
    assert st.failsafe.code == 'depth_limit'
    assert '6.500 m' in st.failsafe.reason and '6.000 m' in st.failsafe.reason
    assert np.all(log[0][1] == 0.0)


def test_motor_fault_latched_until_reset(params):
    mc = MainControl(params)
    _run(mc, 0.0, 0.5)
    mc.report_motor_faults(0.5, {'jet1': 0, 'jet2': 1 | 8})
    log = _run(mc, 0.5, 3.0)
    st = log[0][3]
    assert st.failsafe.code == 'motor_fault' and st.mode == 'failsafe'
    assert 'jet2' in st.failsafe.reason and 'overcurrent' in st.failsafe.reason
    assert 'stall' in st.failsafe.reason and 'jet1' not in st.failsafe.reason
    # a pump fault: stop, and never a powered surfacing on suspect pumps
    assert all(np.all(r[1] == 0.0) and r[3].recovery == 'stop' for r in log)
    mc.report_motor_faults(3.0, [0, 0, 0, 0])
    log = _run(mc, 3.0, 3.5)
    assert all(r[3].failsafe.tripped for r in log)          # latched
    mc.reset_failsafe(3.5)
    log = _run(mc, 3.5, 4.0)
    assert all(not r[3].failsafe.tripped for r in log)
    assert log[-1][3].mode == 'external' and np.max(np.abs(log[-1][1])) > 0.1


def test_bad_fault_report_refused(params):
    mc = MainControl(params)
    with pytest.raises(ValueError, match='fault bits'):
        mc.report_motor_faults(0.0, {'jet1': -1})
    with pytest.raises(ValueError, match='fault bits'):
        mc.report_motor_faults(0.0, [0, 'x', 0, 0])


@pytest.mark.parametrize('field', ['depth', 'speed', 'q', 'omega'])
def test_nan_in_the_estimate(params, field):
    bad = {'depth': math.nan, 'speed': math.nan, 'q': np.array([math.nan, 0, 0, 0]),
           'omega': np.array([0.0, math.nan, 0.0])}[field]
    mc = MainControl(params)
    _run(mc, 0.0, 0.2)
    duty, _tau, st = mc.update(0.2, _est(0.2, **{field: bad}), CRUISE)
    assert st.failsafe.code == 'nan_estimate' and field in st.failsafe.reason
    assert np.all(duty == 0.0)


def test_nan_from_a_manoeuvre_is_caught(params):
    """A NaN in what the loop would send (here: a broken manoeuvre's duty) trips nan_output."""
    mc = MainControl(params)
    mc._source = lambda now, est, status: (None, np.array([0.3, math.nan, 0.3, 0.3]))
    duty, _tau, st = mc.update(0.0, _est(0.0))
    assert st.failsafe.code == 'nan_output' and np.all(duty == 0.0)


def test_surfaced_means_stop(params):
    fs = Failsafe(FailsafeConfig(stop_time=0.0))
    fs.trip(0.0, 'depth_limit', 'test')
    assert fs.recovery(1.0, True, 0.05, True) == 'surfaced'
    assert fs.recovery(1.0, True, 0.3, True) == 'surfaced'       # within the hysteresis
    assert fs.recovery(1.0, True, 2.0, True) == 'surface'
    assert fs.recovery(1.0, True, 0.3, True) == 'surface'
    assert fs.recovery(1.0, True, 2.0, False) == 'stop'       # a layout that cannot pitch


@pytest.mark.parametrize('bad', [{'estimate_timeout': 0.0}, {'max_depth': math.nan},
                                 {'surface_pitch': 0.3}, {'stop_time': -1.0},
                                 {'resurface_depth': 0.05}])
def test_bad_failsafe_config(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        FailsafeConfig(**bad)


def test_hull_top_depth_is_the_highest_point_of_the_hull():
    nose, tail, radius = 0.23, -0.27, 0.035
    level = quat.to_rotation_matrix(quat.from_euler(0.0, 0.0, 0.7))
    assert hull_top_depth(1.0, level, nose, tail, radius) == pytest.approx(1.0 - radius)
    nose_up = quat.to_rotation_matrix(quat.from_euler(0.0, -math.pi / 2, 0.0))
    assert hull_top_depth(1.0, nose_up, nose, tail, radius) == pytest.approx(1.0 - nose)
    nose_down = quat.to_rotation_matrix(quat.from_euler(0.0, math.pi / 2, 0.0))
    assert hull_top_depth(1.0, nose_down, nose, tail, radius) == pytest.approx(1.0 + tail)
    # 30 degrees nose up: the nose end, lifted by the radius across the axis
    up30 = quat.to_rotation_matrix(quat.from_euler(0.0, -math.pi / 6, 0.0))
    expected = 1.0 - nose * 0.5 - radius * math.cos(math.pi / 6)
    assert hull_top_depth(1.0, up30, nose, tail, radius) == pytest.approx(expected)


def test_a_surfaced_hull_that_sinks_powers_up_again_before_resurface_depth():
    fs = Failsafe(FailsafeConfig(stop_time=0.0))
    fs.trip(0.0, 'stale_setpoint', 'test')
    assert fs.recovery(0.1, True, 0.05, True) == 'surfaced'
    # still shallower than resurface_depth, but sinking: a heavy hull needs its jets
    assert fs.recovery(0.2, True, 0.12, True, depth_rate=0.01) == 'surfaced'
    assert fs.recovery(0.3, True, 0.14, True, depth_rate=0.08) == 'surface'
