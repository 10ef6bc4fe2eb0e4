"""Physics the whole model must obey: energy, drag balance at steady surge, roll period.

Predictions are computed here from first principles and the vehicle file's geometry, not
from the code under test (the added-mass term K_pdot enters as an input).
"""
import dataclasses
import math

import numpy as np
import pytest
from scipy.special import ellipk

from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import Vehicle

P4 = load_vehicle('lancelet_4jet')
# initial CB position far below the free surface (z = 0): these tests are about deep water
DEEP = (0.0, 0.0, -100.0)


def quiet(params, gravity=None, **mass):
    """No damping, lift or roll damping (drag_scale = 0 leaves -C_A nu_r nu_r); optionally
    gravity off (W = B = 0: no restoring) and mass-property changes."""
    fluid = params.fluid if gravity is None else dataclasses.replace(params.fluid,
                                                                     gravity=gravity)
    return params.replace(fluid=fluid,
                          hydro=dataclasses.replace(params.hydro, drag_scale=0.0, K_pp=0.0),
                          mass=dataclasses.replace(params.mass, **mass))


def kinetic_energy(v: Vehicle, X: np.ndarray) -> np.ndarray:
    nu = X[:, 7:13]
    return 0.5 * np.einsum('ki,ij,kj->k', nu, v.M, nu)


NU0 = np.array([0.6, 0.08, -0.05, 1.5, 0.4, -0.6])


def test_kinetic_energy_is_conserved_without_damping_restoring_and_thrust():
    # CG off the CB in all three axes so every C_RB coupling takes part; C_A from M_A
    v = Vehicle(quiet(P4, gravity=0.0, r_G=np.array([0.005, 0.002, -0.004])))
    assert v.W == 0.0 and v.B == 0.0
    assert np.abs(v.M_A).max() > 0.1                        # the added mass is in play
    x0 = v.initial_state(rpy=(0.3, 0.2, -1.0), nu=NU0)
    tr = v.simulate(x0, np.zeros((20000, v.n_u)), 0.005)   # 100 s, thrusters idle
    assert np.all(tr.thrust == 0.0)
    E = kinetic_energy(v, tr.x)
    assert np.max(np.abs(E / E[0] - 1.0)) < 1e-6
    # the motion is not trivial: the rates were exchanged between axes (Munk moment, C_RB)
    assert np.ptp(tr.x[:, 11]) > 0.2 and np.ptp(tr.x[:, 7]) > 0.1


def test_mechanical_energy_is_conserved_with_restoring_on():
    """With gravity and buoyancy back: kinetic + potential (W z_G - B z_B) is constant."""
    v = Vehicle(quiet(P4, r_G=np.array([0.004, 0.001, -0.004])))
    x0 = v.initial_state(position=DEEP, rpy=(0.5, 0.3, 0.0), nu=NU0)
    # 20 s: without drag the net buoyancy accelerates it for ever, and fast motion is where
    # RK4's own (h^4) error shows
    tr = v.simulate(x0, np.zeros((4000, v.n_u)), 0.005)
    z_G = tr.x[:, 2] + quat.rotate(tr.x[:, 3:7], v.r_G)[:, 2]
    E = kinetic_energy(v, tr.x) + v.W * z_G - v.B * tr.x[:, 2]
    assert np.max(np.abs(E - E[0])) < 1e-6 * np.max(kinetic_energy(v, tr.x))
    assert abs(v.W - v.B) > 0.1 and np.ptp(tr.x[:, 2]) > 1.0   # it rose or sank a lot


def myring_radius(h, xi):
    """Myring profile (DESIGN.md appendix A), xi from the tip of the untrimmed profile."""
    a, b, c, d, n, th = h.a, h.b, h.c, h.d, h.n, h.theta
    xi = np.asarray(xi, dtype=float)
    nose = 0.5 * d * np.clip(1.0 - ((xi - a) / a) ** 2, 0.0, None) ** (1.0 / n)
    t = xi - (a + b)
    tail = (0.5 * d - (3 * d / (2 * c**2) - math.tan(th) / c) * t**2
            + (d / c**3 - math.tan(th) / c**2) * t**3)
    return np.where(xi <= a, nose, np.where(xi <= a + b, 0.5 * d, tail))


def myring_X_uu(p, C_ss: float) -> float:
    """X_uu = -1/2 rho A_f C_d with Myring's C_d, from the vehicle file's hull geometry."""
    h = p.hull
    xi = np.linspace(h.a_offset, h.a + h.b + h.c - h.c_offset, 400001)
    l = xi[-1] - xi[0]
    A_p = np.trapezoid(2.0 * myring_radius(h, xi), xi)
    A_f = math.pi * h.d**2 / 4.0
    C_d = C_ss * math.pi * (A_p / A_f) * (1.0 + 60.0 * (h.d / l) ** 3 + 0.0025 * (l / h.d))
    return -0.5 * p.fluid.density * A_f * C_d


@pytest.mark.parametrize('name', ['lancelet_4jet', 'remus100'])
def test_steady_surge_speed_matches_the_myring_drag_balance(name):
    """Constant duty: the speed settles where the thrust (after the inflow loss) equals the
    axial drag, Myring's hull drag plus each fin's profile drag 1/2 rho S C_D0 u^2.

    Neutral buoyancy, so the run stays level. The finless Lancelet is directionally unstable
    (Munk moment): a CG below the CB couples the surge acceleration into pitch and starts the
    divergence, so its CG is put at the CB and the exactly symmetric run stays straight. The
    finned REMUS keeps its CG and is stable.
    """
    C_ss = 3.4e-3
    P = load_vehicle(name)
    r_G = np.zeros(3) if name == 'lancelet_4jet' else P.mass.r_G
    p = P.replace(hydro=dataclasses.replace(P.hydro, C_ss=C_ss),
                  mass=dataclasses.replace(P.mass, buoyancy=P.mass.m * P.fluid.gravity,
                                           buoyancy_offset=0.0, r_G=r_G))
    X_uu = myring_X_uu(p, C_ss) - sum(0.5 * p.fluid.density * f.area * f.C_D0
                                      for f in p.appendages)
    v = Vehicle(p)
    U = np.zeros((5000, v.n_u))
    U[:, :v.n_thrusters] = 0.7
    tr = v.simulate(v.initial_state(position=DEEP), U, 0.01)                # 50 s
    u = tr.x[-1, 7]
    assert abs(tr.nu_dot[-1, 0]) < 1e-6 * u and np.all(np.abs(tr.x[-1, 8:13]) < 1e-5)
    T = tr.thrust[-1].sum()
    assert T == pytest.approx(-X_uu * u * abs(u), rel=1e-3)
    assert 0.3 < u < 5.0


def test_roll_period_from_metacentric_height_and_roll_inertia():
    BG = 0.004
    p = quiet(P4, r_G=np.array([0.0, 0.0, -BG]), buoyancy=P4.mass.m * P4.fluid.gravity,
              buoyancy_offset=0.0)
    v = Vehicle(p)
    W = v.W
    I_xx = p.mass.inertia[0, 0]
    K_pdot = -v.M_A[3, 3]
    T0 = 2.0 * math.pi * math.sqrt((I_xx + abs(K_pdot)) / (W * BG))
    phi0 = math.radians(30.0)
    T_pred = T0 * 2.0 / math.pi * ellipk(math.sin(phi0 / 2.0) ** 2)   # pendulum amplitude
    dt = T0 / 400.0
    tr = v.simulate(v.initial_state(position=DEEP, rpy=(phi0, 0.0, 0.0)),
                    np.zeros((4000, v.n_u)), dt)
    phi = quat.to_euler(tr.x[:, 3:7])[:, 0]
    # downward zero crossings, linearly interpolated
    k = np.flatnonzero((phi[:-1] > 0) & (phi[1:] <= 0))
    t_cross = tr.t[k] + dt * phi[k] / (phi[k] - phi[k + 1])
    periods = np.diff(t_cross)
    assert len(periods) >= 5
    assert np.std(periods) < 1e-3 * np.mean(periods)         # undamped, regular
    assert abs(np.max(phi) - phi0) < 1e-3                      # keeps its amplitude
    assert np.mean(periods) == pytest.approx(T_pred, rel=0.01)
    # closer still: the body rolls about the CB only if the CB is held; free, the CG swings
    # sideways and drags the sway (added) mass along, which takes (m BG)^2 / (m + |Y_vdot|)
    # off the roll inertia (the linearised roll-sway pair's Schur complement)
    m, Y_vdot = p.mass.m, -v.M_A[1, 1]
    I_eff = I_xx + abs(K_pdot) - (m * BG) ** 2 / (m + abs(Y_vdot))
    T_free = 2.0 * math.pi * math.sqrt(I_eff / (W * BG)) * 2.0 / math.pi * ellipk(
        math.sin(phi0 / 2.0) ** 2)
    assert np.mean(periods) == pytest.approx(T_free, rel=1e-3)
