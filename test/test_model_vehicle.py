"""Vehicle composition: errors, mirror symmetry, currents, attitude through vertical, scipy."""
import dataclasses
import math

import numpy as np
import pytest

from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import SimulationError, Vehicle

P4 = load_vehicle('lancelet_4jet')
V4 = Vehicle(P4)
# initial CB position far below the free surface (z = 0): these tests are about deep water
DEEP = (0.0, 0.0, -100.0)


def test_nan_command_raises_naming_time_and_state():
    dt = 0.01
    U = np.full((300, 4), 0.5)
    U[123, 2] = np.nan
    with pytest.raises(SimulationError, match=r't = 1\.23 s.*state x = ') as e:
        V4.simulate(V4.initial_state(), U, dt)
    assert e.value.t == pytest.approx(1.23)
    assert e.value.x.shape == (V4.n_state,) and np.all(np.isfinite(e.value.x))
    assert isinstance(e.value, ValueError)
    with pytest.raises(SimulationError, match='non-finite input'):
        V4.step(V4.initial_state(), [0.1, np.inf, 0, 0], dt, t=4.0)
    with pytest.raises(SimulationError, match='t = 2 s'):
        V4.simulate(V4.initial_state(), lambda t, x: [0.5, 0.5, np.nan if t >= 2 else 0, 0],
                    dt, t_end=3.0)


def test_diverging_state_raises():
    x = V4.initial_state(nu=(500.0, 0, 0, 0, 0, 0))           # 500 m/s is not a vehicle
    with pytest.raises(SimulationError, match='diverg'):
        V4.simulate(x, np.zeros((10, 4)), 0.01)
    x = V4.initial_state()
    x[9] = np.nan
    with pytest.raises(SimulationError, match='t = 0 s'):
        V4.derivatives(0.0, x, np.zeros(4))


def test_bad_shapes_and_options_are_named():
    with pytest.raises(ValueError, match=r'input must have shape \(4,\)'):
        V4.derivatives(0.0, V4.initial_state(), np.zeros(3))
    with pytest.raises(ValueError, match='state must have shape'):
        V4.step(np.zeros(5), np.zeros(4), 0.01)
    with pytest.raises(ValueError, match='method'):
        V4.simulate(V4.initial_state(), np.zeros((5, 4)), 0.01, method='euler')
    with pytest.raises(ValueError, match='dt'):
        V4.simulate(V4.initial_state(), np.zeros((5, 4)), -0.01)
    with pytest.raises(ValueError, match='steps or t_end'):
        V4.simulate(V4.initial_state(), lambda t, x: np.zeros(4), 0.01)


def mirror(x: np.ndarray) -> np.ndarray:
    """Reflection in the body/earth x-z plane: y -> -y; q -> [w, -x, y, -z]; v, p, r flip;
    jets 2 (port) and 4 (starboard) swap."""
    m = x.copy()
    m[..., 1] *= -1
    m[..., 4] *= -1
    m[..., 6] *= -1
    m[..., 8] *= -1
    m[..., 10] *= -1
    m[..., 12] *= -1
    m[..., [14, 16]] = x[..., [16, 14]]
    return m


def test_mirror_symmetric_input_gives_mirror_symmetric_response():
    dt = 0.01
    t = np.arange(2000) * dt
    U = np.stack([0.5 + 0.2 * np.sin(t), 0.9 * np.ones_like(t), 0.3 + 0 * t,
                  0.2 + 0.3 * np.sign(np.sin(0.5 * t))], axis=1)
    U_m = U[:, [0, 3, 2, 1]]                                  # jets 2 and 4 swapped
    x0 = V4.initial_state(rpy=(0.0, 0.2, 0.0))                # pitch only: its own mirror
    a = V4.simulate(x0, U, dt).x
    b = V4.simulate(x0, U_m, dt).x
    assert np.max(np.abs(mirror(a) - b)) < 1e-10
    # the response is not trivially symmetric: it turns and drifts sideways
    assert np.max(np.abs(a[:, 1])) > 0.05 and np.max(np.abs(a[:, 12])) > 0.05


def test_motion_relative_to_a_uniform_current_does_not_depend_on_it():
    """Galilean invariance: same motion through the water, carried along by the current.

    The two runs integrate different state variables, so they agree only to the integration
    error: that error must shrink like RK4's h^4 (a modelling asymmetry would not shrink).
    """
    v_c = np.array([0.3, -0.2, 0.05])
    Vc = Vehicle(P4.replace(environment=dataclasses.replace(P4.environment, current=v_c)))
    err = []
    for dt in (0.01, 0.005):
        t = np.arange(round(15.0 / dt)) * dt
        # smooth inputs from levels above the dead zone, so no kink spoils the convergence
        U = np.stack([0.9 + 0 * t, 0.5 + 0.3 * np.sin(0.5 * t), 0.4 + 0 * t,
                      0.7 - 0.2 * np.sin(0.3 * t)], axis=1)
        x0 = V4.initial_state(position=DEEP, rpy=(0.3, -0.4, 1.0),
                              nu=(0.2, 0.05, 0, 0.4, 0.3, -0.5))
        x0[13:] = U[0]
        still = V4.simulate(x0, U, dt)
        x0c = x0.copy()
        x0c[7:10] += quat.rotate_inverse(x0[3:7], v_c)         # same velocity through water
        moving = Vc.simulate(x0c, U, dt)
        t = np.r_[t, t[-1] + dt]
        drift = moving.x[:, :3] - still.x[:, :3] - t[:, None] * v_c
        err.append(max(np.max(np.abs(moving.nu_r - still.nu_r)),
                       np.max(np.abs(moving.x[:, 3:7] - still.x[:, 3:7])),
                       np.max(np.abs(drift))))
        assert np.max(np.abs(moving.x[:, 12])) > 0.1          # it did turn in the current
    assert err[1] < 2e-6 and err[1] < err[0] / 8.0


def test_pitch_loop_through_vertical_and_back_without_singularity():
    """Spun in pitch, the vehicle goes nose up, over the top, nose down and settles level."""
    dt = 0.005
    x0 = V4.initial_state(position=DEEP, nu=(0, 0, 0, 0, -12.0, 0))   # -q: nose up (FLU)
    tr = V4.simulate(x0, np.zeros((6000, 4)), dt)
    nose_up = quat.rotate(tr.x[:, 3:7], np.array([1.0, 0, 0]))[:, 2]
    k_up = int(np.argmax(nose_up > 0.999))
    assert nose_up[k_up] > 0.999                                # passed vertical, nose up
    assert np.min(nose_up[k_up:]) < -0.999                      # and vertical, nose down
    assert np.max(np.abs(np.linalg.norm(tr.x[:, 3:7], axis=1) - 1.0)) < 1e-12
    assert np.all(np.isfinite(tr.x))
    # damping and the righting moment (CG below CB) bring it back level and upright
    assert np.max(np.abs(nose_up[-400:])) < 0.2
    assert quat.rotate(tr.x[-1, 3:7], np.array([0, 0, 1.0]))[2] > 0.95
    rpy = quat.to_euler(tr.x[:, 3:7])
    assert np.all(np.isfinite(rpy))
    # an adaptive integrator over the same first 1.5 s agrees: nothing blows up at the pole
    ref = V4.simulate(x0, np.zeros((300, 4)), dt, method='scipy')
    assert np.max(np.abs(ref.x - tr.x[:301])) < 1e-6


def test_scipy_and_rk4_agree_and_callable_inputs_are_held_each_step():
    x0 = V4.initial_state(position=DEEP, rpy=(0.2, 0, 0))
    duty = [0.8, 0.3, 0.6, 0.5]
    ref = V4.simulate(x0, np.tile(duty, (100, 1)), 0.02, method='scipy')
    err = []
    for dt in (0.01, 0.005):
        a = V4.simulate(x0, np.tile(duty, (round(2.0 / dt), 1)), dt)
        err.append(np.max(np.abs(a.x[-1] - ref.x[-1])))
    # RK4 converges on the adaptive solution (slower than h^4: the thrust law has kinks at the
    # dead zone and sqrt(F) in the momentum inflow term)
    assert err[1] < 1e-5 and err[1] < err[0] / 3.0
    U = np.tile(duty, (100, 1))
    a = V4.simulate(x0, U, 0.02)
    c = V4.simulate(x0, lambda t, x: U[0], 0.02, steps=100)
    assert np.max(np.abs(a.x - c.x)) < 1e-12
    assert a.t[-1] == pytest.approx(2.0) and a.x.shape == (101, V4.n_state)
    assert np.allclose(a.u[-1], U[-1]) and a.thrust.shape == (101, 4)


def test_quaternion_stays_unit_and_initial_state_round_trips():
    x0 = V4.initial_state(position=(1, 2, -3), rpy=(0.1, -0.7, 2.5))
    assert np.allclose(quat.to_euler(x0[3:7]), [0.1, -0.7, 2.5], atol=1e-12)
    assert np.array_equal(x0[:3], [1, 2, -3])
    tr = V4.simulate(x0, np.tile([1.0, -1.0, 0.2, 1.0], (3000, 1)), 0.01)
    assert np.max(np.abs(np.linalg.norm(tr.x[:, 3:7], axis=1) - 1.0)) < 1e-12
    assert math.isfinite(tr.x[-1, 0])
