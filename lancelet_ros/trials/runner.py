"""The offline trial: plant, manoeuvre and sensor board in one process, no ROS, fast.

    nominal vehicle file --(--inject plant effects, on a copy)--> truth VehicleParams
    manoeuvre (built for the NOMINAL vehicle: the script knows only the nominal model)
    control loop at `control_rate` Hz, commands held between ticks (zero-order hold)
    plant: Vehicle.simulate, fixed-step RK4 at dt (numba), between control ticks
    sensors: SensorSuite.sample_batch over the whole trajectory (seeded), then the trial
             channels on the log grid (`rate` Hz), then the sensor_* injections

The manoeuvre's conditions (yaw turned, nose vertical, surfaced) are closed over the TRUE
state. Why: the sensor models run after the plant in batch, so an injected sensor fault can
never change the truth (the same seed with or without `sensor_bias` gives the same truth.csv),
and the estimator's attitude error (well under a degree) is far below the scripts' thresholds,
so a loop over the measured state would behave the same. The closed loop over the estimator is
step 2's main_control_node. The trial CSV's roll, pitch and yaw come from estimator_node's
path run over the readings and the commanded duties (estimation.offline: the complementary
filter aided by the pitot speed, the depth rate and the surge model).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from lancelet_ros.control.maneuvers import Maneuver, ManeuverError, make_maneuver
from lancelet_ros.control.setpoint import Estimate
from lancelet_ros.errors import InputError
from lancelet_ros.gap.effects import (
    Effect,
    apply_to_channels,
    apply_to_params,
    check_target,
    format_effect,
    parse_effect,
    sensor_effects,
)
from lancelet_ros.model import quaternion as Q
from lancelet_ros.model.params import VehicleParams, load_vehicle
from lancelet_ros.sensors.noise import SensorSpecError
from lancelet_ros.trials.trial_csv import (
    CMD_PREFIX,
    MEASURED_CHANNELS,
    THRUST_PREFIX,
    trial_columns,
    truth_columns,
)


@dataclass
class TrialResult:
    """A finished trial: columns of trial.csv and truth.csv (log rate), plus metadata."""
    trial: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]
    meta: dict
    trajectory: object = None           # model.vehicle.Trajectory at the plant rate
    nominal: VehicleParams | None = None
    params: VehicleParams | None = None  # the truth (nominal + plant injections)
    timings: dict = field(default_factory=dict)

    def summary(self) -> str:
        """One line: duration, final depth, extremes a user checks first."""
        tr = self.truth
        deg = math.degrees
        yaw_turn = np.unwrap(tr['yaw'])
        return (f'{self.meta["maneuver"]} on {self.meta["vehicle"]}: '
                f'{tr["t"][-1]:.2f} s, final depth {tr["depth"][-1]:.3f} m '
                f'(start {tr["depth"][0]:.2f}), max |pitch| {deg(np.max(np.abs(tr["pitch"]))):.1f} '
                f'deg, heading change {deg(yaw_turn[-1] - yaw_turn[0]):+.1f} deg, '
                f'max u {np.max(tr["u"]):.3f} m/s, horizontal drift '
                f'{math.hypot(tr["x"][-1] - tr["x"][0], tr["y"][-1] - tr["y"][0]):.3f} m')


def _effects(inject) -> list[Effect]:
    return [e if isinstance(e, Effect) else parse_effect(e) for e in inject]


def run_trial(vehicle: str | VehicleParams, maneuver: str | Maneuver,
              duration: float | None = None, seed: int = 0, inject=(),
              rate: float = 50.0, dt: float = 0.005, control_rate: float = 50.0,
              initial_depth: float | None = None) -> TrialResult:
    """Simulate one trial; `inject` holds specs or Effects (gap.effects vocabulary)."""
    from lancelet_ros.estimation.offline import estimate_attitude
    from lancelet_ros.model.vehicle import Vehicle
    from lancelet_ros.sensors.channels import hold, trial_channels
    from lancelet_ros.sensors.suite import SensorSuite

    t_start = time.perf_counter()
    nominal = vehicle if isinstance(vehicle, VehicleParams) else load_vehicle(vehicle)
    effects = _effects(inject)
    for e in effects:
        check_target(e, nominal, MEASURED_CHANNELS)
    truth_params = apply_to_params(nominal, effects)
    man = maneuver if isinstance(maneuver, Maneuver) else make_maneuver(maneuver, nominal,
                                                                        duration)
    if man.actuators != list(nominal.actuators):
        raise ManeuverError(f'{man.name}: built for actuators {man.actuators}, but '
                            f'{nominal.name} has {list(nominal.actuators)}')
    if duration is not None and isinstance(maneuver, Maneuver):
        man.duration = float(duration)
    man.reset()
    for name, v in (('rate', rate), ('dt', dt), ('control_rate', control_rate)):
        if not (v > 0 and math.isfinite(v)):
            raise InputError(f'{name} must be positive, got {v}')
    sub = 1.0 / (control_rate * dt)
    if abs(sub - round(sub)) > 1e-6:
        raise InputError(f'dt = {dt} s must divide the control period 1/{control_rate} s')
    sub = round(sub)
    every = 1.0 / (rate * dt)
    if abs(every - round(every)) > 1e-6:
        raise InputError(f'--rate {rate} Hz: the log period must be a multiple of dt = {dt} s')
    every = round(every)

    plant = Vehicle(truth_params)
    depth0 = man.initial_depth if initial_depth is None else float(initial_depth)
    x = plant.initial_state(position=(0.0, 0.0, -depth0))
    n_ticks = round(man.duration * control_rate)
    ts, xs, us, nds, ths, nrs = [], [], [], [], [], []
    t = 0.0
    last = None
    for k in range(n_ticks):
        t = k * sub * dt
        u = np.asarray(man(t, Estimate.from_state(x, t)), dtype=float)
        if u.shape != (plant.n_u,) or not np.all(np.isfinite(u)):
            raise ManeuverError(f'{man.name}: command at t = {t:.3f} s must be {plant.n_u} '
                                f'finite values for {plant.actuators}, got {u}')
        traj = plant.simulate(x, np.tile(u, (sub, 1)), dt)
        ts.append(traj.t[:-1] + t)
        xs.append(traj.x[:-1])
        us.append(traj.u[:-1])
        nds.append(traj.nu_dot[:-1])
        ths.append(traj.thrust[:-1])
        nrs.append(traj.nu_r[:-1])
        x = traj.x[-1]
        last = traj
        if man.done:
            break
    # the final sample, with the last command held
    ts.append(last.t[-1:] + t)
    for lst, a in ((xs, last.x), (us, last.u), (nds, last.nu_dot), (ths, last.thrust),
                   (nrs, last.nu_r)):
        lst.append(a[-1:])
    T = np.concatenate(ts)
    X, U, ND, TH, NR = (np.concatenate(a) for a in (xs, us, nds, ths, nrs))
    T = np.round(T / dt) * dt          # exact multiples of dt (sums drift by ulps)
    t_sim = time.perf_counter()

    # sensors over the whole trajectory, then the log grid
    suite = SensorSuite.from_vehicle(truth_params, np.random.default_rng(seed))
    readings = suite.sample_batch(T, X[:, :7], NR, X[:, 7:13], ND)
    idx = np.arange(0, len(T), every)
    tg = T[idx]
    # the onboard estimator knows the nominal vehicle and what it commanded, not the truth
    t_imu, q_est = estimate_attitude(readings, nominal, cmd=(T, U))
    ch = trial_channels(tg, readings, suite, q_attitude=hold(tg, t_imu, q_est))
    ch['voltage'] = np.full(len(tg), truth_params.environment.supply_voltage)
    missing = [c for c in MEASURED_CHANNELS if c not in ch]
    if missing:
        raise SensorSpecError(f'{truth_params.source}: the sensors section gives no '
                              f'{", ".join(missing)} channel(s)')
    ch = apply_to_channels(tg, {c: ch[c] for c in MEASURED_CHANNELS}, sensor_effects(effects))

    trial = {'t': tg}
    for j, a in enumerate(plant.actuators):
        trial[CMD_PREFIX + a] = U[idx, j]
    trial.update(ch)
    trial = {c: trial[c] for c in trial_columns(plant.actuators)}

    Xg = X[idx]
    rpy = Q.to_euler(Xg[:, 3:7])
    truth = {'t': tg, 'x': Xg[:, 0], 'y': Xg[:, 1], 'z': Xg[:, 2], 'depth': -Xg[:, 2],
             'qw': Xg[:, 3], 'qx': Xg[:, 4], 'qy': Xg[:, 5], 'qz': Xg[:, 6],
             'roll': rpy[:, 0], 'pitch': rpy[:, 1], 'yaw': rpy[:, 2]}
    for j, c in enumerate(('u', 'v', 'w', 'p', 'q', 'r')):
        truth[c] = Xg[:, 7 + j]
    for j, th in enumerate(truth_params.thrusters):
        truth[THRUST_PREFIX + th.name] = TH[idx, j]
    truth = {c: truth[c] for c in truth_columns([th.name for th in truth_params.thrusters])}

    meta = {
        'vehicle': nominal.name, 'vehicle_file': nominal.source, 'maneuver': man.name,
        'duration_requested': man.duration, 'duration': float(tg[-1]),
        'ended_early': bool(man.done and tg[-1] < man.duration - 1e-9),
        'seed': int(seed), 'injections': [format_effect(e) for e in effects],
        'rate_hz': float(rate), 'plant_dt': float(dt), 'control_rate_hz': float(control_rate),
        'integrator': 'rk4', 'initial_depth': depth0, 'actuators': plant.actuators,
        'phases': [{'t': p[0], 'phase': p[1]} for p in man.phases],
        'loop': 'manoeuvre closed over the true state (see lancelet_ros.trials.runner)',
    }
    t_end = time.perf_counter()
    timings = {'simulate_s': t_sim - t_start, 'sensors_s': t_end - t_sim}
    return TrialResult(trial=trial, truth=truth, meta=meta, trajectory=None,
                       nominal=nominal, params=truth_params, timings=timings)


def write_trial(result: TrialResult, out_dir: str, plot: bool = True) -> dict[str, str]:
    """Write trial.csv, truth.csv, trial.json and (with `plot`) trial.png into out_dir."""
    import json
    import os

    from lancelet_ros.trials.trial_csv import write_csv
    os.makedirs(out_dir, exist_ok=True)
    paths = {'trial': write_csv(os.path.join(out_dir, 'trial.csv'), result.trial),
             'truth': write_csv(os.path.join(out_dir, 'truth.csv'), result.truth)}
    paths['json'] = os.path.join(out_dir, 'trial.json')
    with open(paths['json'], 'w') as f:
        json.dump(result.meta, f, indent=2)
        f.write('\n')
    if plot:
        from lancelet_ros.trials.plots import plot_trial
        inj = ', '.join(result.meta['injections']) or 'no injections'
        title = (f'{result.meta["maneuver"]} on {result.meta["vehicle"]}, seed '
                 f'{result.meta["seed"]}, {inj}')
        paths['png'] = plot_trial(result.trial, result.truth,
                                  os.path.join(out_dir, 'trial.png'), title)
    return paths
