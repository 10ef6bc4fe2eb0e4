"""A vehicle without a hull (lumped: Fossen's ROV form): closed-form physics, the free surface,
and the vehicle-file errors."""
import copy
import os

import numpy as np
import pytest
from scipy.integrate import quad

from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.params import VehicleFileError, load_vehicle, vehicle_from_dict
from lancelet_ros.model.vehicle import Vehicle
from lancelet_ros.paths import read_yaml

LUMPED_ROV = os.path.join(os.path.dirname(__file__), 'fixtures', 'vehicles', 'lumped_rov.yaml')
DOC = read_yaml(LUMPED_ROV, 'vehicle file', VehicleFileError)


def vehicle(**changes) -> Vehicle:
    """The fixture with `changes` ({'lumped.linear_damping': [...], ...}) applied."""
    doc = copy.deepcopy(DOC)
    for path, value in changes.items():
        sec, key = path.split('.')
        doc.setdefault(sec, {})[key] = value
    return Vehicle(vehicle_from_dict(doc, 'lumped_rov.yaml'))


def neutral(**changes) -> Vehicle:
    """Neutrally buoyant (B = W): motion without a net vertical force."""
    return vehicle(**{'mass.buoyancy': DOC['mass']['m'] * 9.81, **changes})


def test_fixture_loads_as_a_lumped_vehicle():
    p = load_vehicle(LUMPED_ROV)
    assert p.kind == 'lumped' and p.hull is None
    v = Vehicle(p)
    assert v.B == pytest.approx(1000.0 * 9.81 * 2.05e-3)
    assert np.allclose(np.diag(v.M_A), [1.0, 1.6, 2.0, 0.004, 0.006, 0.005])
    assert v.n_strips == 0


def test_steady_speed_under_constant_thrust_is_the_closed_form_root():
    # propellers with an enormous zero-thrust speed: thrust does not depend on the inflow,
    # so the two surge thrusters push a constant 2 x 1.2 N at duty 0.5
    units = copy.deepcopy(DOC['thrusters'])
    units['defaults'].update(type='propeller', zero_thrust_speed=1.0e9)
    v = neutral(**{'thrusters.defaults': units['defaults']})
    X_u, X_uu = DOC['lumped']['linear_damping'][0], DOC['lumped']['quadratic_damping'][0]
    T = 2 * 1.2
    # X_u u + X_uu u|u| + T = 0 for u > 0
    u_star = (-X_u - np.sqrt(X_u**2 - 4.0 * X_uu * T)) / (2.0 * X_uu)
    x0 = v.initial_state(position=(0.0, 0.0, -5.0))
    tr = v.simulate(x0, np.tile([0.5, 0.5, 0.0, 0.0], (3000, 1)), 0.01)
    assert np.allclose(tr.thrust[-1], [1.2, 1.2, 0.0, 0.0], rtol=1e-8)
    assert tr.x[-1, 7] == pytest.approx(u_star, rel=1e-8)
    assert u_star == pytest.approx(0.5197, abs=1e-4)
    assert np.max(np.abs(tr.x[-1, 8:13])) < 1e-12           # pure surge stays pure surge
    # backwards, the reverse curve: 2 x 0.9 N and the same law with u < 0
    tr = v.simulate(x0, np.tile([-0.5, -0.5, 0.0, 0.0], (3000, 1)), 0.01)
    T = -1.8
    u_back = (-X_u - np.sqrt(X_u**2 + 4.0 * X_uu * T)) / (-2.0 * X_uu)
    assert u_back < 0 and tr.x[-1, 7] == pytest.approx(u_back, rel=1e-8)


def test_heave_free_decay_follows_the_linear_damping_exponential():
    # (without the fixture's heave-pitch coupling M_w, so that heave stays pure heave)
    Z_w, Z_wdot, m = -3.0, -2.0, DOC['mass']['m']
    v = neutral(**{'lumped.quadratic_damping': [-6.0, -12.0, 0.0, -0.02, -0.04, -0.03],
                   'coefficients.M_w': 0.0})
    w0, dt = 0.4, 0.01
    tr = v.simulate(v.initial_state(position=(0.0, 0.0, -5.0), nu=(0, 0, w0, 0, 0, 0)),
                    np.zeros((500, 4)), dt)
    expect = w0 * np.exp(Z_w * tr.t / (m - Z_wdot))          # (m - Z_wdot) w' = Z_w w
    assert np.max(np.abs(tr.x[:, 9] - expect)) < 1e-9
    assert tr.x[-1, 9] < 0.1 * w0                              # it did decay
    # with the quadratic term: (m - Z_wdot) w' = Z_w w + Z_ww w|w|, in closed form for w > 0
    Z_ww = -15.0
    v = neutral(**{'coefficients.M_w': 0.0})
    tr = v.simulate(v.initial_state(position=(0.0, 0.0, -5.0), nu=(0, 0, w0, 0, 0, 0)),
                    np.zeros((500, 4)), dt)
    d1, d2, mm = -Z_w, -Z_ww, m - Z_wdot
    expect = d1 * w0 / ((d1 + d2 * w0) * np.exp(d1 * tr.t / mm) - d2 * w0)
    assert np.max(np.abs(tr.x[:, 9] - expect)) < 1e-9


def energy(v: Vehicle, X: np.ndarray) -> np.ndarray:
    """Kinetic (M = M_RB + M_A) plus gravity's and buoyancy's potential energy, J."""
    h = v.params.lumped.height

    def frac(z):
        return min(max((0.5 * h - z) / h, 0.0), 1.0)
    E = np.empty(len(X))
    for k, x in enumerate(X):
        nu = x[7:13]
        R = quat.to_rotation_matrix(x[3:7])
        z_G = x[2] + (R @ v.r_G)[2]
        buoy = quad(frac, -1.0, x[2], points=[-0.5 * h, 0.5 * h])[0]   # int of f dz
        E[k] = 0.5 * nu @ v.M @ nu + v.W * z_G - v.B * buoy
    return E


@pytest.mark.parametrize('z0', [-3.0, 0.0])
def test_energy_never_increases_without_thrust(z0):
    # tumbling from a random state, deep and at the surface (the prism's buoyancy f(z) B
    # at the CB is conservative: its potential is -B times the integral of f); C_RB and C_A
    # do no work, the diagonal damping only takes energy out
    v = vehicle(**{'coefficients.Y_rdot': 0.01})      # an added-mass coupling too
    rng = np.random.default_rng(5)
    x0 = v.initial_state(position=(0.0, 0.0, z0), rpy=rng.uniform(-1, 1, 3),
                         nu=np.r_[rng.normal(0, 0.5, 3), rng.normal(0, 2.0, 3)])
    tr = v.simulate(x0, np.zeros((1500, 4)), 0.005)
    E = energy(v, tr.x)
    assert np.all(np.diff(E) <= 1e-9 * abs(E[0]) + 1e-12)
    assert E[-1] < E[0] - 0.5 * (E[0] - E.min()) and E[0] - E[-1] > 0.1


def test_floats_with_the_prism_draft_and_falls_out_of_the_air():
    v = vehicle(**{'lumped.linear_damping': [-1.5, -2.5, -6.0, -0.2, -0.3, -0.25]})
    h, W, B = v.params.lumped.height, v.W, v.B
    tr = v.simulate(v.initial_state(position=(0.0, 0.0, -1.0)), np.zeros((6000, 4)), 0.01)
    # floating: f B = W, so the CB is at depth h (W/B - 1/2)
    assert tr.x[-1, 2] == pytest.approx(-h * (W / B - 0.5), abs=1e-6)
    assert abs(tr.x[-1, 9]) < 1e-6
    # dropped from 1 m above the water it falls, splashes in and comes back up
    tr = v.simulate(v.initial_state(position=(0.0, 0.0, 1.0)), np.zeros((3000, 4)), 0.01)
    assert tr.nu_dot[0, 2] == pytest.approx(-W / (v.m + 2.0), rel=1e-9)   # no buoyancy
    assert tr.x[:, 2].min() < -h and tr.x[-1, 2] == pytest.approx(-h * (W / B - 0.5), abs=1e-3)


def test_a_buoyancy_offset_is_a_weight_that_pulls_at_the_surface_too():
    # an added weight of 0.3 N (buoyancy_offset = -0.3) sinks the float by 0.3 / B of the
    # prism height: it does not shrink with the submerged part as buoyancy does
    base = vehicle(**{'lumped.linear_damping': [-1.5, -2.5, -6.0, -0.2, -0.3, -0.25]})
    heavy = vehicle(**{'lumped.linear_damping': [-1.5, -2.5, -6.0, -0.2, -0.3, -0.25],
                       'mass.buoyancy_offset': -0.3})
    h, W, B = base.params.lumped.height, base.W, base.B
    assert heavy.B == B and heavy.W == pytest.approx(W + 0.3)
    x0 = base.initial_state(position=(0.0, 0.0, -1.0))
    z_base = base.simulate(x0, np.zeros((6000, 4)), 0.01).x[-1, 2]
    z_heavy = heavy.simulate(x0, np.zeros((6000, 4)), 0.01).x[-1, 2]
    assert z_base - z_heavy == pytest.approx(h * 0.3 / B, abs=1e-6)


@pytest.mark.parametrize('path, value, match', [
    ('lumped.volume', -1.0e-3, r'`lumped\.volume` must be in \(0\.0'),
    ('lumped.height', 0.0, r'`lumped\.height` must be in \(0\.0'),
    ('lumped.linear_damping', [-1, -1, 0.5, -1, -1, -1],
     r'`lumped\.linear_damping` \[2\] \(Z_w\) must be <= 0 .*adds energy'),
    ('lumped.quadratic_damping', [-1, -1, -1, 0.1, -1, -1],
     r'`lumped\.quadratic_damping` \[3\] \(K_pp\) must be <= 0'),
    ('lumped.added_mass', [-1, 2.0, -1, -1, -1, -1], r'`lumped\.added_mass` \[1\] \(Y_vdot\)'),
    ('lumped.added_mass', [-1, -1, -1], r'`lumped\.added_mass` must be a list of 6'),
    ('lumped.damping', [0] * 6, r'`lumped\.damping` is not a key of `lumped`'),
    ('hydrodynamics.crossflow', {'C_dc': 1.1}, r'`hydrodynamics\.crossflow` is not a key'),
    ('hull', {'a': 0.1}, r'`lumped` and `hull` exclude each other'),
])
def test_file_errors_name_the_key_and_the_file(path, value, match):
    doc = copy.deepcopy(DOC)
    sec, _, key = path.partition('.')
    if key:
        doc[sec][key] = value
    else:
        doc[sec] = value
    with pytest.raises(VehicleFileError, match=r'lumped_rov\.yaml: ' + match):
        vehicle_from_dict(doc, 'lumped_rov.yaml')


def test_missing_hull_and_lumped_and_fins_on_a_lumped_vehicle_are_named():
    doc = copy.deepcopy(DOC)
    del doc['lumped']
    with pytest.raises(VehicleFileError, match=r'`hull` is missing \(a vehicle without a hull '
                                               r'gives `lumped` instead\)'):
        vehicle_from_dict(doc, 'x.yaml')
    doc = copy.deepcopy(DOC)
    doc['appendages'] = [{'name': 'fin', 'position': [0, 0, 0], 'span_axis': [0, 1, 0],
                          'normal': [0, 0, 1], 'area': 0.01, 'span': 0.1}]
    with pytest.raises(VehicleFileError, match=r'`appendages` need a hull'):
        vehicle_from_dict(doc, 'x.yaml')


def test_mass_matrix_that_is_not_positive_definite_is_named():
    # a coupling stronger than the two inertias it couples makes M_A indefinite
    with pytest.raises(VehicleFileError, match=r'lumped_rov\.yaml: `coefficients` M_wdot make '
                                               r'the added-mass matrix M_A indefinite'):
        vehicle(**{'coefficients.M_wdot': 1.0})


def test_hull_code_runs_unchanged_on_a_lumped_vehicle():
    # HydroModel(params) of a lumped vehicle is its LumpedModel, so callers written for hull
    # vehicles (the derivative table, the controller's surge model) work on it
    from lancelet_ros.model.derivatives import derivative_table
    from lancelet_ros.model.hydrodynamics import HydroModel
    from lancelet_ros.model.lumped import LumpedModel
    p = load_vehicle(LUMPED_ROV)
    m = HydroModel(p)
    assert isinstance(m, LumpedModel)
    t = derivative_table(m)['total']
    assert t['Z_w'] == pytest.approx(-3.0, rel=1e-9) and t['X_uu'] == pytest.approx(-6.0)
    assert p.extent == (0.0, 0.0, 0.06)
