"""The numba kernels hydro_wrench_nb and damping_wrench_add_nb against the numpy reference
HydroModel.wrench and terms.damping_wrench (1e-12)."""
import dataclasses
import os

import numpy as np
import pytest

from lancelet_ros.model.hydrodynamics import (
    HydroModel,
    damping_wrench_add_nb,
    hydro_wrench_nb,
    water_model,
)
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.terms import N_DAMPING, damping_wrench


@pytest.mark.parametrize('name', ['remus100', 'lancelet_3jet', 'lancelet_4jet'])
def test_kernel_matches_reference(name):
    model = HydroModel(load_vehicle(name))
    rng = np.random.default_rng(42)
    nus = rng.normal(size=(300, 6)) * [2.0, 0.7, 0.7, 2.0, 1.0, 1.0]
    nus[:50, 0] = 0.0                         # alpha = 90 degrees
    nus[50:60] = 0.0                          # zero speed
    nus[60:70, 1:] = 0.0                      # pure surge
    nus[70:120, 0] = -np.abs(nus[70:120, 0])  # backing up
    for nu in nus:
        d = rng.normal(size=len(model.fin_inputs)) * 0.4   # some beyond the fin stops
        ref = model.wrench(nu, d)
        fast = hydro_wrench_nb(nu, d, model.M_A, model.drag_scale, model.packed)
        assert np.allclose(fast, ref, rtol=1e-12, atol=1e-12 * (1 + np.abs(ref).max()))


def test_kernel_takes_M_A_and_drag_scale_as_arguments():
    # batch runs vary them per vehicle without rebuilding the model
    p = load_vehicle('remus100')
    base = HydroModel(p)
    changed = HydroModel(p.replace(hydro=dataclasses.replace(p.hydro, drag_scale=1.7,
                                                             added_mass_scale=0.8)))
    nu = np.array([1.2, 0.3, -0.2, 0.5, 0.1, -0.4])
    d = np.array([0.05, -0.1])
    fast = hydro_wrench_nb(nu, d, 0.8 * base.M_A, 1.7, base.packed)
    assert np.allclose(fast, changed.wrench(nu, d), rtol=1e-12, atol=1e-12)


def test_coefficient_terms_kernel_matches_the_reference_sum():
    # every one of the 28 basis functions, with a random coefficient each, at random states
    rng = np.random.default_rng(7)
    for _ in range(200):
        c = rng.normal(size=N_DAMPING)
        nu = rng.normal(size=6) * [1.0, 0.5, 0.5, 2.0, 1.0, 1.0]
        out = rng.normal(size=6)
        ref = out + 1.7 * damping_wrench(c, nu)
        damping_wrench_add_nb(c, nu, 1.7, out)
        assert np.allclose(out, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('kind', ['overrides', 'lumped'])
def test_wrench_fast_matches_reference_with_coefficient_terms(kind):
    if kind == 'lumped':
        path = os.path.join(os.path.dirname(__file__), 'fixtures', 'vehicles',
                            'lumped_rov.yaml')
        model = water_model(load_vehicle(path).replace(coefficients={'Y_r': 0.3, 'N_v': 0.1}))
    else:
        model = water_model(load_vehicle('remus100').replace(
            coefficients={'Z_ww': -90.0, 'M_q': -2.0, 'N_ur': -3.0, 'Y_vdot': -38.0}))
    rng = np.random.default_rng(3)
    for _ in range(100):
        nu = rng.normal(size=6)
        d = rng.normal(size=len(model.fin_inputs)) * 0.3
        ref = model.wrench(nu, d)
        assert np.allclose(model.wrench_fast(nu, d), ref, rtol=1e-12,
                           atol=1e-12 * (1 + np.abs(ref).max()))
