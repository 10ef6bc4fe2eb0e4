"""Main control loop timings: the allocator and `MainControl.update`, microseconds per call.

`lancelet bench control [--vehicle FILE] [--steps N] [--seed S]`:
- allocation: `Allocator.allocate` on wrenches inside the jets' reach (the fast path: one
  pseudo-inverse product) and on saturating ones (active set), drawn at random but changing
  smoothly from call to call as a control loop's do (warm start), plus scipy's lsq_linear
  ('bvls') on the same problems for comparison;
- main_control: `MainControl.update` inside a closed loop on the plant (true-state feedback,
  external setpoint: dive to 1 m, heading, 0.3 m/s), the plant's step excluded from the time.
The loop runs at 50 to 100 Hz: its budget is 10 to 20 ms a step.
"""
from __future__ import annotations

import time

import numpy as np


def add_arguments(parser) -> None:
    parser.add_argument('--vehicle', default='lancelet_4jet', help='vehicle file or name')
    parser.add_argument('--steps', type=int, default=3000, help='calls per case (default 3000)')
    parser.add_argument('--seed', type=int, default=0, help='random wrench seed (default 0)')


def _smooth_wrenches(rng, n: int, scale: np.ndarray) -> np.ndarray:
    """(n, 6) wrenches: a random walk, so successive calls differ as a loop's do."""
    steps = rng.normal(size=(n, 6)) * 0.05
    w = np.cumsum(steps, axis=0)
    w = np.sin(w)                                   # bounded in [-1, 1]
    return w * scale


def run(args) -> dict:
    from scipy.optimize import lsq_linear

    from lancelet_ros.control.allocation import JetAllocator
    from lancelet_ros.control.main_control import MainControl
    from lancelet_ros.control.setpoint import Estimate, Setpoint
    from lancelet_ros.errors import CommandError
    from lancelet_ros.model.params import load_vehicle
    from lancelet_ros.model.vehicle import Vehicle

    if args.steps < 1:
        raise CommandError(f'--steps must be >= 1, got {args.steps}')
    params = load_vehicle(args.vehicle)
    ja = JetAllocator(params)
    al = ja.allocator
    lo, hi = ja.thrust_bounds()
    reach = np.abs(ja.B) @ np.maximum(np.abs(lo), hi)
    rng = np.random.default_rng(args.seed)
    out: dict = {'vehicle': params.name, 'steps': args.steps, 'allocation': {}}
    for name, frac in (('inside_reach', 0.25), ('saturating', 2.0)):
        taus = _smooth_wrenches(rng, args.steps, reach * frac)
        al.reset()
        t0 = time.perf_counter()
        sat = 0
        iters = 0
        for tau in taus:
            a = al.allocate(tau, lo, hi)
            sat += bool(a.saturated.any())
            iters += a.iterations
        us = (time.perf_counter() - t0) / len(taus) * 1e6
        n_ref = min(len(taus), 500)
        t0 = time.perf_counter()
        for tau in taus[:n_ref]:
            A, b = al.least_squares_form(tau)
            lsq_linear(A, b, bounds=(lo, hi), method='bvls')
        us_ref = (time.perf_counter() - t0) / n_ref * 1e6
        out['allocation'][name] = {'us_per_call': round(us, 2),
                                   'saturated_fraction': round(sat / len(taus), 3),
                                   'mean_iterations': round(iters / len(taus), 2),
                                   'lsq_linear_bvls_us_per_call': round(us_ref, 2)}
    t0 = time.perf_counter()
    for tau in _smooth_wrenches(rng, args.steps, reach * 0.25):
        ja.allocate(tau, nu_r=np.array([0.3, 0, 0, 0, 0, 0]))
    out['allocation']['with_inflow_and_duty_us_per_call'] = round(
        (time.perf_counter() - t0) / args.steps * 1e6, 2)

    vehicle = Vehicle(params)
    mc = MainControl(params)
    x = vehicle.initial_state(position=(0.0, 0.0, -0.2))
    dt = 0.02
    sp = Setpoint(depth=1.0, heading=0.5, speed=0.3)
    times = np.empty(args.steps)
    for k in range(args.steps):
        est = Estimate.from_state(x, k * dt)
        t0 = time.perf_counter()
        duty, _tau, _st = mc.update(k * dt, est, sp)
        times[k] = time.perf_counter() - t0
        x = vehicle.step(x, duty, dt)
    out['main_control'] = {'us_per_update_mean': round(float(times.mean()) * 1e6, 2),
                           'us_per_update_p50': round(float(np.percentile(times, 50)) * 1e6, 2),
                           'us_per_update_p99': round(float(np.percentile(times, 99)) * 1e6, 2)}
    return out
