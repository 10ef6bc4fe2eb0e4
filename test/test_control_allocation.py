"""Bounded allocation: the active-set solver against scipy's lsq_linear, bounds, and what the
jet layouts can do (4-jet and 3-jet Lancelet)."""
import numpy as np
import pytest
from scipy.optimize import lsq_linear

from lancelet_ros.control.allocation import Allocator, JetAllocator, default_weights
from lancelet_ros.model import thrusters as thr
from lancelet_ros.model.params import load_vehicle

X, K, M, N = 0, 3, 4, 5


@pytest.fixture(scope='module')
def p4():
    return load_vehicle('lancelet_4jet')


def _layout_B(positions, directions, reaction=0.0):
    """B (6, n) written out here (columns [d; r x d + k d]), independent of model/thrusters."""
    cols = []
    for r, d in zip(positions, directions):
        r, d = np.asarray(r, float), np.asarray(d, float)
        cols.append(np.concatenate([d, np.cross(r, d) + reaction * d]))
    return np.array(cols).T


def _three_jet_B(l=0.22, a=0.03):
    """Three aft jets at 120 degrees, one at the top, all pushing along +x."""
    ang = np.radians([90.0, 210.0, 330.0])             # angle in the y-z plane from +y
    pos = [(-l, a * np.cos(t), a * np.sin(t)) for t in ang]
    return _layout_B(pos, [(1, 0, 0)] * 3)


def _reference(al: Allocator, tau, lo, hi):
    """lsq_linear's optimum: the better of its two methods (on the random 6-thruster layout
    'bvls' sometimes stops short of the optimum that 'trf' and the active set agree on)."""
    A, b = al.least_squares_form(tau)
    best = None
    for method in ('trf', 'bvls'):
        r = lsq_linear(A, b, bounds=(lo, hi), method=method, tol=1e-15)
        c = 0.5 * float(np.sum((A @ r.x - b) ** 2))
        if best is None or c < best[1]:
            best = (r.x, c)
    return best


def _cost(al: Allocator, tau, T):
    A, b = al.least_squares_form(tau)
    return 0.5 * float(np.sum((A @ T - b) ** 2))


@pytest.mark.parametrize('layout', ['4jet', '3jet', 'reaction', 'random'])
def test_matches_lsq_linear_and_stays_in_bounds(layout, p4):
    rng = np.random.default_rng(7)
    if layout == '4jet':
        B = thr.allocation_matrix(p4.thrusters)
    elif layout == '3jet':
        B = _three_jet_B()
    elif layout == 'reaction':                      # pump torque makes a roll moment too
        B = _layout_B([(-0.2, 0, 0.03), (-0.2, 0.03, 0), (-0.2, 0, -0.03), (-0.2, -0.03, 0)],
                      [(1, 0, 0)] * 4, reaction=0.01)
    else:                                           # 6 thrusters pointing anywhere
        d = rng.normal(size=(6, 3))
        B = _layout_B(rng.normal(size=(6, 3)) * 0.1, d / np.linalg.norm(d, axis=1)[:, None])
    n = B.shape[1]
    al = Allocator(B, default_weights(B))
    lo, hi = -0.69 * np.ones(n), 1.15 * np.ones(n)
    reach = np.abs(B) @ np.full(n, 1.15)           # about what the layout can push per DOF
    n_sat = 0
    for k in range(300):
        # small (feasible) and large (infeasible) requests, in sequence so warm starts are used
        scale = 0.3 if k % 2 else 3.0
        tau = rng.normal(size=6) * reach * scale
        a = al.allocate(tau, lo, hi)
        assert np.all(a.thrust >= lo) and np.all(a.thrust <= hi)
        T_ref, c_ref = _reference(al, tau, lo, hi)
        b = al.least_squares_form(tau)[1]
        assert _cost(al, tau, a.thrust) <= c_ref + 1e-12 * (1.0 + float(b @ b))
        np.testing.assert_allclose(a.thrust, T_ref, atol=1e-6)    # N: well under a jet's LSB
        n_sat += bool(a.saturated.any())
    assert 50 < n_sat < 300       # both cases were exercised


def test_feasible_request_is_met_exactly(p4):
    al = JetAllocator(p4)
    tau = np.zeros(6)
    tau[[X, M, N]] = [0.8, 0.01, -0.008]
    _duty, a = al.allocate(tau)
    np.testing.assert_allclose(a.wrench[[X, M, N]], tau[[X, M, N]], rtol=1e-5, atol=1e-9)
    assert not a.saturated.any()


def test_pure_yaw_moment_uses_side_jets_only(p4):
    al = JetAllocator(p4)
    names = [t.name for t in p4.thrusters]
    port, stbd = names.index('jet2'), names.index('jet4')
    top, bottom = names.index('jet1'), names.index('jet3')
    tau = np.zeros(6)
    tau[N] = 0.01
    duty, a = al.allocate(tau)
    assert a.thrust[stbd] > 0.1 and a.thrust[port] == pytest.approx(-a.thrust[stbd], abs=1e-9)
    assert abs(a.thrust[top]) < 1e-9 and abs(a.thrust[bottom]) < 1e-9
    assert abs(a.wrench[X]) < 1e-9 and a.wrench[N] == pytest.approx(0.01, rel=1e-5)
    # the top and bottom pumps stay off (no duty lifted to the deadband by a rounding residue)
    assert duty[top] == 0.0 and duty[bottom] == 0.0
    assert duty[stbd] > 0 > duty[port]


def test_saturated_request_keeps_moments_before_surge(p4):
    al = JetAllocator(p4)
    _lo, hi = al.thrust_bounds()
    tau = np.zeros(6)
    tau[[X, M, N]] = [10.0, 0.02, 0.02]             # 10 N is more than four jets give (4.6 N)
    duty, a = al.allocate(tau)
    assert a.wrench[M] == pytest.approx(0.02, rel=0.02)
    assert a.wrench[N] == pytest.approx(0.02, rel=0.02)
    assert 3.0 < a.wrench[X] < np.sum(hi)
    assert np.all(np.abs(duty) <= 1.0)


def test_duty_reproduces_the_allocated_thrust(p4):
    """Inverse curve then forward law: duty -> static thrust gives back the allocated thrust."""
    al = JetAllocator(p4)
    rng = np.random.default_rng(3)
    V = p4.environment.supply_voltage
    for _ in range(50):
        tau = np.zeros(6)
        tau[[X, M, N]] = rng.normal(size=3) * [1.0, 0.02, 0.02]
        duty, a = al.allocate(tau)
        T = np.array([thr.static_thrust(t, d, V) for t, d in zip(p4.thrusters, duty)])
        np.testing.assert_allclose(T, np.where(np.abs(a.thrust) < al.thrust_floor, 0, a.thrust),
                                   atol=1e-9)


def test_inflow_matches_the_thruster_law(p4):
    al = JetAllocator(p4)
    rng = np.random.default_rng(5)
    for _ in range(20):
        nu_r = rng.normal(size=6)
        ref = [thr.axial_inflow(t, nu_r) for t in p4.thrusters]
        np.testing.assert_allclose(al.inflow(nu_r), ref, rtol=1e-12, atol=1e-12)


def test_inflow_shrinks_the_reach(p4):
    al = JetAllocator(p4)
    _lo0, hi0 = al.thrust_bounds(0.0)
    _lo1, hi1 = al.thrust_bounds(1.0)               # 1 m/s of water into the nozzles
    assert np.all(hi1 < hi0) and np.all(hi1 > 0)


@pytest.mark.parametrize('name', ['lancelet_4jet', 'remus100'])
def test_reach_is_what_the_plant_gives_at_full_duty(name):
    # jets (momentum law) and REMUS's propeller (K_T linear in J) alike, cruising at 1.5 m/s
    params = load_vehicle(name)
    lo, hi = JetAllocator(params).thrust_bounds(1.5)
    plant = thr.ThrusterSet(params)
    nu_r = np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    n = len(params.thrusters)
    np.testing.assert_allclose(hi, plant.thrust(np.ones(n), nu_r), rtol=1e-12)
    np.testing.assert_allclose(lo, plant.thrust(-np.ones(n), nu_r), rtol=1e-12)


def test_three_jet_layout_pitches_and_yaws():
    # the vehicle file's layout, and the same geometry written out by hand (jets at 120
    # degrees on a 0.03 m circle): both pitch and yaw with differential thrust
    B_file = thr.allocation_matrix(load_vehicle('lancelet_3jet').thrusters)
    for B in (B_file, _three_jet_B()):
        _pitches_and_yaws(B)


def _pitches_and_yaws(B):
    al = Allocator(B, default_weights(B))
    assert set(al.dof_names) == {'X', 'M', 'N'}
    lo, hi = -0.69 * np.ones(3), 1.15 * np.ones(3)
    for dof in (M, N):
        tau = np.zeros(6)
        tau[dof] = 0.005
        a = al.allocate(tau, lo, hi)
        np.testing.assert_allclose(a.wrench[[X, M, N]], tau[[X, M, N]], atol=1e-8)
        assert np.ptp(a.thrust) > 0.05               # differential thrust, not common


def test_pure_capacity_from_the_geometry(p4):
    """Moments each layout makes with surge held at zero, by hand: 4-jet, a pair 0.06 m
    apart, one jet full forward (1.15 N) and one full reverse (0.69 N); 3-jet, the top jet
    (z = +0.03 m) against the two lower ones (z = -0.015 m), each at the end of its curve,
    the lower pair splitting the top jet's force so that X stays zero where the reverse
    limit binds: nose up -(0.03 + 0.015) 0.69 N, nose down (0.03 + 0.015) 1.15 N."""
    cap4 = JetAllocator(p4).pure_capacity()
    assert cap4[M] == pytest.approx((-0.03 * 1.84, 0.03 * 1.84), rel=1e-3)
    assert cap4[N] == pytest.approx((-0.03 * 1.84, 0.03 * 1.84), rel=1e-3)
    assert cap4[X] == pytest.approx((-4 * 0.69, 4 * 1.15), rel=1e-3)
    p3 = load_vehicle('lancelet_3jet')
    assert p3.thrusters[1].position[2] == pytest.approx(-0.015), \
        'lancelet_3jet.yaml changed: the hand numbers below assume the lower jets at z = -0.015 m'
    cap3 = JetAllocator(p3).pure_capacity()
    assert cap3[M] == pytest.approx((-0.045 * 0.69, 0.045 * 1.15), rel=1e-3)


def test_bad_inputs_refused(p4):
    al = Allocator(thr.allocation_matrix(p4.thrusters), np.ones(6))
    lo, hi = -np.ones(4), np.ones(4)
    with pytest.raises(ValueError, match='wrench'):
        al.allocate(np.array([np.nan, 0, 0, 0, 0, 0]), lo, hi)
    with pytest.raises(ValueError, match='wrench'):
        al.allocate(np.zeros(3), lo, hi)
    with pytest.raises(ValueError, match='bounds'):
        al.allocate(np.zeros(6), hi, lo)
    with pytest.raises(ValueError, match='B must'):
        Allocator(np.zeros((3, 4)), np.ones(6))
    with pytest.raises(ValueError, match='weights'):
        Allocator(np.eye(6), [1, 1, 1, -1, 1, 1])


@pytest.mark.parametrize('name', ['lancelet_4jet', 'lancelet_3jet', 'remus100'])
def test_thrust_bounds_are_inflow_thrust_of_each_jet_bit_for_bit(name):
    ja = JetAllocator(load_vehicle(name))
    rho = ja.thrusters.rho
    rng = np.random.default_rng(3)
    for k in range(2000):
        u = rng.normal(0.0, 1.0, ja.n) if k % 3 else np.zeros(ja.n)
        lo, hi = ja.thrust_bounds(u)
        for i, t in enumerate(ja.thrusters.thrusters):
            area = thr.inflow_coefficient(t, rho) / rho
            F_hi = thr.static_thrust(t, 1.0, ja.thrusters.supply_voltage)
            F_lo = thr.static_thrust(t, -1.0, ja.thrusters.supply_voltage)
            for got, F0 in ((hi[i], F_hi), (lo[i], F_lo)):
                want = np.float64(thr.inflow_thrust(F0, u[i], rho, area))
                assert got.tobytes() == want.tobytes()


@pytest.mark.parametrize('name', ['lancelet_4jet', 'lancelet_3jet', 'remus100'])
def test_float_path_is_the_array_path(name):
    # JetAllocator.allocate (floats: inflow, bounds, Allocator.allocate_floats) against the
    # same steps on arrays, inside the box and saturated, to 1e-12
    ja = JetAllocator(load_vehicle(name))
    ref = Allocator(ja.B, ja.allocator.weights, eps=1e-9)
    rng = np.random.default_rng(5)
    n_free = 0
    for k in range(1500):
        scale = 0.02 if k % 2 else 2.0
        tau = rng.normal(0.0, scale, 6)
        nu_r = rng.normal(0.0, 0.5, 6) if k % 3 else None
        duty, a = ja.allocate(tau, nu_r)
        u_in = ja.inflow(nu_r)
        lo, hi = ja.thrust_bounds(u_in)
        b = ref.allocate(tau, lo, hi)
        np.testing.assert_allclose(a.thrust, b.thrust, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a.wrench, b.wrench, rtol=1e-12, atol=1e-12)
        assert a.saturated.tolist() == b.saturated.tolist()
        T = np.where(np.abs(b.thrust) < ja.thrust_floor, 0.0, b.thrust)
        want = np.clip(ja.thrusters.duty_for_thrust(T, u_in), -1.0, 1.0)
        np.testing.assert_allclose(duty, want, rtol=1e-12, atol=1e-12)
        n_free += a.iterations == 0
    assert 100 < n_free < 1400          # both paths were taken


def _flown_requests(params, steps: int = 1500) -> list[tuple[np.ndarray, np.ndarray]]:
    """(tau, nu_r) of each allocation of MainControl flying the plant (true-state feedback:
    dive to 1 m, turn, then a hard reverse and a stop): what the control loop asks for."""
    from lancelet_ros.control.main_control import MainControl
    from lancelet_ros.control.setpoint import Estimate, Setpoint
    from lancelet_ros.model.vehicle import Vehicle

    vehicle, mc = Vehicle(params), MainControl(params)
    asked = []
    for ja in (mc.allocator, mc.allocator_in_place):
        def keep(tau, nu_r=None, _allocate=ja.allocate):
            asked.append((np.array(tau, dtype=float), None if nu_r is None
                          else np.array(nu_r, dtype=float)))
            return _allocate(tau, nu_r)
        ja.allocate = keep
    x, dt = vehicle.initial_state(position=(0.0, 0.0, -0.2)), 0.02
    for k in range(steps):
        sp = (Setpoint(depth=1.0, heading=0.5, speed=0.3) if k < steps // 2 else
              Setpoint(depth=0.5, heading=-2.0, speed=-0.2) if k < 3 * steps // 4 else
              Setpoint(pitch=0.0, heading=1.0, speed=0.0))
        duty, _tau, _st = mc.update(k * dt, Estimate.from_state(x, k * dt), sp)
        x = vehicle.step(x, duty, dt)
    return asked


@pytest.mark.parametrize('name', ['lancelet_4jet', 'lancelet_3jet'])
def test_compiled_path_is_the_float_path_on_a_flown_trajectory(name):
    # JetAllocator.allocate (numba: inflow, bounds, the optimum in the box, its wrench)
    # against the Python float path it replaced, on every request of a closed-loop flight
    params = load_vehicle(name)
    ja = JetAllocator(params)
    ref = JetAllocator(params)
    asked = _flown_requests(params)
    saturated = 0
    for tau, nu_r in asked:
        duty, a = ja.allocate(tau, nu_r)
        want_duty, b = ref._allocate_floats_reference(tau, nu_r)
        for got, want in ((duty, want_duty), (a.thrust, b.thrust), (a.wrench, b.wrench)):
            np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)
        assert a.saturated.tolist() == b.saturated.tolist()
        assert a.iterations == b.iterations
        saturated += a.iterations > 0
    assert len(asked) > 1000 and saturated > 0        # both the box and the active set
