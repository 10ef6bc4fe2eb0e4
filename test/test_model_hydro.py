"""Vector-based damping, body lift and fins: physics that must hold at any angle of attack."""
import dataclasses
import math

import numpy as np
import pytest

from lancelet_ros.model.hydrodynamics import HydroModel
from lancelet_ros.model.params import load_vehicle

MIRROR_Y = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])   # y -> -y: v, p, r and Y, K, N flip


@pytest.fixture(scope='module')
def remus():
    return HydroModel(load_vehicle('remus100'))


@pytest.fixture(scope='module')
def lancelet():
    return HydroModel(load_vehicle('lancelet_3jet'))


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    nu = rng.normal(size=(n, 6)) * [1.5, 0.5, 0.5, 1.0, 0.5, 0.5]
    nu[: n // 4, 0] = 0.0                       # 90 degrees angle of attack
    nu[n // 4: n // 2, 0] *= -1                 # backing up
    return nu


def test_damping_never_does_positive_work(remus, lancelet):
    # every component's force opposes its own local velocity, so nu . tau_d <= 0 (C_A out)
    for model in (remus, lancelet):
        for nu in _states(400):
            tau = model.damping(nu)
            assert nu @ tau <= 1e-12 * (1 + np.abs(tau).sum())


def test_added_mass_coriolis_does_no_work(remus):
    for nu in _states(100, seed=3):
        tau_ca = remus.wrench(nu) - remus.damping(nu)
        assert abs(nu @ tau_ca) < 1e-10 * (1 + np.abs(tau_ca).sum())


def test_zero_speed_gives_zero_force(remus):
    d = np.array([0.2, -0.3])
    assert np.array_equal(remus.wrench(np.zeros(6), d), np.zeros(6))
    assert np.array_equal(remus.wrench_fast(np.zeros(6), d), np.zeros(6))


def test_pure_sway_at_90_degrees_is_the_crossflow_integral(lancelet):
    # finless hull, u = 0: Y = -1/2 rho C_dc integral 2R dx v|v|, N with weight x; the
    # Myring profile written out here, integrated by fine trapezoid (independent of hull.py)
    p = lancelet.params
    h, rho, C_dc = p.hull, p.fluid.density, p.hydro.C_dc
    s = np.linspace(0.0, h.length, 200001)              # from the nose
    xi = s + h.a_offset
    R = np.where(xi < h.a, h.d / 2 * np.clip(1 - ((xi - h.a) / h.a) ** 2, 0, 1) ** (1 / h.n),
                 h.d / 2)
    t = xi - h.a - h.b
    tail = (h.d / 2 - (3 * h.d / (2 * h.c**2) - math.tan(h.theta) / h.c) * t**2
            + (h.d / h.c**3 - math.tan(h.theta) / h.c**2) * t**3)
    R = np.where(t > 0, tail, R)
    x = h.x_cb - s
    Y_per_v2 = -0.5 * rho * C_dc * np.trapezoid(2 * R, s)
    N_per_v2 = -0.5 * rho * C_dc * np.trapezoid(2 * R * x, s)
    for v in (0.3, -0.7):
        tau = lancelet.wrench(np.array([0.0, v, 0, 0, 0, 0]))
        # 40 midpoint strips: within 0.5 % of the integral
        assert tau[1] == pytest.approx(Y_per_v2 * v * abs(v), rel=5e-3)
        # N is a small first moment (the CB is at the volume centroid): its centre of
        # pressure N/Y agrees to 1 mm
        assert tau[5] / tau[1] == pytest.approx(N_per_v2 / Y_per_v2, abs=1e-3)
        assert tau[0] == 0 and tau[2] == 0 and tau[3] == 0 and tau[4] == 0


def test_force_is_continuous_through_90_degrees(remus, lancelet):
    # sweep the angle of attack in the pitch plane at 1 m/s, through 90 and 180 degrees:
    # neighbouring samples 0.01 degree apart differ by a small fraction of the force scale
    for model in (remus, lancelet):
        a = np.radians(np.arange(60.0, 200.0, 0.01))
        F = np.array([model.wrench(np.array([math.cos(x), 0, math.sin(x), 0, 0, 0]))
                      for x in a])
        scale = np.abs(F).max(axis=0) + 1e-12
        jump = np.abs(np.diff(F, axis=0)).max(axis=0) / scale
        assert jump.max() < 2e-3
        # either side of 90 degrees: equal to 1e-6 of the scale
        e = 1e-7
        Fm = model.wrench(np.array([math.cos(math.pi / 2 - e), 0, math.sin(math.pi / 2 - e),
                                    0, 0, 0]))
        Fp = model.wrench(np.array([math.cos(math.pi / 2 + e), 0, math.sin(math.pi / 2 + e),
                                    0, 0, 0]))
        assert np.all(np.abs(Fp - Fm) < 1e-6 * scale)


def test_mirror_symmetry(remus):
    # y -> -y: the REMUS is symmetric, the rudder input flips, the elevator does not
    rng = np.random.default_rng(5)
    for nu in _states(50, seed=7):
        d = rng.normal(size=2) * 0.2
        tau = remus.wrench(nu, d)
        tau_m = remus.wrench(MIRROR_Y * nu, d * [-1.0, 1.0])
        assert np.allclose(tau_m, MIRROR_Y * tau, rtol=1e-12, atol=1e-12)


def test_body_lift_vanishes_at_90_degrees_and_resists_sideslip_both_ways(lancelet):
    co = lancelet.coefficients
    for u in (1.0, -1.0):                         # forward and backing up
        F = lancelet.body_lift(np.array([u, 0.1, 0, 0, 0, 0]))
        assert F[1] < 0
        x = co.x_cp if u > 0 else co.x_cp_reverse
        assert F[5] == pytest.approx(x * F[1])    # acts at its centre of pressure
    assert np.all(lancelet.body_lift(np.array([0.0, 1.0, 0.5, 0, 0, 0])) == 0)


def test_fin_deflection_senses_and_saturation(remus):
    # FLU: positive rudder -> positive (nose to port) yaw moment, positive elevator ->
    # positive (nose down) pitch moment, both from a tail force (DESIGN.md 2, remus100.yaml)
    nu = np.array([1.5, 0, 0, 0, 0, 0])
    base = remus.wrench(nu)
    dr = remus.wrench(nu, [0.1, 0.0]) - base
    de = remus.wrench(nu, [0.0, 0.1]) - base
    assert dr[5] > 0 and dr[1] < 0 and abs(dr[4]) < 1e-9 * abs(dr[5])
    assert de[4] > 0 and de[2] > 0 and abs(de[5]) < 1e-9 * abs(de[4])
    # small deflection: lift slope C_Lalpha per fin pair, 2 * 1/2 rho S C_La U^2 delta
    fin = remus.params.appendages[0]
    expected = 2 * 0.5 * 1030 * fin.area * remus.coefficients.fin_C_Lalpha[0] * 1.5**2 * 0.01
    d_small = remus.wrench(nu, [0.01, 0.0]) - base
    assert -d_small[1] == pytest.approx(expected, rel=2e-3)
    # beyond max_deflection (0.35 rad) the fin stays at its stop
    assert np.allclose(remus.wrench(nu, [0.6, 0]), remus.wrench(nu, [0.35, 0]))


def test_drag_scale_multiplies_every_damping_force():
    p = load_vehicle('remus100')
    m1 = HydroModel(p)
    m2 = HydroModel(p.replace(hydro=dataclasses.replace(p.hydro, drag_scale=2.5)))
    for nu in _states(20, seed=11):
        assert np.allclose(m2.damping(nu, [0.1, 0.2]), 2.5 * m1.damping(nu, [0.1, 0.2]))
        assert np.allclose(m2.wrench(nu) - m2.damping(nu), m1.wrench(nu) - m1.damping(nu))


def test_bad_inputs_raise(remus):
    with pytest.raises(ValueError, match='nu_r'):
        remus.wrench(np.zeros(5))
    with pytest.raises(ValueError, match='fin inputs'):
        remus.wrench(np.zeros(6), np.zeros(3))
    with pytest.raises(ValueError, match='trim speed'):
        HydroModel(remus.params, trim_speed=0.0)
