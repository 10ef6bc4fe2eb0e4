"""The numba fast path against the numpy reference path: same x_dot, same trajectory.

Hull vehicles, hull vehicles with `coefficients:` overrides, and lumped (hull-less) vehicles.
"""
import dataclasses
import os

import numpy as np
import pytest

from lancelet_ros.model.integrators import reference_rk4
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import Vehicle


def variants():
    """Each vehicle file, plus one with a current, lag-free thrusters and an offset CG."""
    out = {name: load_vehicle(name) for name in ('lancelet_4jet', 'lancelet_3jet', 'remus100')}
    p = out['lancelet_4jet']
    out['4jet_current_nolag'] = p.replace(
        environment=dataclasses.replace(p.environment, current=np.array([0.2, -0.1, 0.05]),
                                        supply_voltage=6.8),
        mass=dataclasses.replace(p.mass, r_G=np.array([0.003, 0.001, -0.004])),
        thrusters=tuple(dataclasses.replace(t, time_constant=0.0, deadband=0.12)
                        for t in p.thrusters))
    r = out['remus100']
    out['remus_current'] = r.replace(
        environment=dataclasses.replace(r.environment, current=np.array([-0.3, 0.2, 0.0])))
    # overrides of damping terms of every kind and of added-mass entries
    out['remus_overrides'] = r.replace(coefficients={
        'Z_ww': -100.0, 'M_q': -3.0, 'N_uv': -20.0, 'Y_vdot': -40.0, 'X_uu': -2.0,
        'M_uq': -5.0, 'Y_r': 1.5, 'K_p': -0.05, 'Y_rdot': 2.2, 'N_vv': 2.0})
    out['4jet_overrides'] = p.replace(coefficients={
        'X_u': -0.3, 'Z_w': -1.0, 'M_w': 0.02, 'N_r': -0.01, 'Z_wdot': -2.5, 'Y_uv': -4.0})
    lumped = load_vehicle(LUMPED_ROV)
    out['lumped_rov'] = lumped
    out['lumped_current_couplings'] = lumped.replace(
        environment=dataclasses.replace(lumped.environment, current=np.array([0.1, -0.2, 0.05])),
        mass=dataclasses.replace(lumped.mass, r_G=np.array([0.004, -0.002, -0.015])),
        coefficients={'Y_r': 0.2, 'N_v': -0.1, 'M_uw': 0.5, 'Z_uq': 0.3, 'Y_rdot': 0.01,
                      'Z_qdot': -0.02, 'Y_rr': 0.05})
    return out


LUMPED_ROV = os.path.join(os.path.dirname(__file__), 'fixtures', 'vehicles', 'lumped_rov.yaml')


VARIANTS = variants()


def random_state(v: Vehicle, rng) -> tuple[np.ndarray, np.ndarray]:
    x = v.initial_state(position=rng.normal(size=3), rpy=rng.uniform(-3, 3, size=3),
                        nu=np.r_[rng.normal(0.5, 1.0, 3), rng.normal(0, 1.0, 3)])
    x[13:] = rng.uniform(-1.1, 1.1, v.n_thrusters)
    u = np.r_[rng.uniform(-1.3, 1.3, v.n_thrusters), rng.uniform(-0.6, 0.6, v.n_fins)]
    return x, u


@pytest.mark.parametrize('name', sorted(VARIANTS))
def test_same_state_derivative_on_random_states(name):
    v = Vehicle(VARIANTS[name])
    rng = np.random.default_rng(11)
    for _ in range(200):
        x, u = random_state(v, rng)
        ref = v.derivatives(0.0, x, u)
        fast = v.derivatives_fast(0.0, x, u)
        scale = max(1.0, np.max(np.abs(ref)))
        assert np.max(np.abs(fast - ref)) <= 1e-12 * scale
    nu_dot, _T = v.accelerations(x, u)
    assert np.allclose(nu_dot, ref[7:13], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('name', sorted(VARIANTS))
def test_many_accelerations_at_once_equal_the_reference_per_sample(name):
    v = Vehicle(VARIANTS[name])
    rng = np.random.default_rng(13)
    pairs = [random_state(v, rng) for _ in range(50)]
    X, U = np.array([x for x, _ in pairs]), np.array([u for _, u in pairs])
    X[:10, 2] = rng.uniform(-0.1, 0.1, 10)              # some at the free surface
    many = v.accelerations_many(X, U)
    ref = np.array([v.derivatives(0.0, x, u)[7:13] for x, u in zip(X, U)])
    assert np.max(np.abs(many - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))
    with pytest.raises(ValueError, match='finite'):
        v.accelerations_many(np.where(np.arange(v.n_state) == 7, np.nan, X), U)


def manoeuvre(v: Vehicle, dt: float, t_end: float) -> np.ndarray:
    """A rich input: differential duty steps, reversals and fin sweeps."""
    t = np.arange(round(t_end / dt)) * dt
    n = v.n_thrusters
    U = np.zeros((len(t), v.n_u))
    for i in range(n):
        U[:, i] = 0.6 + 0.5 * np.sin(0.7 * t + 2.0 * i) * np.sign(np.sin(0.3 * t + i))
    for j in range(v.n_fins):
        U[:, n + j] = 0.5 * np.sin(1.1 * t + j)
    return U


@pytest.mark.parametrize('name', ['lumped_rov', 'lumped_current_couplings', '4jet_overrides'])
def test_same_state_derivative_at_the_free_surface(name):
    # within the lumped prism's height of z = 0 (and the hull's strips piercing it)
    v = Vehicle(VARIANTS[name])
    rng = np.random.default_rng(12)
    for _ in range(200):
        x, u = random_state(v, rng)
        x[2] = rng.uniform(-0.1, 0.1)
        ref = v.derivatives(0.0, x, u)
        fast = v.derivatives_fast(0.0, x, u)
        assert np.max(np.abs(fast - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


@pytest.mark.parametrize('name', ['lancelet_4jet', 'remus_current', '4jet_current_nolag',
                                  'remus_overrides', 'lumped_rov', 'lumped_current_couplings'])
def test_same_ten_second_trajectory(name):
    v = Vehicle(VARIANTS[name])
    dt = 0.01
    U = manoeuvre(v, dt, 10.0)
    x0 = v.initial_state(rpy=(0.1, -0.2, 0.3), nu=(0.2, 0, 0, 0, 0, 0))
    tr = v.simulate(x0, U, dt)
    X_ref = reference_rk4(v, x0, U, dt)
    assert np.max(np.abs(tr.x - X_ref)) <= 1e-9
    # the manoeuvre moved the vehicle: the comparison is not between two resting states
    assert np.ptp(tr.x[:, 7]) > 0.1 and np.ptp(tr.x[:, 12]) > 0.05
    # per-sample outputs agree with the model at those samples
    k = 517
    nu_dot, T = v.accelerations(tr.x[k], tr.u[k])
    assert np.allclose(tr.nu_dot[k], nu_dot, atol=1e-12)
    assert np.allclose(tr.thrust[k], T, atol=1e-12)


def test_python_step_equals_simulate():
    v = Vehicle(VARIANTS['remus100'])
    dt = 0.02
    U = manoeuvre(v, dt, 2.0)
    x0 = v.initial_state(nu=(1.0, 0, 0, 0, 0, 0))
    tr = v.simulate(x0, U, dt)
    x = x0
    for k, uk in enumerate(U):
        x = v.step(x, uk, dt)
        assert np.array_equal(x, tr.x[k + 1])
