"""The integrators apart from the model: RK4's order, and the adaptive scipy option."""
import dataclasses

import numpy as np

from lancelet_ros.model.integrators import reference_rk4, rk4_step
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import Vehicle

P4 = load_vehicle('lancelet_4jet')
# smooth dynamics (thrusters idle, no drag kinks): restoring, rigid body and C_A only
SMOOTH = Vehicle(P4.replace(hydro=dataclasses.replace(P4.hydro, drag_scale=0.0, K_pp=0.0)))
# far below the free surface (z = 0), whose circle-segment buoyancy is only C1 in depth
X0 = SMOOTH.initial_state(position=(0.0, 0.0, -100.0), rpy=(0.5, -0.3, 0.2),
                          nu=(0.4, 0.1, -0.1, 1.0, 0.5, -0.4))


def test_rk4_is_fourth_order_on_smooth_dynamics():
    T = 2.0
    ref = SMOOTH.simulate(X0, np.zeros((1, 4)), T, method='scipy').x[-1]
    err = []
    for dt in (0.02, 0.01):
        X = reference_rk4(SMOOTH, X0, np.zeros((round(T / dt), 4)), dt)
        err.append(np.max(np.abs(X[-1] - ref)))
    assert 12.0 < err[0] / err[1] < 20.0                      # 2^4 = 16
    assert err[1] < 1e-5                                      # at the plant rate, 100 Hz


def test_rk4_step_takes_any_model_function():
    calls = []

    def f(t, x, u):
        calls.append(t)
        return SMOOTH.derivatives(t, x, u)
    x1 = rk4_step(f, 1.0, X0, np.zeros(4), 0.1)
    assert calls == [1.0, 1.05, 1.05, 1.1]
    assert abs(np.linalg.norm(x1[3:7]) - 1.0) < 1e-15          # renormalised
    assert np.allclose(x1, SMOOTH.step(X0, np.zeros(4), 0.1), atol=1e-13)
