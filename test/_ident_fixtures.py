"""Shared makers for the identification tests: synthetic trials from known truth."""
from __future__ import annotations

import functools

import numpy as np
import yaml

from lancelet_ros.ident.observe import FITTED_CHANNELS, Observer
from lancelet_ros.ident.parameters import vehicle_with
from lancelet_ros.model.vehicle import Vehicle
from lancelet_ros.paths import vehicle_path
from lancelet_ros.trials.trial_csv import TrialLog

LANCELET = vehicle_path('lancelet_4jet')
# white noise per channel, about the lancelet_4jet sensors' (m, rad/s, m/s, m/s^2)
SIGMA = {'depth': 0.002, 'roll': 0.002, 'pitch': 0.002, 'yaw': 0.005, 'p': 0.003,
         'q': 0.003, 'r': 0.003, 'u': 0.02, 'ax': 0.02, 'ay': 0.02, 'az': 0.02}


def lancelet_doc() -> dict:
    with open(LANCELET) as f:
        return yaml.safe_load(f)


@functools.lru_cache(maxsize=4)
def zigzag_commands(duration: float, rate: float) -> np.ndarray:
    """(N, 4) duties of a closed-loop zigzag run of the nominal Lancelet (read-only)."""
    from lancelet_ros.trials.runner import run_trial
    r = run_trial(LANCELET, 'zigzag', duration=duration, seed=0, rate=rate)
    U = np.column_stack([r.trial[f'cmd_{a}'] for a in ('jet1', 'jet2', 'jet3', 'jet4')])
    U.setflags(write=False)
    return U


def synthetic_log(doc: dict, truth: dict, U: np.ndarray, dt: float, noise: float = 1.0,
                  seed: int = 0, depth: float = 2.0, x0: np.ndarray | None = None,
                  name: str = 'synthetic') -> TrialLog:
    """The trial the model itself predicts for the truth values, with white noise of
    `noise` times SIGMA: the output-error method's own assumptions."""
    params = vehicle_with(doc, truth)
    v = Vehicle(params)
    if x0 is None:
        x0 = v.initial_state(position=(0.0, 0.0, -depth))
    # as given; initial_state's thrusters are at rest, as the replay takes a log's start
    x0 = np.array(x0, dtype=float)
    tr = v.simulate(x0, U, dt)
    ch = Observer.from_params(params).channels(tr.x, tr.nu_dot, FITTED_CHANNELS)
    rng = np.random.default_rng(seed)
    cols = {'t': tr.t}
    U_logged = np.concatenate([U, U[-1:]])
    for j, a in enumerate(v.actuators):
        cols[f'cmd_{a}'] = U_logged[:, j]
    for c in FITTED_CHANNELS:
        cols[c] = ch[c] + noise * SIGMA[c] * rng.standard_normal(len(tr.t))
    cols['yaw'] = (cols['yaw'] + np.pi) % (2 * np.pi) - np.pi
    return TrialLog(cols, source=name)


def sensor_logs(params, U: np.ndarray, dt: float, seeds, x0: np.ndarray, sub: int = 4):
    """Trial logs of one plant run (RK4 at dt / sub, commands held for dt) read through the
    vehicle's sensor models (lancelet_ros.sensors: noise densities, biases and their random
    walk, quantisation, the pressure ports at their own rate) once per seed."""
    from lancelet_ros.sensors.channels import trial_channels
    from lancelet_ros.sensors.suite import SensorSuite
    v = Vehicle(params)
    x0 = np.array(x0, dtype=float)
    tr = v.simulate(x0, np.repeat(U, sub, axis=0), dt / sub)
    T = np.round(tr.t / (dt / sub)) * (dt / sub)
    tg = T[::sub]
    U_logged = np.concatenate([U, U[-1:]])
    for seed in seeds:
        suite = SensorSuite.from_vehicle(params, np.random.default_rng(seed))
        ch = trial_channels(tg, suite.sample_batch(T, tr.x[:, :7], tr.nu_r, tr.x[:, 7:13],
                                                   tr.nu_dot), suite)
        cols = {'t': tg}
        for j, a in enumerate(v.actuators):
            cols[f'cmd_{a}'] = U_logged[:, j]
        cols.update({c: ch[c] for c in FITTED_CHANNELS})
        yield TrialLog(cols, source=f'seed {seed}')
