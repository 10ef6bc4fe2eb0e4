"""The free surface z = 0: a buoyant vehicle floats at the draft its geometry predicts, its
bobbing dies out, a vertical one surfacing tips over to float level, and the fast path, the
batch path and the reference agree there as under water.

The expected draft is computed here from the vehicle file's Myring profile by bisection on the
circle-segment volume, independently of the model's strips.
"""
import dataclasses
import math

import numpy as np
import pytest
import yaml

from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.batch import simulate_batch
from lancelet_ros.model.integrators import reference_rk4
from lancelet_ros.model.params import VehicleFileError, load_vehicle, vehicle_from_dict
from lancelet_ros.model.vehicle import Vehicle
from lancelet_ros.paths import vehicle_path

P4 = load_vehicle('lancelet_4jet')
REMUS = load_vehicle('remus100')


def light(params, fraction):
    """The vehicle with its mass (and so W) cut to `fraction` of its buoyancy: it floats high."""
    W = fraction * Vehicle(params).B
    return params.replace(mass=dataclasses.replace(params.mass, m=W / params.fluid.gravity))


def myring_radius(h, xi):
    """Myring profile (DESIGN.md appendix A), xi from the tip of the untrimmed profile."""
    a, b, c, d, n, th = h.a, h.b, h.c, h.d, h.n, h.theta
    nose = 0.5 * d * np.clip(1.0 - ((xi - a) / a) ** 2, 0.0, None) ** (1.0 / n)
    t = xi - (a + b)
    tail = (0.5 * d - (3 * d / (2 * c**2) - math.tan(th) / c) * t**2
            + (d / c**3 - math.tan(th) / c**2) * t**3)
    return np.where(xi <= a, nose, np.where(xi <= a + b, 0.5 * d, tail))


def level_draft(params, W, B) -> float:
    """Depth of the axis (m) at which a level hull's submerged volume is W/B of its volume.

    Circle segment below a waterline at height d above the centre of a circle of radius R:
    R^2 acos(-d/R) + d sqrt(R^2 - d^2). Bisection on d.
    """
    h = params.hull
    xi = np.linspace(h.a_offset, h.a + h.b + h.c - h.c_offset, 200001)
    R = myring_radius(h, xi)
    full = np.trapezoid(np.pi * R**2, xi)

    def submerged(d):
        e = np.clip(d / np.maximum(R, 1e-300), -1.0, 1.0)
        return np.trapezoid(R**2 * np.arccos(-e) + d * R * np.sqrt(1.0 - e**2), xi)
    lo, hi = -h.d, h.d
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if submerged(mid) < W / B * full else (lo, mid)
    return 0.5 * (lo + hi)


CASES = {'lancelet_4jet': P4, '4jet_light': light(P4, 0.6), 'remus100': REMUS,
         'remus_light': light(REMUS, 0.5)}


@pytest.mark.parametrize('name', sorted(CASES))
def test_released_below_it_rises_and_floats_at_the_draft_of_its_geometry(name):
    v = Vehicle(CASES[name])
    assert v.B > v.W                                            # buoyant
    tr = v.simulate(v.initial_state(position=(0.0, 0.0, -1.0)), np.zeros((6000, v.n_u)), 0.01)
    depth = -tr.x[:, 2]
    expected = level_draft(v.params, v.W, v.B)
    assert depth[0] == 1.0 and depth.min() < expected           # it came up through it
    # settled (60 s): at rest vertically and in rotation (it may still coast in surge, where
    # only quadratic drag acts), level, at the draft the circle-segment volume predicts;
    # 0.5 mm is about the 40 strips' discretisation of the profile
    z_dot = quat.rotate(tr.x[-1, 3:7], tr.x[-1, 7:10])[2]
    assert abs(z_dot) < 1e-5 and np.max(np.abs(tr.x[-1, 10:13])) < 1e-4
    rpy = quat.to_euler(tr.x[-1, 3:7])
    assert abs(rpy[0]) < 1e-3 and abs(rpy[1]) < math.radians(1.0)
    assert depth[-1] == pytest.approx(expected, abs=5e-4)
    # the hull really is out of the water: the axis is less than a radius deep
    assert depth[-1] < 0.5 * v.params.hull.d


@pytest.mark.parametrize('name', ['4jet_light', 'remus_light'])
def test_bobbing_at_the_surface_dies_out(name):
    """Pushed 1 cm down from its floating draft and let go, a hull with a real freeboard loses
    about half of each heave swing (wave radiation; quadratic drag alone would keep most of a
    small swing), and after 10 s the swing is gone."""
    v = Vehicle(CASES[name])
    d0 = level_draft(v.params, v.W, v.B)
    push = 0.01
    tr = v.simulate(v.initial_state(position=(0.0, 0.0, -(d0 + push))),
                    np.zeros((1000, v.n_u)), 0.01)
    z = tr.x[:, 2] + d0
    # peaks of |z| between sign changes
    sign = np.sign(z)
    cuts = np.flatnonzero(sign[1:] != sign[:-1]) + 1
    peaks = np.array([np.max(np.abs(seg)) for seg in np.split(z, cuts)[1:-1]])
    assert len(peaks) >= 3
    assert peaks[0] < 0.7 * push and np.all(peaks[1:3] < 0.7 * peaks[0:2])
    assert np.max(np.abs(z[-100:])) < 2e-3 * push
    assert np.max(np.abs(tr.x[-100:, 9])) < 1e-4


def test_vertical_vehicle_surfacing_pokes_its_nose_out_and_tips_over_to_float_level():
    v = Vehicle(CASES['4jet_light'])
    x0 = v.initial_state(position=(0.0, 0.0, -1.0), rpy=(0.0, -math.pi / 2, 0.0))  # nose up
    tr = v.simulate(x0, np.zeros((4000, v.n_u)), 0.01)
    nose = tr.x[:, 2] + quat.rotate(tr.x[:, 3:7], np.array([v.hydro.geometry.x_nose, 0, 0]))[:, 2]
    axis_up = quat.rotate(tr.x[:, 3:7], np.array([1.0, 0, 0]))[:, 2]
    k_out = int(np.argmax(nose > 0.0))
    assert nose[k_out] > 0.0 and axis_up[k_out] > 0.99         # nose out while vertical
    assert np.max(nose) > 0.1
    # then it falls over and floats level at its draft
    assert np.max(np.abs(axis_up[-500:])) < math.sin(math.radians(2.0))
    assert -tr.x[-1, 2] == pytest.approx(level_draft(v.params, v.W, v.B), abs=5e-4)


def test_deep_water_is_deep_whatever_the_depth():
    """Below the surface nothing depends on depth: same x_dot at 3 m and at 300 m."""
    v = Vehicle(REMUS)
    rng = np.random.default_rng(5)
    for _ in range(50):
        x = v.initial_state(rpy=rng.uniform(-3, 3, 3), nu=rng.normal(0, 1, 6))
        u = rng.uniform(-1, 1, v.n_u)
        a, b = x.copy(), x.copy()
        a[2], b[2] = -3.0, -300.0
        assert np.array_equal(v.derivatives(0, a, u), v.derivatives(0, b, u))
        assert np.array_equal(v.derivatives_fast(0, a, u), v.derivatives_fast(0, b, u))


@pytest.mark.parametrize('name', ['remus100', '4jet_light'])
def test_fast_path_matches_the_reference_at_the_surface(name):
    v = Vehicle(CASES[name])
    rng = np.random.default_rng(8)
    n_cut = 0
    for _ in range(300):
        z = rng.uniform(-0.4, 0.3) * v.hydro.geometry.length
        x = v.initial_state(position=(0.0, 0.0, z),
                            rpy=rng.uniform(-3, 3, 3), nu=rng.normal(0, 1, 6))
        x[13:] = rng.uniform(-1, 1, v.n_thrusters)
        u = rng.uniform(-1.2, 1.2, v.n_u)
        ref = v.derivatives(0.0, x, u)
        fast = v.derivatives_fast(0.0, x, u)
        assert np.max(np.abs(fast - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))
        f = v.hydro.surface.state(x[2], quat.to_rotation_matrix(x[3:7])[2])[0]
        n_cut += bool(np.any((f > 0.0) & (f < 1.0)))
    assert n_cut > 100                                          # most states cut the surface


def test_surfacing_trajectory_fast_equals_reference_and_batch():
    """Pitch up, drive to the surface and through it: fast RK4, reference RK4 and batch."""
    p = CASES['4jet_light']
    v = Vehicle(p)
    dt = 0.01
    t = np.arange(1000) * dt
    U = np.zeros((len(t), 4))
    U[:, :] = 0.6
    U[:, 2] += 0.3 * np.sin(0.8 * t)                           # pitch about, in and out
    U[:, 0] -= 0.3 * np.sin(0.8 * t)
    x0 = v.initial_state(position=(0.0, 0.0, -0.5), rpy=(0.0, -0.6, 0.0))
    tr = v.simulate(x0, U, dt)
    X_ref = reference_rk4(v, x0, U, dt)
    assert np.max(np.abs(tr.x - X_ref)) <= 1e-9
    assert np.max(tr.x[:, 2]) > 0.0 and np.min(tr.x[:, 2]) < -0.2   # it did cross the surface
    plist = [p, p.replace(hydro=dataclasses.replace(p.hydro, drag_scale=1.3))]
    X = simulate_batch(plist, x0, U, dt)
    assert np.max(np.abs(X[0] - tr.x)) <= 1e-12
    assert np.max(np.abs(X[1] - Vehicle(plist[1]).simulate(x0, U, dt).x)) <= 1e-12


def test_appendage_volume_adds_to_the_buoyancy_when_the_file_gives_none():
    """Each appendage's optional `volume` displaces water: B = rho g (V_hull + sum volumes);
    a file that states its buoyancy keeps it."""
    fins = tuple(dataclasses.replace(a, volume=2.0e-5) for a in REMUS.appendages)
    free = REMUS.replace(mass=dataclasses.replace(REMUS.mass, buoyancy=None))
    V_hull = Vehicle(free).hydro.geometry.volume
    rho_g = REMUS.fluid.density * REMUS.fluid.gravity
    assert Vehicle(free).B == pytest.approx(rho_g * V_hull, rel=1e-12)
    assert Vehicle(free.replace(appendages=fins)).B == pytest.approx(
        rho_g * (V_hull + 4 * 2.0e-5), rel=1e-12)
    assert Vehicle(REMUS.replace(appendages=fins)).B == REMUS.mass.buoyancy
    with open(vehicle_path('remus100')) as f:
        doc = yaml.safe_load(f)
    doc['appendages'][0]['volume'] = 1.0e-5
    assert vehicle_from_dict(doc).appendages[0].volume == 1.0e-5
    doc['appendages'][0]['volume'] = -1.0e-5
    with pytest.raises(VehicleFileError, match=r'appendages\[0\].volume'):
        vehicle_from_dict(doc)
