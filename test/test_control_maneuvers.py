"""Manoeuvres: jet roles from the layout (4-jet, 3-jet, fins), and user manoeuvre files."""
import math

import numpy as np
import pytest
import yaml

from lancelet_ros.control.maneuvers import (
    BUILTIN,
    Authority,
    ManeuverError,
    UserManeuver,
    make_maneuver,
)
from lancelet_ros.model.params import load_vehicle, vehicle_from_dict
from lancelet_ros.paths import config_path, vehicle_path


@pytest.fixture(scope='module')
def p4():
    return load_vehicle('lancelet_4jet')


def _doc4():
    with open(vehicle_path('lancelet_4jet')) as f:
        return yaml.safe_load(f)


@pytest.fixture(scope='module')
def p3():
    """Three jets at 120 degrees (top, lower port, lower starboard), renamed so no role can
    come from a name."""
    doc = _doc4()
    a = 0.03
    doc['name'] = 'three_jet'
    doc['thrusters']['units'] = [
        {'name': f'pump_{k}', 'direction': [1.0, 0.0, 0.0],
         'position': [-0.2, a * math.sin(phi), a * math.cos(phi)]}
        for k, phi in zip('abc', (0.0, 2 * math.pi / 3, -2 * math.pi / 3))]
    return vehicle_from_dict(doc, 'three_jet')


def _wrench(alloc, u):
    """tau = B T for the static thrust of the commanded duties (zero inflow)."""
    T = alloc.thrusters.thrust(np.asarray(u[:alloc.n_thr]), np.zeros(6))
    return alloc.B @ T


def test_four_jet_roles_from_geometry(p4):
    """Jet pairs 0.06 m apart, 1.15 N forward and 0.69 N reverse at full duty (the curves'
    ends). Full authority on a moment is the pair's least-squares pattern up to the reverse
    limit, 0.06 m 0.69 N with no surge force; with the surge force let go, each jet of the
    pair at its own end and the other pair reversing to cancel it, 0.03 m (1.15 + 0.69) N."""
    al = Authority(p4)
    balanced, free = 0.06 * 0.69, 0.03 * (1.15 + 0.69)
    # nose up = negative M (FLU): the bottom jet (jet3, z < 0) pushes, the top one reverses
    u = al.command(M=-1.0)
    assert u[2] > 0.5 and u[0] == pytest.approx(-1.0, abs=1e-5)
    assert abs(u[1]) < 1e-12 and abs(u[3]) < 1e-12
    # nose to port = positive N: the starboard jet (jet4, y < 0) pushes
    u = al.command(N=1.0)
    assert u[3] > 0.5 and u[1] < -0.99
    # balanced: a pure moment makes no surge force (the thesis's turn at zero speed)
    for cmd in ({'M': -1.0}, {'N': 1.0}, {'N': -0.4}, {'M': 0.5}):
        tau = _wrench(al, al.command(**cmd))
        axis = 4 if 'M' in cmd else 5
        frac = next(iter(cmd.values()))
        assert abs(tau[0]) < 1e-6 and abs(tau[9 - axis]) < 1e-6, (cmd, tau)
        assert tau[axis] == pytest.approx(frac * balanced, rel=1e-3), (cmd, tau)
    # free_X lets each jet reach its own limit: a third more moment than the balanced pair
    assert _wrench(al, al.command(M=-1.0, free_X=True))[4] == pytest.approx(-free, rel=1e-3)
    # the whole surge reach, all four jets at full duty
    np.testing.assert_allclose(al.command(X=1.0), 1.0, atol=1e-6)
    assert _wrench(al, al.command(X=1.0))[0] == pytest.approx(4 * 1.15, rel=1e-3)
    # both moments at full authority with no surge asked for: the bounded allocator gives
    # each its full share (the side pair reverses for the yaw, the top/bottom one pitches)
    # and holds the surge force at zero
    tau = _wrench(al, al.command(M=1.0, N=1.0))
    assert abs(tau[0]) < 1e-3
    assert tau[4] == pytest.approx(balanced, rel=1e-3) and tau[5] == pytest.approx(balanced,
                                                                                   rel=1e-3)
    # moments first: a full surge request on top of full pitch keeps the pitch moment (to the
    # weights' trade, 1/1000) and gets the surge force the jets have left
    tau = _wrench(al, al.command(X=1.0, M=1.0))
    assert tau[4] == pytest.approx(balanced, rel=3e-3) and 0.5 * 4.6 < tau[0] < 4.6


def test_three_jet_roles_from_geometry(p3):
    al = Authority(p3)
    for axis, k in (('M', 4), ('N', 5)):
        for sign in (1.0, -1.0):
            tau = _wrench(al, al.command(**{axis: sign}))
            assert np.sign(tau[k]) == sign, (axis, sign, tau)
            assert abs(tau[0]) < 1e-6
            other = 5 if k == 4 else 4
            assert abs(tau[other]) < 1e-6 * max(1.0, abs(tau[k]))
    assert al.can('M') and al.can('N')
    # nose up: the top jet (z = +0.03 m) reverses against the lower two (z = -0.015 m);
    # balanced, the reverse limit (0.69 N) binds: 0.045 m 0.69 N. With the surge force let go,
    # each jet runs to its own end: 0.03 m 0.69 N + 2 0.015 m 1.15 N, 1.78 times more.
    balanced = _wrench(al, al.command(M=-1.0))
    free = _wrench(al, al.command(M=-1.0, free_X=True))
    assert balanced[4] == pytest.approx(-0.045 * 0.69, rel=1e-3)
    assert free[4] == pytest.approx(-(0.03 * 0.69 + 0.03 * 1.15), rel=0.01)
    assert free[0] > 1.0                            # the forward thrust it did not cancel


def test_fins_serve_the_axis_they_act_on(p4):
    """A REMUS-like tail: one propeller, a rudder (vertical fins) and an elevator."""
    doc = _doc4()
    doc['name'] = 'finned'
    doc['thrusters']['units'] = [{'name': 'prop', 'position': [-0.2, 0.0, 0.0],
                                  'direction': [1.0, 0.0, 0.0]}]
    fin = {'area': 1e-3, 'span': 0.03, 'max_deflection': 0.3}
    doc['appendages'] = [
        dict(fin, name='fin_top', position=[-0.2, 0.0, 0.05], span_axis=[0, 0, 1],
             normal=[0, 1, 0], actuator='rudder'),
        dict(fin, name='fin_port', position=[-0.2, 0.05, 0.0], span_axis=[0, 1, 0],
             normal=[0, 0, 1], actuator='elevator'),
    ]
    p = vehicle_from_dict(doc, 'finned')
    al = Authority(p)
    assert p.actuators == ['prop', 'rudder', 'elevator']
    assert not al.can('N') and al.has_fins('N') and al.has_fins('M')
    u = al.command(X=0.5, M=1.0, N=-1.0)
    # full authority is the max deflection, each fin on its own axis
    assert abs(u[1]) == pytest.approx(0.3) and abs(u[2]) == pytest.approx(0.3)
    # turn-in-place needs zero-speed yaw authority, which fins do not give
    with pytest.raises(ManeuverError, match='turn_in_place.*N axis'):
        make_maneuver('turn_in_place', p)


def _elevation_deg(tr):
    """Angle of the nose above the horizontal, from the true quaternion: (R e_x)_z."""
    return np.degrees(np.arcsin(np.clip(2 * (tr['qx'] * tr['qz'] - tr['qw'] * tr['qy']),
                                         -1, 1)))


@pytest.mark.parametrize('vehicle', ['p3', 'p4'])
@pytest.mark.parametrize('name', sorted(BUILTIN))
def test_each_builtin_does_what_it_is_for_on_the_plant(request, vehicle, name):
    """Each built-in flown open loop on the plant (the 3-jet, whose jet roles come from the
    geometry alone, and the 4-jet): the motion its trial is meant to produce."""
    from lancelet_ros.trials.runner import run_trial
    p = request.getfixturevalue(vehicle)
    m = make_maneuver(name, p)
    assert m.actuators == list(p.actuators)
    r = run_trial(p, m, seed=0)
    tr = r.truth
    t, u, depth = tr['t'], tr['u'], tr['depth']
    phases = [ph for _, ph in m.phases]
    if name == 'surge':
        # all jets forward get it going, reverse thrust brakes it to a stop, then it coasts
        assert phases == ['rest', 'accelerate', 'decelerate', 'coast']
        assert u.max() > 0.4 and abs(u[-1]) < 0.05 * u.max()
    elif name == 'turn_in_place':
        # 180 degrees on the spot: no forward speed, no drift, held at the end
        turn = np.degrees(np.unwrap(tr['yaw']))
        assert abs(abs(turn[-1] - turn[0]) - 180.0) < 15.0
        assert np.max(np.abs(u)) < 0.1
        assert math.hypot(tr['x'][-1], tr['y'][-1]) < p.hull.length
        assert phases[-1] == 'hold' and abs(tr['r'][-1]) < 0.05
    elif name == 'pitch_in_place':
        # nose up to vertical, then a vertical climb to the surface, where it stops
        assert _elevation_deg(tr).max() > 80.0
        assert phases == ['pitch_up', 'climb', 'surfaced'] and m.done
        assert depth[-1] < 0.1 and depth[0] - depth[-1] > 1.5
        # in place: it goes up further than it goes forward (the 3-jet's free surge force
        # while pitching moves it about a metre)
        assert math.hypot(tr['x'][-1], tr['y'][-1]) < depth[0] - depth[-1]
    elif name == 'dive':
        # nose down under thrust to 1.5 m below the start, held there until thrust is cut
        hold = (t > 0.45 * m.duration) & (t < 0.8 * m.duration)
        assert np.mean(depth[hold]) - depth[0] == pytest.approx(m.depth_change, abs=0.3)
        assert np.degrees(tr['pitch']).max() > 20.0
        assert 'hold' in phases and phases[-1] == 'stop'
    elif name == 'zigzag':
        # identification: yaw both ways several times, pitch moved, and the surge speed
        # following the four levels (0.03, 0.06, 0.02, 0.05 of the surge reach, finless)
        r_big = tr['r'][np.abs(tr['r']) > 0.02]
        assert np.sum(np.diff(np.sign(r_big)) != 0) >= 4
        assert np.degrees(np.std(tr['pitch'])) > 2.0
        q = m.duration / 4
        mean_u = [np.mean(u[(t > (k + 0.5) * q) & (t < (k + 1) * q)]) for k in range(4)]
        assert mean_u[1] > mean_u[3] > mean_u[0] > mean_u[2] > 0.1, mean_u


def test_unknown_maneuver_lists_builtins(p4):
    with pytest.raises(ManeuverError, match='surge, turn_in_place, pitch_in_place'):
        make_maneuver('barrel_roll', p4)


def test_example_file_loads_and_ramps(p4):
    m = make_maneuver(config_path('maneuvers', 'example_lancelet_4jet.yaml'), p4)
    assert m.duration == 16.0 and m.initial_depth == 2.0
    np.testing.assert_allclose(m(0.0), 0.0)
    np.testing.assert_allclose(m(1.5), 0.1)          # halfway up the 0 -> 0.2 ramp
    np.testing.assert_allclose(m(6.5), [0.2, 0.1, 0.2, 0.35])   # held, unlisted kept


def _user(p, steps, **extra):
    return UserManeuver(p, dict(steps=steps, **extra), source='m.yaml')


@pytest.mark.parametrize('steps, words', [
    ([{'t': 0, 'cmd': {'jet9': 0.1}}], ['steps[0].cmd.jet9', 'unknown actuator',
                                        'jet1, jet2, jet3, jet4']),
    ([{'t': 0, 'cmd': {'jet1': 0.1}}, {'t': 1, 'cmd': {'jet2': 1.5}}],
     ['steps[1].cmd.jet2', 'exceeds 1']),
    ([{'t': 0, 'cmd': {'jet1': float('nan')}}], ['steps[0].cmd.jet1', 'finite']),
    ([{'t': 0, 'cmd': {'jet1': 'fast'}}], ['steps[0].cmd.jet1', 'number']),
    ([{'t': 2, 'cmd': {}}, {'t': 1, 'cmd': {}}], ['steps[1].t', 'previous']),
    ([{'t': -1, 'cmd': {}}], ['steps[0].t']),
    ([{'cmd': {'jet1': 0.1}}], ['steps[0].t', 'number']),
    ([{'t': 0, 'cmd': {}, 'hold': 3}], ['steps[0]', 'unknown key `hold`']),
    ([{'t': 0, 'cmd': [0.1, 0.2]}], ['steps[0].cmd', 'mapping']),
    ([], ['steps', 'non-empty']),
])
def test_user_maneuver_errors_name_step_and_key(p4, steps, words):
    with pytest.raises(ManeuverError) as err:
        _user(p4, steps)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    assert 'm.yaml' in str(err.value)


def test_user_maneuver_file_errors(p4, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('steps: [ {t: 0, cmd: {jet1: 0.1}\n')
    with pytest.raises(ManeuverError, match='bad.yaml.*YAML'):
        make_maneuver(str(bad), p4)
    with pytest.raises(FileNotFoundError, match='nope.yaml'):
        make_maneuver(str(tmp_path / 'nope.yaml'), p4)


# ---- in the loop with the real plant --------------------------------------------------------

def test_remus_fin_roles_turn_and_pitch_the_right_way():
    """Fin roles come from geometry; the plant must agree on the sign: +N turns the nose to
    port (yaw grows), +M pitches the nose down (pitch grows, FLU)."""
    from lancelet_ros.trials.runner import run_trial
    p = load_vehicle('remus100')
    al = Authority(p)
    for kw, col in (({'N': 0.5}, 'yaw'), ({'N': -0.5}, 'yaw'), ({'M': 0.5}, 'pitch'),
                    ({'M': -0.5}, 'pitch')):
        u = al.command(X=0.8, **kw)
        m = UserManeuver(p, {'steps': [{'t': 0, 'cmd': dict(zip(p.actuators, map(float, u)))}],
                             'duration': 8.0}, 'fixed')
        r = run_trial(p, m, seed=0)
        rate = r.truth['r' if col == 'yaw' else 'q']
        sign = np.sign(next(iter(kw.values())))
        # FLU: yaw rate is r; pitch angle grows with q at zero roll
        assert np.sign(np.mean(rate[len(rate) // 2:])) == sign, (kw, np.mean(rate))
