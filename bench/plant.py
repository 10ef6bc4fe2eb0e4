"""Plant speed: fused numba RK4 and batch kernels against the clear numpy reference.

`lancelet bench plant [--vehicle NAME] [--steps N] [--batch N] [--json OUT]` times the full
model (rigid body, restoring, thrusters with lag and inflow, the vector-based hydrodynamics over
all hull strips) under a manoeuvre that exercises it (surge, turn in place, pitch in place,
reversals: `manoeuvre`):

- `rk4_steps_per_s`: one vehicle, fixed-step RK4 inside numba (`Vehicle.simulate`);
- `python_step_calls_per_s`: the same one step at a time through `Vehicle.step` (the plant
  node's per-tick path, Python call overhead included);
- `batch_vehicle_steps_per_s`: N vehicles with different parameters (`Batch.simulate`), on
  numba's threads (`numba_threads`), and `batch_vehicle_steps_per_s_1thread` on one;
- `reference_rk4_steps_per_s`: the numpy `Vehicle.derivatives` path with the same RK4;
- `max_abs_diff_vs_reference`: largest state difference between the fast and the reference
  path over a common 10 s trajectory (must stay <= 1e-9).
- `rk4_steps_per_s_at_surface`: the single-vehicle run started floating at the free surface,
  where every derivative evaluates the submerged fraction of every strip.
The other runs start `--depth` (default 200 m) down, where the surface code is skipped, as it
is for a submerged vehicle. Each timing is the best of `--repeats` runs after a warm-up (numba
compiles once, cached). CPU figures are wall clock: other work on the machine lowers them
(`load_average_1min`).

`lumped`: the same figures, in the same run, for a vehicle without a hull (`--lumped-vehicle`,
default the test fixture lumped_rov.yaml; its batch also varies the lumped damping per
vehicle), with `ratio_to_hull` (> 1: faster than the hull vehicle above). `overrides`: the
hull vehicle's single-vehicle RK4 with ten `coefficients:` overrides, and its ratio.
"""
from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numba
import numpy as np

from lancelet_ros.errors import CommandError
from lancelet_ros.model.batch import Batch
from lancelet_ros.model.integrators import reference_rk4
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.model.vehicle import Vehicle

DT = 0.01      # s, the plant node's step
LUMPED = str(Path(__file__).resolve().parent.parent / 'test' / 'fixtures' / 'vehicles'
             / 'lumped_rov.yaml')
# overrides of every kind (added mass, linear, quadratic, speed terms) for the `overrides` run
OVERRIDES = {'X_udot': -0.2, 'Y_vdot': -2.0, 'X_u': -0.1, 'Z_w': -0.5, 'M_q': -0.02,
             'X_uu': -0.6, 'Z_ww': -4.0, 'N_rr': -0.01, 'Y_uv': -3.5, 'M_uq': -0.03}


def add_arguments(parser) -> None:
    parser.add_argument('--vehicle', default='lancelet_4jet',
                        help='vehicle file (default lancelet_4jet)')
    parser.add_argument('--steps', type=int, default=100_000,
                        help='RK4 steps of the single-vehicle run (default 100000)')
    parser.add_argument('--batch', type=int, default=256,
                        help='vehicles in the batch run (default 256)')
    parser.add_argument('--batch-steps', type=int, default=1000,
                        help='steps of the batch run (default 1000)')
    parser.add_argument('--reference-steps', type=int, default=1000,
                        help='steps of the reference run and the comparison (default 1000)')
    parser.add_argument('--repeats', type=int, default=3, help='timing repeats (default 3)')
    parser.add_argument('--depth', type=float, default=200.0,
                        help='start depth of the CB, m (default 200: far below the surface)')
    parser.add_argument('--lumped-vehicle', default=LUMPED, metavar='FILE',
                        help='vehicle without a hull for the `lumped` figures (default the '
                             'test fixture lumped_rov.yaml); "none" skips them')


def manoeuvre(v: Vehicle, steps: int, dt: float = DT) -> np.ndarray:
    """U (steps, n_u): a repeating 40 s script of surge, turn in place, pitch in place and
    reversals with smooth duty changes, so thrusters cross their dead zones and lag."""
    t = np.arange(steps) * dt
    phase = (t % 40.0) / 40.0
    n = v.n_thrusters
    U = np.zeros((steps, v.n_u))
    surge = 0.7 * np.sin(np.pi * np.clip(phase / 0.3, 0, 1)) ** 2       # accelerate, coast
    turn = 0.6 * np.sin(2 * np.pi * np.clip((phase - 0.3) / 0.3, 0, 1))  # differential
    pitch = 0.8 * np.sin(2 * np.pi * np.clip((phase - 0.6) / 0.4, 0, 1))
    for i in range(n):
        # jets around the axis: opposite pairs differ for turn (lateral) and pitch (vertical)
        ang = 2 * np.pi * i / n
        U[:, i] = surge + turn * -np.sin(ang) + pitch * np.cos(ang) + 0.05 * np.sin(3.1 * t + i)
    for j in range(v.n_fins):
        U[:, n + j] = 0.3 * np.sin(0.7 * t + j)
    return np.clip(U, -1.0, 1.0)


def _best(f, repeats: int) -> float:
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def _population(params, n: int, seed: int = 0) -> list:
    """n parameter sets around the nominal one (the batch's use: Monte Carlo, identification)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        th = tuple(dataclasses.replace(t, gain=t.gain * rng.uniform(0.8, 1.0),
                                       time_constant=t.time_constant * rng.uniform(0.7, 1.3))
                   for t in params.thrusters)
        changes = {}
        if params.lumped is not None:
            lu = params.lumped
            changes['lumped'] = dataclasses.replace(
                lu, linear_damping=lu.linear_damping * rng.uniform(0.8, 1.2, 6),
                quadratic_damping=lu.quadratic_damping * rng.uniform(0.8, 1.2, 6))
        out.append(params.replace(
            thrusters=th,
            mass=dataclasses.replace(params.mass, buoyancy_offset=rng.normal(0.0, 0.05)),
            hydro=dataclasses.replace(params.hydro, drag_scale=rng.uniform(0.8, 1.2)),
            **changes))
    return out


def measure(params, args) -> dict:
    """The speed and accuracy figures of one vehicle (module docstring)."""
    v = Vehicle(params)
    x0 = v.initial_state(position=(0.0, 0.0, -args.depth), nu=(0.1, 0, 0, 0, 0, 0))

    U = manoeuvre(v, args.steps)
    v.simulate(x0, U[:10], DT)                                      # compile or load cache
    t_single = _best(lambda: v.simulate(x0, U, DT), args.repeats)

    x_float = v.initial_state(nu=(0.1, 0, 0, 0, 0, 0))
    n_surf = min(args.steps, 20_000)
    t_surface = _best(lambda: v.simulate(x_float, U[:n_surf], DT), args.repeats)

    n_calls = min(args.steps, 20_000)

    def python_loop():
        x = x0
        for k in range(n_calls):
            x = v.step(x, U[k], DT)
    t_python = _best(python_loop, args.repeats)

    Ur = manoeuvre(v, args.reference_steps)
    t0 = time.perf_counter()
    X_ref = reference_rk4(v, x0, Ur, DT)
    t_ref = time.perf_counter() - t0
    X_fast = v.simulate(x0, Ur, DT).x
    max_diff = float(np.max(np.abs(X_fast - X_ref)))

    batch = Batch(_population(params, args.batch))
    Ub = manoeuvre(v, args.batch_steps)
    batch.simulate(x0, Ub[:2], DT)                                  # compile or load cache
    t_batch = _best(lambda: batch.simulate(x0, Ub, DT), args.repeats)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        t_batch1 = _best(lambda: batch.simulate(x0, Ub, DT), args.repeats)
    finally:
        numba.set_num_threads(threads)

    rk4 = args.steps / t_single
    ref = args.reference_steps / t_ref
    return {
        'vehicle': params.name,
        'kind': params.kind,
        'hull_strips': len(v.hydro.strip_x),
        'rk4_steps_per_s': rk4,
        'rk4_steps_per_s_at_surface': n_surf / t_surface,
        'python_step_calls_per_s': n_calls / t_python,
        'batch_vehicle_steps_per_s': args.batch * args.batch_steps / t_batch,
        'batch_vehicle_steps_per_s_1thread': args.batch * args.batch_steps / t_batch1,
        'reference_rk4_steps_per_s': ref,
        'speedup_vs_reference': rk4 / ref,
        'max_abs_diff_vs_reference': max_diff,
    }


def run(args) -> dict:
    for name in ('steps', 'batch', 'batch_steps', 'reference_steps', 'repeats'):
        if getattr(args, name) < 1:
            raise CommandError(f'--{name.replace("_", "-")} must be >= 1, '
                               f'got {getattr(args, name)}')
    started = time.perf_counter()
    params = load_vehicle(args.vehicle)
    hull = measure(params, args)
    out = {
        **hull,
        'dt_s': DT,
        'start_depth_m': args.depth,
        'batch_vehicles': args.batch,
        'reference_steps_compared': args.reference_steps,
    }
    if params.lumped is None:
        # the coefficient terms cost the same with or without overrides: measured, not assumed
        v = Vehicle(params.replace(coefficients=OVERRIDES))
        x0 = v.initial_state(position=(0.0, 0.0, -args.depth), nu=(0.1, 0, 0, 0, 0, 0))
        U = manoeuvre(v, args.steps)
        v.simulate(x0, U[:10], DT)
        rk4 = args.steps / _best(lambda: v.simulate(x0, U, DT), args.repeats)
        out['overrides'] = {'terms': sorted(OVERRIDES), 'rk4_steps_per_s': rk4,
                            'ratio_to_hull': rk4 / hull['rk4_steps_per_s']}
    if args.lumped_vehicle != 'none':
        lumped = measure(load_vehicle(args.lumped_vehicle), args)
        keys = ('rk4_steps_per_s', 'rk4_steps_per_s_at_surface', 'python_step_calls_per_s',
                'batch_vehicle_steps_per_s', 'batch_vehicle_steps_per_s_1thread')
        lumped['ratio_to_hull'] = {k: lumped[k] / hull[k] for k in keys}
        out['lumped'] = lumped
    out.update({
        'cores': os.cpu_count(),
        'cores_available': len(os.sched_getaffinity(0)),
        'numba_threads': numba.get_num_threads(),
        'numba_threading_layer': numba.threading_layer(),
        'targets': {'rk4_steps_per_s': 50_000, 'batch_vehicle_steps_per_s': 2_000_000,
                    'max_abs_diff_vs_reference': 1e-9},
        # other work on the machine halves these figures: say how busy it was
        'load_average_1min': os.getloadavg()[0],
        'wall_time_s': time.perf_counter() - started,
    })
    return out
